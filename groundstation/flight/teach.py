"""Teach live: record a demonstration from a pose stream while the one learner keeps up with it.

:func:`demonstrate` takes world poses in arrival order (:mod:`groundstation.flight.poses`), writes each to the raw
poses file as it comes (flushed: nothing received is lost, whatever happens next), feeds the streaming learner of
the frame the data is in (:class:`~groundstation.learning.streaming.StreamingLearner`; planar until the track
leaves the east axis, then 3-D, as :func:`~groundstation.ingest.frame.stays_on_the_east_axis` decides for a file),
publishes its mode a few times a second (``on_update``), and stops at the end of the demonstration
(:class:`EndRules`): the carried-mode "finished" message, the vehicle set down and still for ``still_s`` after it
was carried, ``duration_s`` of demonstration, or a stop asked for (Enter on the terminal, end of the input). The
demonstration is then written in its frame's CSV format (atomically; the trailing still part left out) and learned
to the end (:meth:`StreamingLearner.finish`), so the mission is what ``gcs learn`` of that CSV gives.
"""

from __future__ import annotations

import dataclasses
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from groundstation.atomic_file import OutputError, RecordFile, atomic_write_text
from groundstation.flight.poses import WorldPose, frame_sample
from groundstation.frames import FRAME_3D, PLANAR, Frame
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.frame import LOCAL_ACROSS_MIN_M, stays_on_the_east_axis
from groundstation.interrupts import interrupt_behind
from groundstation.learning.pipeline import LearnSettings
from groundstation.learning.streaming import Finished, StreamingLearner, StreamState

RAW_COLUMNS = (
    "t",
    "north",
    "east",
    "up",
    "roll",
    "pitch",
    "yaw",
    "v_north",
    "v_east",
    "v_up",
    "roll_rate",
    "yaw_rate",
    "source",
)
"""The raw poses file's columns (seconds of the source's clock; metres north, east, up; radians; per second)."""
UPDATE_EVERY_S = 0.25
"""Wall time between two updates of the published mode (at least; an update that takes longer delays the next)."""


@dataclass(frozen=True)
class EndRules:
    """When a demonstration is over (module docstring)."""

    duration_s: float | None = None
    """Source seconds of demonstration, from its first sample."""
    still_s: float = 2.0
    """Set down (within ``floor_m`` of the floor) and still (slower than ``still_m_s``) this long, after having been
    carried (``moved_m`` from where it started); 0: never."""
    floor_m: float = 0.15
    still_m_s: float = 0.05
    moved_m: float = 0.3
    until_text: str | None = "carry: finished"
    """A STATUSTEXT that ends it (the SITL's carried mode says so at the end of its playback)."""
    silent_s: float | None = 5.0
    """No pose for this long (wall seconds) after the first one ends it: the capture stopped streaming."""


SPEED_WINDOW_S = 0.2
"""Without measured rates, a sample's speed is its displacement over at least this much of the source's time."""


class EndDetector:
    """Reads the samples as they come and says when the demonstration is over (and why), and where it began: a
    vehicle resting on the floor before it is picked up is not yet demonstrating."""

    def __init__(self, rules: EndRules) -> None:
        self.rules = rules
        self._start: WorldPose | None = None
        self.carried = False
        """It has been carried ``moved_m`` from where it started."""
        self._still_since: float | None = None
        self._recent: deque[WorldPose] = deque()
        self.rest_until_s: float | None = None
        """Source time of the last sample it rested on the floor before it was carried (None: it never did)."""
        self.still_from_s: float | None = None
        """Source time the final still part began (None if the demonstration did not end still)."""

    def _speed(self, p: WorldPose) -> float:
        """Measured, or estimated from the displacement since a sample :data:`SPEED_WINDOW_S` back."""
        measured = math.hypot(p.v_north_m_s, p.v_east_m_s, p.v_up_m_s)
        if math.isfinite(measured):
            return measured
        recent = self._recent
        recent.append(p)
        while len(recent) > 2 and p.t_s - recent[1].t_s >= SPEED_WINDOW_S:
            recent.popleft()
        then = recent[0]
        if p.t_s - then.t_s < SPEED_WINDOW_S:
            return math.nan
        return math.dist((p.north_m, p.east_m, p.up_m), (then.north_m, then.east_m, then.up_m)) / (p.t_s - then.t_s)

    def sample(self, p: WorldPose) -> str | None:
        """One sample; the reason it ends the demonstration, or None."""
        r = self.rules
        if self._start is None:
            self._start = p
        if r.duration_s is not None and p.t_s - self._start.t_s >= r.duration_s:
            return "duration"
        speed = self._speed(p)
        resting = p.up_m <= r.floor_m and speed <= r.still_m_s  # False while the speed is not known (NaN)
        if not self.carried:
            start = self._start
            self.carried = (
                math.dist((p.north_m, p.east_m, p.up_m), (start.north_m, start.east_m, start.up_m)) >= r.moved_m
            )
            if resting and not self.carried:
                self.rest_until_s = p.t_s
        if not (self.carried and resting and r.still_s > 0):
            self._still_since = None
            return None
        if self._still_since is None:
            self._still_since = p.t_s
        if p.t_s - self._still_since >= r.still_s:
            self.still_from_s = self._still_since
            return "set down"
        return None

    def text(self, text: str) -> str | None:
        """A STATUSTEXT; the reason it ends the demonstration, or None."""
        return (
            "vehicle finished" if self.rules.until_text is not None and text.strip() == self.rules.until_text else None
        )


