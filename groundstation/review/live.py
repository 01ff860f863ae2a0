"""The live view of ``gcs teach``: the demonstration as it is shown and the posterior mode as it is learned.

A Rerun recording like the others (saved with ``--rrd``, so a session can be reviewed afterwards), drawn while
the person demonstrates: to the native viewer (``--spawn``), to the web viewer (``--web``), to the file, or to
several of them at once. Its layout answers two questions:

* "What is it learning?": the demonstrated path so far and the current subgoals (labelled ``g0``, ``g1``... with
  their share), in the frame's view (the vertical plane, or 3-D);
* "Where is the demonstrator now?": the demonstrator's latest pose over the path;

beside the number of subgoals and the lag of each update (seconds from a pose's arrival to the mode that
includes it) on the ``demo_time`` timeline, a text panel with the mission as learned at the end, and, after the
flight, the path the vehicle flew over what it was shown. The view starts in the frame asked for (planar by
default) and is laid out again in 3-D if the demonstration turns out to be 3-D.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from groundstation.atomic_file import OutputError, atomic_write_bytes, check_writable
from groundstation.frames import PLANAR, Frame
from groundstation.review import style
from groundstation.review.layout import plot
from groundstation.review.rerun3d import enu_points
from groundstation.review.rerun_log import APPLICATION_ID, FLUSH_TIMEOUT_S, flush, plane_points

if TYPE_CHECKING:
    from groundstation.flight.log import FlightLog
    from groundstation.flight.poses import WorldPose
    from groundstation.learning.pipeline import LearnResult

VIEWS = {"learning": "What is it learning?", "now": "Where is the demonstrator now?"}
PLOTS = {"subgoals": "How many subgoals so far?", "lag": "How far behind the demonstration? (s)"}


def live_blueprint(frame: Frame) -> rrb.Blueprint:
    """The two questions side by side, the two series beneath."""
    if frame is PLANAR:
        learning: rrb.View = rrb.Spatial2DView(origin="/live", name=VIEWS["learning"], contents=["$origin/**"])
        now: rrb.View = rrb.Spatial2DView(origin="/live", name=VIEWS["now"], contents=["/live/path", "/live/now"])
    else:
        learning = rrb.Spatial3DView(origin="/live", name=VIEWS["learning"], contents=["$origin/**"])
        now = rrb.Spatial3DView(origin="/live", name=VIEWS["now"], contents=["/live/path", "/live/now"])
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(learning, now, column_shares=[3, 2]),
            rrb.Horizontal(
                plot(PLOTS["subgoals"], ["/learn/subgoals"]),
                plot(PLOTS["lag"], ["/learn/lag_s"]),
                rrb.TextDocumentView(origin="/mission", name="What will it fly?"),
            ),
            row_shares=[3, 1],
        ),
        rrb.TimePanel(state="collapsed", timeline="demo_time"),
        collapse_panels=True,
    )


class _Tee:
    """The few RecordingStream calls the live view makes, made on each of its recordings."""

    def __init__(self, recordings: Sequence[rr.RecordingStream]) -> None:
        self.recordings = list(recordings)

    def log(self, entity: str, *args, **kwargs) -> None:
        for rec in self.recordings:
            rec.log(entity, *args, **kwargs)

    def set_time(self, timeline: str, **kwargs) -> None:
        for rec in self.recordings:
            rec.set_time(timeline, **kwargs)

    def send_blueprint(self, blueprint: rrb.Blueprint) -> None:
        for rec in self.recordings:
            rec.send_blueprint(blueprint, make_active=True, make_default=True)


class LiveView:
    """A live recording of a teach session (module docstring). ``rrd``: the file it is also saved to (encoded in
    memory and written whole at :meth:`close`, as every recording is: :func:`~groundstation.review.rerun_log.
    atomic_recording`); ``spawn``/``web``: the viewers it is shown in (a recording of their own, so a viewer
    that goes away and a disk that fills never touch each other)."""

    def __init__(self, frame: Frame, *, rrd: Path | None = None, spawn: bool = False, web: bool = False) -> None:
        self.frame = frame
        self.rrd = rrd
        if rrd is not None:
            check_writable(rrd)
        self._file: rr.BinaryStream | None = None
        file_recordings: list[rr.RecordingStream] = []
        self._viewers: list[rr.RecordingStream] = []
        if rrd is not None:
            to_file = rr.RecordingStream(APPLICATION_ID, send_properties=False)
            self._file = rr.binary_stream(recording=to_file)
            file_recordings.append(to_file)
        if spawn or web:
            to_viewer = rr.RecordingStream(APPLICATION_ID, send_properties=False)
            sinks: list = []
            if spawn:
                to_viewer.spawn(connect=False)
                sinks.append(rr.GrpcSink())
            if web:
                server = rr.GrpcServerSink()
                sinks.append(server)
                rr.serve_web_viewer(open_browser=False, connect_to=server.uri)  # a property (rerun-sdk 0.41)
            to_viewer.set_sinks(*sinks)
            self._viewers.append(to_viewer)
        self.rec = _Tee(file_recordings + self._viewers)
        self.rec.send_blueprint(live_blueprint(frame))
        for rec in self.rec.recordings:
            rec.send_recording_name("teach")
        self._path: list[np.ndarray] = []
        self._t0: float | None = None
        self.closed = False

    def restart(self) -> None:
        """The demonstration starts again (another pose source took over): the path so far is dropped."""
        self._path, self._t0 = [], None

    def _points(self, neu: np.ndarray) -> np.ndarray:
        return plane_points(neu[:, 1], neu[:, 2]) if self.frame is PLANAR else enu_points(neu)

    def sample(self, p: WorldPose) -> None:
        """One pose of the demonstrator (the path is redrawn at the next :meth:`mode`)."""
        if self._t0 is None:
            self._t0 = p.t_s
        self._path.append(np.array([p.north_m, p.east_m, p.up_m]))

    def _frame(self, frame: Frame) -> None:
        """Lay the view out for ``frame`` (the demonstration left the vertical plane)."""
        if frame is self.frame:
            return
        self.frame = frame
        self.rec.log("/live", rr.Clear(recursive=True))
        self.rec.send_blueprint(live_blueprint(frame))

    def mode(self, result: LearnResult, lag_s: float) -> None:
        """The mode of one update: the path so far, the demonstrator now, the subgoals, and the two series."""
        if not self._path or self._t0 is None:
            return
        self._frame(result.demo.frame)
        rec = self.rec
        t = float(result.demo.t_s[-1]) if result.demo.n else 0.0
        rec.set_time("demo_time", duration=t)
        path = self._points(np.array(self._path))
        if self.frame is PLANAR:
            rec.log("/live/path", rr.LineStrips2D([path], colors=[style.DEMONSTRATION], radii=0.006))
            rec.log("/live/now", rr.Points2D(path[-1:], colors=[style.FLIGHT], radii=0.04))
        else:
            rec.log("/live/path", rr.LineStrips3D([path], colors=[style.DEMONSTRATION], radii=0.3))
            rec.log("/live/now", rr.Points3D(path[-1:], colors=[style.FLIGHT], radii=1.5))
        goals = np.array([[s.north_m, s.east_m, s.up_m] for s in result.subgoals]).reshape(-1, 3)
        labels = [f"g{k} {s.support:.0%}" for k, s in enumerate(result.subgoals)]
        colors = style.subgoal_colors(np.arange(len(labels)))
        if self.frame is PLANAR:
            rec.log("/live/subgoals", rr.Points2D(self._points(goals), colors=colors, radii=0.05, labels=labels))
        else:
            rec.log("/live/subgoals", rr.Points3D(self._points(goals), colors=colors, radii=2.0, labels=labels))
        rec.log("/learn/subgoals", rr.Scalars(float(len(result.subgoals))))
        rec.log("/learn/lag_s", rr.Scalars(float(lag_s)))

    def mission(self, lines: Sequence[str]) -> None:
        """The mission as learned, as text."""
        self.rec.log("/mission", rr.TextDocument("\n".join(lines)), static=True)

    def flight(self, log: FlightLog) -> None:
        """The path flown, over the demonstration (static: the whole flight at once)."""
        if log.position.shape[0] == 0:
            return
        north = log.north_m if log.north_m.shape[0] == log.position.shape[0] else np.zeros(log.position.shape[0])
        flown = self._points(np.column_stack([north, log.position[:, 2], log.position[:, 3]]))
        if self.frame is PLANAR:
            self.rec.log("/live/flown", rr.LineStrips2D([flown], colors=[style.FLIGHT], radii=0.008), static=True)
        else:
            self.rec.log("/live/flown", rr.LineStrips3D([flown], colors=[style.FLIGHT], radii=0.4), static=True)

    def abandon(self, *, keep: bool) -> None:
        """The command ends early: ``keep`` the recording so far (an interrupt), or write nothing (a failure);
        never raises."""
        if self.closed:
            return
        if keep:
            with contextlib.suppress(OutputError):
                self.close()
            return
        self.closed = True
        self._disconnect()

    def _disconnect(self) -> None:
        for rec in self.rec.recordings:
            with contextlib.suppress(RuntimeError):
                rec.disconnect()

    def close(self) -> None:
        """Finish the recording: the file whole under its name (OutputError if it cannot be), viewers left open."""
        self.closed = True
        data = b""
        try:
            for rec in self._viewers:  # a viewer that went away is no failure of the file
                with contextlib.suppress(RuntimeError):
                    flush(rec)
            if self._file is not None:
                data = self._file.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT_S) or b""
        except RuntimeError as exc:
            if self.rrd is not None:
                raise OutputError(self.rrd, str(exc).splitlines()[0]) from None
        finally:
            self._disconnect()
        if self.rrd is not None:
            atomic_write_bytes(self.rrd, data)
