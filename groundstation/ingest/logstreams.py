"""From what a flight log holds to the flights worth learning from: the messy-log handling shared by the readers.

A reader (:mod:`~groundstation.ingest.tlog_streams`, :mod:`~groundstation.ingest.dataflash`,
:mod:`~groundstation.ingest.ulog`) turns a file into :class:`LogStreams`: positions, velocities, attitudes,
arming states and homes, each stamped with the vehicle's boot time and a boot number, invalid samples already
dropped. :func:`split_flights` then, for each boot,

1. orders every stream by time and drops repeated time stamps (the same message received over two links);
2. splits the boot into flights at arming: each armed interval is one flight, numbered 1, 2, ... through the
   whole log (a log without arming information is one flight per boot);
3. takes the flight's home from the log (the first home message during the flight, else the last before it),
   or, failing that, the first position of the flight ("arming position", ArduPilot's own rule);
4. expresses positions in metres north, east, up of that home;
5. drops the parts on the ground: only the samples from the first to the last one more than
   ``takeoff_height_m`` above the ground level at arming are kept;
6. refuses, with a reason, flights too short or too small to hold anything to learn.

Boots are numbered by the readers with :func:`boot_numbers` from the message times in file order: a time that
goes back by more than ``REBOOT_BACKSTEP_S`` starts a new boot (the autopilot restarted; its clock began again).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from groundstation.frames import FRAME_3D
from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.log_mission import FlightMission, MissionLog
from groundstation.ingest.track import RawTrack
from vehicle_sim.protocol.angles import wrap_angle
from vehicle_sim.protocol.geodesy import Home, offsets_from_home_m

REBOOT_BACKSTEP_S = 1.0
"""A message time this much earlier than the latest one seen means the autopilot rebooted. Messages of one boot
arriving out of order over two links are a few hundred milliseconds apart at most."""

GLOBAL = "global"
"""Position columns ``(lat_deg, lon_deg, alt_m above mean sea level, alt_m above home or NaN)``."""
LOCAL = "local"
"""Position columns ``(north_m, east_m, up_m, NaN)`` of the autopilot's local origin."""


@dataclass(frozen=True)
class Stream:
    """Time-stamped samples of one quantity, in file order."""

    t_s: np.ndarray
    """(M,) vehicle boot time, seconds."""
    values: np.ndarray
    """(M, C) the samples."""
    boot: np.ndarray
    """(M,) boot number of each sample (see :func:`boot_numbers`)."""

    @staticmethod
    def empty(columns: int) -> Stream:
        """A stream without samples."""
        return Stream(np.empty(0), np.empty((0, columns)), np.empty(0, dtype=np.int64))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class Sample:
    """One sample taken from one log message, before streams are assembled.

    ``kind`` is ``"global"`` (lat_deg, lon_deg, alt_amsl_m, alt_above_home_m or NaN), ``"local"`` (north_m,
    east_m, up_m, NaN), ``"velocity_global"`` / ``"velocity_local"`` (north, east, up m/s, going with the
    position of that frame), ``"attitude"`` (roll, pitch, yaw rad), ``"armed"`` (1.0 or 0.0), ``"home"``
    (lat_deg, lon_deg, alt_amsl_m, then north_m, east_m, up_m in the local frame or NaN) or ``"no_fix"`` (a
    position message without a position).
    """

    kind: str
    t_s: float
    values: tuple[float, ...]


@dataclass(frozen=True)
class HomeFix:
    """A home the log states, with the boot time it was stated at."""

    t_s: float
    boot: int
    home: Home
    local_neu_m: tuple[float, float, float] | None = None
    """Home in the autopilot's local frame (north, east, up), when the message gives it."""