def _raw_line(p: WorldPose) -> str:
    """One row of the raw poses file."""
    values = [getattr(p, f.name) for f in dataclasses.fields(p)]
    return ",".join(v if isinstance(v, str) else f"{v:.6f}" for v in values) + "\n"


def _fmt(v: float) -> str:
    return f"{v:.5f}"


def csv_text(frame: Frame, poses: list[WorldPose], t0_s: float) -> str:
    """The demonstration CSV of a frame: ``t,y,z,theta[,vy,vz,omega]`` or ``t,x,y,z,yaw,roll,pitch[,vx,vy,vz,
    yaw_rate]``, times from ``t0_s``; rates only when every sample has them (the readers' rule)."""
    with_rates = all(frame_sample(frame, p)[1] is not None for p in poses)
    names = list(frame.pose_names) + (["roll", "pitch"] if frame is FRAME_3D else [])
    rate_names = ["vy", "vz", "omega"] if frame is PLANAR else ["vx", "vy", "vz", "yaw_rate"]
    lines = [",".join(["t", *names, *(rate_names if with_rates else [])])]
    for p in poses:
        pose, rates = frame_sample(frame, p)
        extra = (p.roll_rad, p.pitch_rad) if frame is FRAME_3D else ()
        cells = [f"{p.t_s - t0_s:.4f}", *map(_fmt, pose + extra), *(map(_fmt, rates) if with_rates and rates else [])]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def as_written(frame: Frame, p: WorldPose, t0_s: float) -> tuple[float, tuple[float, ...], tuple[float, ...] | None]:
    """A sample as the CSV holds it (time from ``t0_s``, values rounded as written), so the streaming learner and
    ``gcs learn`` of the CSV see the same numbers."""
    pose, rates = frame_sample(frame, p)
    return (
        float(f"{p.t_s - t0_s:.4f}"),
        tuple(float(_fmt(v)) for v in pose),
        None if rates is None else tuple(float(_fmt(v)) for v in rates),
    )


def frame_of(poses: list[WorldPose]) -> Frame:
    """Planar while the horizontal track stays on the east axis (the file rule, local-frame allowance), else 3-D."""
    ne = np.array([[p.north_m, p.east_m] for p in poses])
    return PLANAR if stays_on_the_east_axis(ne, across_min_m=LOCAL_ACROSS_MIN_M) else FRAME_3D


@dataclass
class Demonstrated:
    """What :func:`demonstrate` gives back: the demonstration as written, its learning, why it ended, when."""

    finished: Finished | None
    frame: Frame
    samples: int
    end_reason: str
    end_wall_s: float
    """``time.perf_counter()`` when the end was detected (latency figures start here)."""
    demo_path: Path
    raw_path: Path
    updates: list[StreamState] = field(default_factory=list)
    lags_s: list[tuple[float, float]] = field(default_factory=list)
    """Per published update: how long after its arrival the oldest and the newest sample it was the first to
    include were published (the oldest waited longest)."""
    restarts: int = 0
    """Times the demonstration started again because another source took over."""
    problem: str | None = None
    """Why there is nothing learned (``finished`` None) although samples arrived: too short, say."""
    raw_error: str | None = None
    """The raw pose file could not be written whole (a full disk): its one-line error; the demonstration went on."""