@dataclass(frozen=True)
class LogStreams:
    """Everything the 3-D ingest needs from one log file, as a reader found it."""

    source: str
    position_frame: str
    """:data:`GLOBAL` or :data:`LOCAL`."""
    position: Stream
    """(M, 4) see :data:`GLOBAL` / :data:`LOCAL`."""
    attitude: Stream
    """(K, 3) roll, pitch, yaw, radians."""
    velocity: Stream | None = None
    """(V, 3) north, east, up, metres per second, when the log has them."""
    armed: Stream | None = None
    """(J, 1) 1.0 armed, 0.0 disarmed: states (heartbeats) or events; None when the log has no arming data."""
    homes: tuple[HomeFix, ...] = ()
    notes: tuple[str, ...] = ()
    """What the reader dropped or noticed, one short sentence each."""
    mission: MissionLog | None = None
    """The missions and progress reports the log holds, if any."""


@dataclass(frozen=True)
class FlightSettings:
    """Tolerances of flight splitting; see the module docstring."""

    takeoff_height_m: float = 1.0
    """Height above the ground level at arming that counts as airborne (GPS/baro noise is well below this)."""
    min_airborne_s: float = 10.0
    """Shorter flights are refused."""
    min_extent_m: float = 5.0
    """A flight shorter than ``min_airborne_s`` whose airborne track spans less than this (diagonal of its bounding
    box) is refused as a take-off, hover and landing in place; a longer one is learned (a hover of 10 s or more in
    place is a subgoal: a pilot holding LOITER is demonstrating that point)."""


@dataclass(frozen=True)
class RawFlight:
    """One flight of a log: its airborne track in metres of its home."""

    index: int
    """1-based number of the flight in the log."""
    track: RawTrack
    home: Home | None
    home_source: str
    boot: int
    armed_s: tuple[float, float]
    """Boot times of arming and disarming (+inf when the log ends armed)."""
    mission: FlightMission | None = None
    """The mission the log holds for this flight, with the items reported reached during it."""


@dataclass(frozen=True)
class SkippedFlight:
    """A flight that holds nothing to learn, and why."""

    index: int
    reason: str


@dataclass(frozen=True)
class FlightLog:
    """The flights found in one log."""

    source: str
    flights: tuple[RawFlight, ...]
    skipped: tuple[SkippedFlight, ...]
    notes: tuple[str, ...] = field(default=())

    def refusal(self) -> str:
        """One line saying why no flight of this log can be learned from."""
        if not self.skipped:
            return "no flight found (no positions while armed)"
        parts = [f"flight {s.index}: {s.reason}" for s in self.skipped]
        return "nothing to learn: " + "; ".join(parts)


def require_file(path: Path) -> None:
    """:class:`DemoFormatError` unless ``path`` is a non-empty file."""
    if not path.is_file():
        raise DemoFormatError(path, None, "no such file")
    if path.stat().st_size == 0:
        raise DemoFormatError(path, None, "file is empty")


def boot_numbers(t_file_order_s: np.ndarray, backstep_s: float = REBOOT_BACKSTEP_S) -> np.ndarray:
    """Boot number of each message from its time in file order: +1 whenever time goes back by ``backstep_s``."""
    t = np.asarray(t_file_order_s, dtype=np.float64)
    if t.size == 0:
        return np.empty(0, dtype=np.int64)
    boots = np.zeros(t.shape[0], dtype=np.int64)
    latest, boot = t[0], 0
    for i in range(1, t.shape[0]):  # sequential by nature: the latest time depends on the boot so far
        if t[i] < latest - backstep_s:
            boot += 1
            latest = t[i]
        else:
            latest = max(latest, t[i])
        boots[i] = boot
    return boots


def streams_from_samples(samples: list[Sample], kinds: tuple[str, ...]) -> dict[str, Stream]:
    """One :class:`Stream` per kind; boots numbered over all ``samples`` in file order (so that a reboot numbers
    every stream alike). One pass over the samples (a 30-minute log holds about 60,000)."""
    boots = boot_numbers(np.array([s.t_s for s in samples]))
    picks: dict[str, list[int]] = {kind: [] for kind in kinds}
    for i, s in enumerate(samples):
        pick = picks.get(s.kind)
        if pick is not None:
            pick.append(i)
    out: dict[str, Stream] = {}
    for kind, pick in picks.items():
        chosen = [samples[i] for i in pick]
        width = len(chosen[0].values) if chosen else 1
        out[kind] = Stream(
            t_s=np.fromiter((s.t_s for s in chosen), dtype=np.float64, count=len(chosen)),
            values=np.fromiter(
                itertools.chain.from_iterable(s.values for s in chosen), dtype=np.float64, count=len(chosen) * width
            ).reshape(-1, width),
            boot=boots[np.asarray(pick, dtype=np.int64)] if pick else np.empty(0, dtype=np.int64),
        )
    return out


def assemble_streams(
    source: str,
    samples: list[Sample],
    notes: list[str],
    position_names: str,
    attitude_names: str,
    no_fix_reason: str,
    mission: MissionLog | None = None,
) -> LogStreams:
    """:class:`LogStreams` from a reader's samples: global positions when there are any, else local ones.

    Raises :class:`~groundstation.ingest.planar.DemoFormatError` naming the messages (``position_names``,
    ``attitude_names``) when the log has no position (saying ``no_fix_reason`` when it has only positions
    without a fix) or no attitude.
    """
    kinds_seen = {s.kind for s in samples}
    frame, vel_kind = (GLOBAL, "velocity_global") if GLOBAL in kinds_seen else (LOCAL, "velocity_local")
    if frame not in kinds_seen:
        raise DemoFormatError(
            source,
            None,
            f"no {position_names} with a position in this log"
            + (f" ({no_fix_reason})" if "no_fix" in kinds_seen else ""),
        )
    if "attitude" not in kinds_seen:
        raise DemoFormatError(source, None, f"no {attitude_names}: the heading is unknown")
    streams = streams_from_samples(samples, (frame, vel_kind, "attitude", "armed", "home"))
    home = streams["home"]
    homes = tuple(
        HomeFix(
            t_s=float(t),
            boot=int(b),
            home=Home(float(v[0]), float(v[1]), float(v[2])),
            local_neu_m=(v[3], v[4], v[5]) if np.all(np.isfinite(v[3:6])) else None,
        )
        for t, v, b in zip(home.t_s, home.values, home.boot, strict=True)
    )
    return LogStreams(
        source=source,
        position_frame=frame,
        position=streams[frame],
        attitude=streams["attitude"],
        velocity=streams[vel_kind] if streams[vel_kind].n else None,
        armed=streams["armed"] if streams["armed"].n else None,
        homes=homes,
        notes=tuple(notes),
        mission=mission,
    )


def in_boot(stream: Stream, boot: int) -> tuple[np.ndarray, np.ndarray, int]:
    """``(t_s, values, duplicates)`` of one boot: time-ordered, repeated time stamps dropped (first kept)."""
    sel = stream.boot == boot
    t, v = stream.t_s[sel], stream.values[sel]
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, dtype=bool)
    return t[keep], v[keep], int(np.count_nonzero(~keep))


def armed_intervals(t_s: np.ndarray, armed: np.ndarray) -> list[tuple[float, float]]:
    """Intervals ``(start, end)`` from the first of consecutive armed samples to the next disarmed one (+inf when
    the record ends armed). A record that starts armed starts its first flight at its first arming sample (a
    heartbeat comes every second, an arming event at arming)."""
    intervals: list[tuple[float, float]] = []
    start: float | None = None
    for k in range(t_s.shape[0]):
        if armed[k] and start is None:
            start = float(t_s[k])
        elif not armed[k] and start is not None:
            intervals.append((start, float(t_s[k])))
            start = None
    if start is not None:
        intervals.append((start, math.inf))
    return intervals


def choose_home(homes: tuple[HomeFix, ...], boot: int, start: float, end: float) -> HomeFix | None:
    """The first home stated during ``[start, end]`` of ``boot``, else the last stated before it."""
    fixes = [h for h in homes if h.boot == boot]
    during = [h for h in fixes if start <= h.t_s <= end]
    if during:
        return min(during, key=lambda h: h.t_s)
    before = [h for h in fixes if h.t_s < start]
    return max(before, key=lambda h: h.t_s) if before else None