class _Stream:
    """The state of one demonstration while it arrives: the samples kept, the learner fed from them, the
    detector of its beginning and end, the published updates."""

    def __init__(
        self, settings_for: Callable[[Frame], LearnSettings], rules: EndRules, frame: Frame | None, source: str
    ):
        self.settings_for, self.rules, self.fixed, self.source = settings_for, rules, frame, source
        self.frame = frame or PLANAR
        self.detector = EndDetector(rules)
        self.poses: list[WorldPose] = []
        self.arrived: list[float] = []
        self.learner = StreamingLearner(settings_for(self.frame), source)
        self.first = 0
        """Index of the first sample shown (after the rest on the floor before the pick-up)."""
        self.fed = 0
        self.updates: list[StreamState] = []
        self.lags: list[tuple[float, float]] = []

    def add(self, p: WorldPose) -> str | None:
        """A sample in arrival order (repeated or older times ignored); the reason it ends the demonstration."""
        if self.poses and p.t_s <= self.poses[-1].t_s:
            return None
        was_carried = self.detector.carried
        self.poses.append(p)
        self.arrived.append(time.perf_counter())
        ended = self.detector.sample(p)
        if self.detector.carried and not was_carried and self.detector.rest_until_s is not None:
            self._restart_learner(self.frame, first=self._index_at(self.detector.rest_until_s))
        return ended

    def _index_at(self, t_s: float) -> int:
        return next(k for k, p in enumerate(self.poses) if p.t_s >= t_s)

    def _restart_learner(self, frame: Frame, first: int) -> None:
        self.frame, self.first, self.fed = frame, first, first
        self.learner = StreamingLearner(self.settings_for(frame), self.source)

    def _feed(self) -> None:
        t0 = self.poses[self.first].t_s
        for p in self.poses[self.fed :]:
            self.learner.extend(*as_written(self.frame, p, t0))
        self.fed = len(self.poses)

    def update(self) -> StreamState | None:
        """Bring the published mode up to date (nothing while the vehicle rests on the floor, not yet carried)."""
        resting = not self.detector.carried and self.detector.rest_until_s is not None
        if resting or len(self.poses) <= self.fed:
            return None
        if self.fixed is None and self.frame is PLANAR and frame_of(self.poses[self.first :]) is FRAME_3D:
            self._restart_learner(FRAME_3D, self.first)  # the track left the east axis: learn it in 3-D instead
        first_new = self.fed
        self._feed()
        state = self.learner.update()
        if state is not None:
            published = time.perf_counter()
            self.updates.append(state)
            self.lags.append((published - self.arrived[first_new], published - self.arrived[self.fed - 1]))
        return state

    def shown(self) -> list[WorldPose]:
        """The samples that were the demonstration: from the pick-up to the set-down."""
        stop = len(self.poses)
        if self.detector.still_from_s is not None:
            stop = self._index_at(self.detector.still_from_s) + 1
        return self.poses[self.first : stop]

    def finish(self, demo_path: Path) -> tuple[Frame, Finished | None, str | None, int]:
        """Write the demonstration CSV and learn it to the end: (frame, learning, problem, samples)."""
        shown = self.shown()
        if not shown:
            return self.frame, None, None, 0
        frame = self.fixed or frame_of(shown)
        atomic_write_text(demo_path, csv_text(frame, shown, shown[0].t_s))
        if self.learner.frame is not frame:  # 3-D after all
            self._restart_learner(frame, self.first)
        self.learner.truncate(max(0, min(self.learner.samples, len(shown))))  # the still end cut
        self.fed = self.first + self.learner.samples
        self._feed_until(self.first + len(shown))
        try:
            return frame, self.learner.finish(_track_of(demo_path, frame)), None, len(shown)
        except DemoFormatError as exc:  # too short to learn from: said, with everything recorded kept
            return frame, None, str(exc), len(shown)

    def _feed_until(self, stop: int) -> None:
        t0 = self.poses[self.first].t_s
        for p in self.poses[self.fed : stop]:
            self.learner.extend(*as_written(self.frame, p, t0))
        self.fed = stop