IN_THE_AIR_M = 1.0
"""Height above home (as the autopilot logs it) at the first fix past which a log without a home began in the
air."""


def to_home_frame(frame: str, values: np.ndarray, fix: HomeFix | None) -> tuple[np.ndarray, Home | None, str]:
    """Positions ``(M, 3)`` north, east, up of the flight's home, that home, and where it came from."""
    if frame == GLOBAL:
        rel0 = float(values[0, 3])
        if fix is not None:
            home, source = fix.home, "log"
        elif math.isfinite(rel0) and abs(rel0) > IN_THE_AIR_M:  # a ground station that connected after take-off
            home = Home(float(values[0, 0]), float(values[0, 1]), float(values[0, 2]) - rel0)
            source = (
                f"first position, {rel0:.1f} m up: the log begins in the air (height from the autopilot's "
                "height above home; north and east from this point, not from home)"
            )
        else:
            home = Home(
                float(values[0, 0]), float(values[0, 1]), float(values[0, 2]) - (rel0 if math.isfinite(rel0) else 0.0)
            )
            source = "arming position"
        north, east = offsets_from_home_m(values[:, 0], values[:, 1], home)
        up = values[:, 2] - home.alt_m
        # the autopilot's own height above its home is the better altitude when logged
        up = np.where(np.isfinite(values[:, 3]), values[:, 3], up)
        return np.column_stack([north, east, up]), home, source
    if fix is not None and fix.local_neu_m is not None:
        return values[:, :3] - np.array(fix.local_neu_m), fix.home, "log"
    return values[:, :3] - values[0, :3], None, "arming position (local frame, no latitude/longitude)"


def airborne_span(up_m: np.ndarray, t_s: np.ndarray, arm_s: float, takeoff_height_m: float) -> tuple[int, int, float]:
    """``(first, last + 1, ground_m)``: the samples above the ground level at arming by more than
    ``takeoff_height_m``, and that ground level.

    The ground level is the median height over the first second after arming, or home level (0) when the log
    begins already in the air. ``first == last + 1 == 0`` when the vehicle never left the ground.
    """
    first_second = t_s <= (t_s[0] if not math.isfinite(arm_s) else arm_s) + 1.0
    ground = float(np.median(up_m[first_second])) if first_second.any() else 0.0
    if ground > takeoff_height_m:
        ground = 0.0
    above = np.flatnonzero(up_m - ground > takeoff_height_m)
    if above.size == 0:
        return 0, 0, ground
    return int(above[0]), int(above[-1]) + 1, ground


def interpolate_columns(t_to: np.ndarray, t_from: np.ndarray, values: np.ndarray, angle_cols: tuple[int, ...] = ()):
    """Linear interpolation of ``values (K, C)`` onto ``t_to``; angle columns unwrapped first and wrapped after."""
    out = np.empty((t_to.shape[0], values.shape[1]))
    for c in range(values.shape[1]):
        col = np.unwrap(values[:, c]) if c in angle_cols else values[:, c]
        out[:, c] = np.interp(t_to, t_from, col)
        if c in angle_cols:
            out[:, c] = wrap_angle(out[:, c])
    return out


def _flight_track(streams: LogStreams, boot: int, t: np.ndarray, pos: np.ndarray) -> RawTrack | str:
    """The raw track of one flight's airborne samples, or the reason there is none."""
    t_att, att, _ = in_boot(streams.attitude, boot)
    if t_att.size < 2:
        return "no attitude (heading) samples"
    vel = None
    if streams.velocity is not None:
        t_vel, v, _ = in_boot(streams.velocity, boot)
        if t_vel.size >= 2 and t_vel[0] <= t[0] + 1.0 and t_vel[-1] >= t[-1] - 1.0:
            vel = interpolate_columns(t, t_vel, v)
    rpy = interpolate_columns(t, t_att, att, angle_cols=(0, 1, 2))
    return RawTrack(
        t_s=t,
        pose=np.column_stack([pos, rpy[:, 2]]),
        vel=None if vel is None else np.column_stack([vel, np.full(t.shape[0], np.nan)]),  # yaw rate derived
        source=streams.source,
        roll_pitch=rpy[:, :2],
        frame=FRAME_3D,
    )