def demonstrate(
    items: queue.Queue,
    *,
    settings_for: Callable[[Frame], LearnSettings],
    demo_path: Path,
    raw_path: Path,
    rules: EndRules = EndRules(),
    frame: Frame | None = None,
    stop: threading.Event | None = None,
    on_sample: Callable[[WorldPose], None] | None = None,
    on_update: Callable[[StreamState, float], None] | None = None,
    on_restart: Callable[[str], None] | None = None,
    update_every_s: float = UPDATE_EVERY_S,
) -> Demonstrated:
    """Record and learn until the demonstration ends (module docstring). ``items`` holds ``("pose", WorldPose)``,
    ``("text", str)``, ``("frame", Frame)`` and ``("end", reason)`` in arrival order (a link's or a pipe's reader
    thread puts them); ``frame`` fixes the frame (None: a frame the source declares before its poses, as a CSV
    header does, else by the data); ``on_update(state, lag_s)`` gets each published mode and how
    long after its arrival the oldest sample new to it was published. The demonstration runs from the pick-up
    (a vehicle resting on the floor is not yet demonstrating) to the set-down. When the poses' source changes (a
    motion-capture bridge heard after the vehicle's own estimate) it starts again from the new source's first
    sample (``on_restart(source)``; the raw file keeps every sample with its source). OutputError when the raw
    file cannot be created (one the disk stops taking is ``raw_error``: the demonstration goes on); Ctrl-C writes the demonstration so far, then goes on."""
    stop = stop or threading.Event()
    stream = _Stream(settings_for, rules, frame, str(demo_path))
    restarts = 0
    reason = "stopped"
    next_update = time.perf_counter() + update_every_s
    raw = _RawPoses(raw_path)
    interrupted: KeyboardInterrupt | None = None
    with raw:
        try:
            while not stop.is_set():
                try:
                    kind, value = items.get(timeout=0.05)
                except queue.Empty:
                    kind, value = "", None
                ended = None
                if kind == "end":
                    ended = value
                elif kind == "text":
                    ended = stream.detector.text(value)
                elif kind == "frame":  # the source declared its frame (a CSV header): "auto" follows it
                    if frame is None and not stream.poses:
                        frame = value
                        stream = _Stream(settings_for, rules, frame, str(demo_path))
                elif kind == "pose":
                    p: WorldPose = value
                    raw.write(_raw_line(p))
                    if stream.poses and p.source != stream.poses[-1].source:  # a capture system took over
                        stream, restarts = _Stream(settings_for, rules, frame, str(demo_path)), restarts + 1
                        if on_restart is not None:
                            on_restart(p.source)
                    ended = stream.add(p)
                    if on_sample is not None:
                        on_sample(p)
                elif stream.arrived and rules.silent_s is not None:
                    if time.perf_counter() - stream.arrived[-1] > rules.silent_s:
                        ended = "poses stopped"
                if ended:
                    reason = ended
                    break
                now = time.perf_counter()
                if now >= next_update:
                    next_update = now + update_every_s  # a period from the update's start: lag at most 2 updates
                    state = stream.update()
                    if state is not None and on_update is not None:
                        on_update(state, stream.lags[-1][0])
        except (KeyboardInterrupt, SystemError) as exc:  # Ctrl-C: what was shown is written below, then it goes on
            interrupted, reason = interrupt_behind(exc), "interrupted"
            if interrupted is None:
                raise
    end_wall = time.perf_counter()
    if interrupted is not None:
        shown = stream.shown()
        if shown:
            atomic_write_text(demo_path, csv_text(frame or frame_of(shown), shown, shown[0].t_s))
        raise interrupted
    current, finished, problem, samples = stream.finish(demo_path)
    return Demonstrated(
        finished,
        current,
        samples,
        reason,
        end_wall,
        demo_path,
        raw_path,
        stream.updates,
        stream.lags,
        restarts,
        problem,
        raw.error,
    )


class _RawPoses:
    """The raw pose file, a line per sample handed to the file as it comes (:class:`RecordFile`). A disk that
    refuses a line cuts the file at its last whole line and ends the writing, not the demonstration
    (:attr:`error`)."""

    def __init__(self, path: Path) -> None:
        try:
            self._file = RecordFile(path)
        except OSError as exc:
            raise OutputError(path, exc.strerror or str(exc)) from None
        self.write(",".join(RAW_COLUMNS) + "\n")

    @property
    def error(self) -> str | None:
        return None if self._file.error is None else str(self._file.error)

    def write(self, line: str) -> None:
        self._file.write(line.encode())

    def __enter__(self) -> _RawPoses:
        return self

    def __exit__(self, *exc: object) -> None:
        self._file.close()


def _track_of(path: Path, frame: Frame):
    """The demonstration file read back as ``gcs learn`` reads it."""
    if frame is PLANAR:
        from groundstation.ingest.planar import read_csv

        return read_csv(path)
    from groundstation.ingest.csv3d import read_csv3d

    return read_csv3d(path)