def _one_flight(
    streams: LogStreams,
    boot: int,
    index: int,
    interval: tuple[float, float],
    t_pos: np.ndarray,
    pos_values: np.ndarray,
    settings: FlightSettings,
) -> RawFlight | SkippedFlight:
    start, end = interval
    sel = (t_pos >= start) & (t_pos <= end)
    if np.count_nonzero(sel) < 2:
        return SkippedFlight(index, "no valid position while armed (no GPS or other position fix)")
    t, values = t_pos[sel], pos_values[sel]
    fix = choose_home(streams.homes, boot, start, end)
    pos, home, home_source = to_home_frame(streams.position_frame, values, fix)
    a, b, ground = airborne_span(pos[:, 2], t, start, settings.takeoff_height_m)
    if b - a < 2:
        return SkippedFlight(
            index, f"never rose {settings.takeoff_height_m:g} m above the ground ({t[-1] - t[0]:.0f} s armed)"
        )
    t, pos = t[a:b], pos[a:b]
    airborne_s = float(t[-1] - t[0])
    horizontal = float(math.hypot(np.ptp(pos[:, 0]), np.ptp(pos[:, 1])))
    vertical = float(np.ptp(pos[:, 2]))
    rise = float(pos[:, 2].max() - ground)
    if math.hypot(horizontal, vertical) < settings.min_extent_m and airborne_s < settings.min_airborne_s:
        return SkippedFlight(
            index,
            f"moved only {horizontal:.2f} m horizontally and rose {rise:.1f} m in "
            f"{airborne_s:.0f} s in the air: a take-off, hover and landing in place",
        )
    if airborne_s < settings.min_airborne_s:
        return SkippedFlight(index, f"only {airborne_s:.1f} s in the air (at least {settings.min_airborne_s:g} s)")
    track = _flight_track(streams, boot, t, pos)
    if isinstance(track, str):
        return SkippedFlight(index, track)
    mission = streams.mission.for_flight(boot, float(t_pos[sel][0]), float(t_pos[sel][-1])) if streams.mission else None
    return RawFlight(
        index=index, track=track, home=home, home_source=home_source, boot=boot, armed_s=interval, mission=mission
    )


def split_flights(streams: LogStreams, settings: FlightSettings = FlightSettings()) -> FlightLog:
    """The flights of a log (see the module docstring); refused ones come back in ``skipped`` with a reason."""
    flights: list[RawFlight] = []
    skipped: list[SkippedFlight] = []
    notes = list(streams.notes)
    boots = np.unique(streams.position.boot)
    if boots.size > 1:
        notes.append(f"{boots.size - 1} reboot(s): the autopilot's clock went back")
    duplicates = 0
    index = 0
    for boot in boots:
        t_pos, pos_values, dup = in_boot(streams.position, int(boot))
        duplicates += dup
        if streams.armed is not None and np.any(streams.armed.boot == boot):
            t_arm, armed, _ = in_boot(streams.armed, int(boot))
            intervals = armed_intervals(t_arm, armed[:, 0] > 0.5)
        else:
            intervals = [(-math.inf, math.inf)]
            notes.append("no arming information: each boot is one flight")
        for interval in intervals:
            index += 1
            result = _one_flight(streams, int(boot), index, interval, t_pos, pos_values, settings)
            if isinstance(result, RawFlight):
                flights.append(result)
            else:
                skipped.append(result)
    if duplicates:
        notes.append(f"{duplicates} repeated position sample(s) dropped (the same message over two links)")
    return FlightLog(source=streams.source, flights=tuple(flights), skipped=tuple(skipped), notes=tuple(notes))
