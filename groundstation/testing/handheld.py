"""Randomised hand-held demonstrations, made the way other people make them, each with its truth.

:mod:`groundstation.testing.synthetic` makes the three sample demonstrations of
``missions/``; this module draws whole families of demonstrations from a
seed, to test learning on data we did not shape. A seed fixes three things:

* the **task** (:class:`Task`): 3 to 10 stations (a regular polygon of random
  size and rotation, or scattered at least 0.35 m apart), some rolled
  (partial rolls of 25-120 deg) or inverted (flips); a visit order (a tour, a
  tour repeated, back and forth, or random with repeats); a dwell per visit of
  0.3-3 s, or none at a pass-through corner (one where the path turns by 45-110 deg,
  taken without stopping); a start and an end either at a
  station or away from any, mid-leg (the recording starts on the way to the
  first station and stops shortly after leaving the last);
* the **person** (:class:`Person`): leg speeds 0.3-1.5 m/s; minimum-jerk legs
  or sloppier ones (asymmetric profiles, a hesitation part-way that dips the
  speed without stopping, an overshoot
  and a corrective move, a sideways bow); a bank of up to 12 deg toward the
  motion while carrying, following the lateral velocity or, flight-like, the
  lateral acceleration, with a lag; postural sway, tremor, roll wobble and a
  placement error at every visit;
* the **capture** (:class:`Capture`): 20-200 Hz, time-stamp jitter, marker
  noise, dropped samples and short drop-outs.

Motion is a sum of minimum-jerk submovements (Flash & Hogan 1985): one per leg
in position and one in roll, each starting when the previous ends plus the
dwell, or before it ends at a pass-through corner (superposed, so the corner
is taken without stopping); corrective and hesitation submovements are added
the same way. The truth is the stations and the visit order; a pass-through
corner is a visit. Everything is drawn from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from groundstation.testing.synthetic import min_jerk

DENSE_HZ = 500.0
"""Rate of the underlying continuous motion, before the capture samples it."""
MIN_SEPARATION_M = 0.35
HESITATION_ONSET = (0.5, 0.8)
"""A hesitation part-way: the second submovement starts at this fraction of the first (a stop would be a
subgoal by any account)."""
CLEARANCE_M = 0.15
"""Legs keep at least this far from the stations they do not visit."""
PASS_TURN_DEG = (45.0, 110.0)
"""Pass-through corners only where the path turns by this much: more needs a stop (a reversal), less is not a
corner anyone would see (a station passed straight through looks like transit)."""
PASS_ONSET = (0.8, 0.9)
"""At a pass-through corner the next leg starts at this fraction of the current leg (the corner is cut by a
few centimetres)."""
ARENA_Y_M = (-1.6, 1.6)
ARENA_Z_M = (0.6, 2.8)


@dataclass(frozen=True)
class Task:
    """What the demonstration shows: stations, the visits in order, and how it starts and ends."""

    stations: np.ndarray
    """(S, 3) station poses ``(y_m, z_m, theta_rad)``, theta in (-pi, pi]."""
    visits: tuple[int, ...]
    """Station of each visit, in order (pass-through corners included)."""
    dwell_s: tuple[float, ...]
    """Dwell at each visit; 0 at a pass-through corner."""
    start: np.ndarray | None
    """Off-station pose the approach to the first station comes from (recording starts mid-leg), or None."""
    end: np.ndarray | None
    """Off-station pose the last leg heads to (recording stops shortly after leaving), or None."""
    layout: str
    order: str


@dataclass(frozen=True)
class Person:
    """How this demonstrator carries the vehicle."""

    speed_m_s: tuple[float, float]
    profile: str
    """``minjerk`` or ``sloppy``."""
    bank_max_rad: float
    bank_mode: str
    """``velocity`` (bank follows the lateral speed) or ``acceleration`` (flight-like)."""
    bank_lag_s: float
    sway_m: float
    tremor_m: float
    wobble_rad: float
    placement_m: float
    roll_lead: float
    """Roll submovements start this fraction of the leg before (+) or after (-) the translation."""


@dataclass(frozen=True)
class Capture:
    """How the motion-capture system samples the motion."""

    rate_hz: float
    jitter: float
    """Time-stamp jitter, standard deviation as a fraction of the sample period."""
    noise_m: float
    noise_rad: float
    drop_fraction: float
    dropouts: int
    """Number of short drop-outs (0.05-0.4 s without samples)."""


@dataclass(frozen=True)
class HandheldDemo:
    """Samples ``(t, y, z, theta)`` of one demonstration and everything it was made from."""

    seed: int
    samples: np.ndarray
    task: Task
    person: Person
    capture: Capture
    visit_times_s: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    """(V, 2) per visit: when its leg ends (arrival, nominal at a pass-through corner) and when the next
    leg starts, in the samples' time (negative before the recording started)."""

    @property
    def expected_subgoals(self) -> int:
        """Number of distinct stations visited: the right number of subgoals."""
        return len(set(self.task.visits))

    @property
    def expected_sequence(self) -> list[int]:
        """Visit order with stations numbered by first visit and consecutive repeats collapsed."""
        return first_visit_sequence(self.task.visits)

    @property
    def families(self) -> dict[str, str]:
        """Labels of the families this demonstration belongs to (for failure reports)."""
        rolled = np.abs(self.task.stations[:, 2]) > math.radians(10)
        inverted = np.abs(self.task.stations[:, 2]) > math.radians(150)
        return {
            "layout": self.task.layout,
            "order": self.task.order,
            "profile": self.person.profile,
            "bank": f"{self.person.bank_mode}" if self.person.bank_max_rad > math.radians(2) else "none",
            "roll": "flip" if inverted.any() else ("partial" if rolled.any() else "level"),
            "pass_through": "yes" if min(self.task.dwell_s) == 0.0 else "no",
            "ends": ("away" if self.task.start is not None or self.task.end is not None else "station"),
            "rate": f"{self.capture.rate_hz:.0f}Hz",
        }

    def csv_text(self) -> str:
        """The demonstration as a CSV file's text (header ``t,y,z,theta``)."""
        rows = "\n".join(f"{r[0]:.5f},{r[1]:.5f},{r[2]:.5f},{r[3]:.5f}" for r in self.samples)
        return "t,y,z,theta\n" + rows + "\n"


def first_visit_sequence(visits: tuple[int, ...] | list[int]) -> list[int]:
    """Stations renumbered by first visit, consecutive repeats collapsed."""
    seen: list[int] = []
    out: list[int] = []
    for v in visits:
        if v not in seen:
            seen.append(v)
        k = seen.index(v)
        if not out or out[-1] != k:
            out.append(k)
    return out


# ---------------------------------------------------------------- the task


def _polygon(rng: np.random.Generator, n: int) -> np.ndarray:
    radius = rng.uniform(max(0.45, MIN_SEPARATION_M / (2 * math.sin(math.pi / n)) + 0.02), 1.1)
    phase = rng.uniform(0, 2 * math.pi)
    ang = phase + 2 * math.pi * np.arange(n) / n
    centre = np.array([rng.uniform(-0.3, 0.3), rng.uniform(1.5, 1.9)])
    pts = centre + radius * np.column_stack([np.cos(ang), np.sin(ang)])
    pts[:, 1] = np.clip(pts[:, 1], ARENA_Z_M[0], ARENA_Z_M[1])
    return pts


def _scatter(rng: np.random.Generator, n: int) -> np.ndarray:
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = np.array([rng.uniform(*ARENA_Y_M), rng.uniform(*ARENA_Z_M)])
        if all(np.linalg.norm(p - q) >= MIN_SEPARATION_M for q in pts):
            pts.append(p)
    return np.array(pts)


def _station_rolls(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    roll = np.zeros(n)
    if kind == "flip":
        roll[rng.choice(n, size=max(1, n // 3), replace=False)] = math.pi
    elif kind == "partial":
        k = int(rng.integers(1, min(3, n) + 1))
        roll[rng.choice(n, size=k, replace=False)] = rng.choice([-1, 1], k) * np.radians(rng.uniform(25, 120, k))
    return roll


def _visit_order(rng: np.random.Generator, n: int, kind: str) -> list[int]:
    tour = list(range(n))
    if kind == "tour":
        return tour + ([0] if rng.random() < 0.6 else [])
    if kind == "repeated":
        return tour * int(rng.integers(2, 4)) + [0]
    if kind == "back_and_forth":
        return tour + tour[-2::-1]
    order = [int(rng.integers(n))]
    target = int(rng.uniform(1.5, 3.0) * n)
    while len(order) < target or len(set(order)) < n:
        nxt = int(rng.integers(n))
        if nxt != order[-1]:
            order.append(nxt)
    return order


def _corner_deg(stations: np.ndarray, visits: list[int], k: int) -> float:
    """Turn of the path at visit ``k``, degrees (0: straight on, 180: back the way it came)."""
    a = stations[visits[k], :2] - stations[visits[k - 1], :2]
    b = stations[visits[k + 1], :2] - stations[visits[k], :2]
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def _off_station(rng: np.random.Generator, stations: np.ndarray) -> np.ndarray:
    while True:
        p = np.array([rng.uniform(*ARENA_Y_M), rng.uniform(*ARENA_Z_M)])
        if np.min(np.linalg.norm(stations[:, :2] - p, axis=1)) >= MIN_SEPARATION_M:
            return np.array([p[0], p[1], 0.0])


def _segment_clear(a: np.ndarray, b: np.ndarray, others: np.ndarray) -> bool:
    """No point of ``others`` (M, 2) within ``CLEARANCE_M`` of the segment from ``a`` to ``b``."""
    if others.shape[0] == 0:
        return True
    d = b - a
    tau = np.clip(((others - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
    closest = a + tau[:, None] * d
    return bool(np.min(np.linalg.norm(others - closest, axis=1)) >= CLEARANCE_M)


def _legs_clear(stations: np.ndarray, path: list[np.ndarray], visits: list[int | None]) -> bool:
    """Every leg keeps clear of the stations it does not start or end at."""
    for k in range(1, len(path)):
        ends = {v for v in (visits[k - 1], visits[k]) if v is not None}
        others = np.array([stations[j, :2] for j in range(stations.shape[0]) if j not in ends]).reshape(-1, 2)
        if not _segment_clear(path[k - 1][:2], path[k][:2], others):
            return False
    return True


def draw_task(rng: np.random.Generator) -> Task:
    """Stations, visit order, dwells, start and end of one demonstration (redrawn until no leg passes over
    a station it does not visit: whether that is a visit nobody could say)."""
    while True:
        task = _draw_task_once(rng)
        path = (
            ([task.start] if task.start is not None else [])
            + [task.stations[v] for v in task.visits]
            + ([task.end] if task.end is not None else [])
        )
        visits = (
            ([None] if task.start is not None else []) + list(task.visits) + ([None] if task.end is not None else [])
        )
        if _legs_clear(task.stations, path, visits):
            return task


def _draw_task_once(rng: np.random.Generator) -> Task:
    roll_kind = rng.choice(["level", "level", "level", "partial", "flip"])
    n = int(rng.integers(2 if roll_kind == "flip" else 3, 11))
    layout = "polygon" if rng.random() < 0.5 else "scatter"
    xy = _polygon(rng, n) if layout == "polygon" and n >= 3 else _scatter(rng, n)
    stations = np.column_stack([xy, _station_rolls(rng, n, roll_kind)])
    order = str(rng.choice(["tour", "repeated", "back_and_forth", "random"]))
    visits = _visit_order(rng, n, order)
    pass_p = rng.choice([0.0, 0.0, 0.25, 0.5])
    dwell = [float(rng.uniform(0.3, 3.0)) for _ in visits]
    for k in range(1, len(visits) - 1):
        turn = _corner_deg(stations, visits, k)
        if (
            rng.random() < pass_p
            and PASS_TURN_DEG[0] <= turn <= PASS_TURN_DEG[1]
            and abs(stations[visits[k], 2]) < 0.2
            and abs(stations[visits[k - 1], 2]) < 0.2
        ):
            dwell[k] = 0.0  # a pass-through corner (rolled stations and their neighbours are dwelt at)
    start = _off_station(rng, stations) if rng.random() < 0.3 else None
    end = _off_station(rng, stations) if rng.random() < 0.3 else None
    return Task(
        stations=stations, visits=tuple(visits), dwell_s=tuple(dwell), start=start, end=end, layout=layout, order=order
    )


def draw_person(rng: np.random.Generator) -> Person:
    """A demonstrator: speeds, profile, bank, hand imperfections."""
    lo = rng.uniform(0.3, 0.9)
    return Person(
        speed_m_s=(lo, min(1.5, lo + rng.uniform(0.1, 0.8))),
        profile=str(rng.choice(["minjerk", "sloppy"])),
        bank_max_rad=math.radians(rng.choice([0.0, rng.uniform(3, 12), rng.uniform(6, 12)])),
        bank_mode=str(rng.choice(["velocity", "velocity", "acceleration"])),
        bank_lag_s=float(rng.uniform(0.0, 0.25)),
        sway_m=float(rng.uniform(0.002, 0.008)),
        tremor_m=float(rng.uniform(0.0003, 0.0015)),
        wobble_rad=math.radians(rng.uniform(0.5, 3.0)),
        placement_m=float(rng.uniform(0.003, 0.012)),
        roll_lead=float(rng.uniform(-0.2, 0.3)),
    )


def draw_capture(rng: np.random.Generator) -> Capture:
    """A motion-capture set-up: rate, jitter, noise, dropped samples."""
    return Capture(
        rate_hz=float(rng.choice([20.0, 30.0, 50.0, 100.0, 120.0, 200.0, rng.uniform(20, 200)])),
        jitter=float(rng.uniform(0.0, 0.15)),
        noise_m=float(rng.uniform(0.0002, 0.001)),
        noise_rad=math.radians(rng.uniform(0.05, 0.5)),
        drop_fraction=float(rng.choice([0.0, rng.uniform(0.0, 0.05)])),
        dropouts=int(rng.integers(0, 4)),
    )


# ---------------------------------------------------------------- the motion


@dataclass
class _Motion:
    """Submovements ``(onset_s, duration_s, delta, warp)`` per channel (y, z, theta), plus bows."""

    moves: list[tuple[float, float, np.ndarray, float]] = field(default_factory=list)
    roll_moves: list[tuple[float, float, float, float]] = field(default_factory=list)
    bows: list[tuple[float, float, np.ndarray]] = field(default_factory=list)


def _profile(tau: np.ndarray, warp: float) -> np.ndarray:
    """Minimum-jerk position on [0, 1], time-warped by ``tau ** warp`` (1: symmetric)."""
    tau = np.clip(tau, 0.0, 1.0)
    return min_jerk(tau**warp)


def _roll_delta(a: float, b: float, rng: np.random.Generator) -> float:
    d = math.remainder(b - a, 2 * math.pi)
    if abs(abs(d) - math.pi) < 1e-6:  # a flip: either way round
        d = math.pi if rng.random() < 0.5 else -math.pi
    return d


def _leg(motion: _Motion, t0: float, a: np.ndarray, b: np.ndarray, person: Person, rng: np.random.Generator) -> float:
    """Submovements of one leg from pose ``a`` to pose ``b`` starting at ``t0``; returns its duration."""
    d = b[:2] - a[:2]
    dist = float(np.linalg.norm(d))
    speed = rng.uniform(*person.speed_m_s)
    d_roll = _roll_delta(a[2], b[2], rng) if abs(math.remainder(b[2] - a[2], 2 * math.pi)) > 1e-9 else 0.0
    dur = max(dist / speed, abs(d_roll) / rng.uniform(1.2, 2.5), 0.35)
    sloppy = person.profile == "sloppy"
    warp = rng.uniform(0.6, 1.7) if sloppy else 1.0
    if sloppy and rng.random() < 0.3 and dist > 0.3:  # hesitation part-way: two overlapping submovements
        f = rng.uniform(0.35, 0.65)
        motion.moves.append((t0, dur * f, d * f, warp))
        # the second starts while the first still moves at 40 % or more of its peak speed: a dip, not a stop
        motion.moves.append((t0 + dur * f * rng.uniform(*HESITATION_ONSET), dur * (1 - f) * 1.2, d * (1 - f), 1.0))
        dur = dur * f * 0.85 + dur * (1 - f) * 1.2
    elif sloppy and rng.random() < 0.5 and dist > 0.2:  # overshoot (or miss) and a corrective move
        miss = d / dist * rng.uniform(0.01, 0.04) + rng.normal(0, 0.01, 2)
        motion.moves.append((t0, dur, d + miss, warp))
        corr = rng.uniform(0.25, 0.5)
        motion.moves.append((t0 + dur * rng.uniform(0.8, 1.0), corr, -miss, 1.0))
        dur += corr * 0.6
    else:
        motion.moves.append((t0, dur, d, warp))
    if dist > 0.15:
        normal = np.array([-d[1], d[0]]) / dist
        amp = rng.normal(0, 0.03 if not sloppy else 0.06) * min(1.0, dist)
        motion.bows.append((t0, dur, normal * amp))
    if d_roll != 0.0:
        lead = person.roll_lead * dur
        r_dur = dur * rng.uniform(0.6, 1.0)
        motion.roll_moves.append((t0 - lead if t0 - lead > 0 else t0, r_dur, d_roll, rng.uniform(0.8, 1.25)))
    return dur


def _plan(task: Task, person: Person, rng: np.random.Generator):
    """All submovements of the task; returns motion, first pose, recording start and end times, visit times."""
    motion = _Motion()
    targets = [task.stations[v] + np.array([*rng.normal(0, person.placement_m, 2), 0.0]) for v in task.visits]
    last = len(targets) - 1
    t_rec0 = 0.0
    if task.start is None:  # the recording starts dwelling at the first station
        prev, t, first_leg = targets[0], task.dwell_s[0], 1
    else:
        prev, t, first_leg = task.start, 0.0, 0
    first = prev
    times = [(0.0, t)] if task.start is None else []
    for k in range(first_leg, last + 1):
        dur = _leg(motion, t, prev, targets[k], person, rng)
        if k == 0:
            t_rec0 = dur * rng.uniform(0.3, 0.7)  # the recording starts part-way along the approach
        arrive = t + dur
        if task.dwell_s[k] == 0.0 and k < last:
            t += dur * rng.uniform(*PASS_ONSET)  # pass-through corner: the next leg starts before this one ends
        else:
            t += dur + task.dwell_s[k]
        times.append((arrive, t))
        prev = targets[k]
    t_end = t
    if task.end is not None:  # the recording stops shortly after leaving the last station
        dur = _leg(motion, t, prev, task.end, person, rng)
        t_end = t + min(0.4, dur * rng.uniform(0.15, 0.3))
    return motion, first, t_rec0, t_end, np.array(times)


def _evaluate(motion: _Motion, first: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Intended pose ``(y, z, theta)`` at the uniform times ``t`` (the sum of all submovements).

    Each submovement is evaluated over its own duration only; its net displacement is added to everything
    after it through one cumulative sum, so an hour of motion costs no more than its submovements.
    """
    out = np.tile(first.astype(float), (t.shape[0], 1))
    after = np.zeros((t.shape[0] + 1, 3))

    def span(t0: float, dur: float) -> tuple[int, int]:
        return int(np.searchsorted(t, t0, "left")), int(np.searchsorted(t, t0 + dur, "right"))

    for t0, dur, delta, warp in motion.moves:
        i0, i1 = span(t0, dur)
        out[i0:i1, :2] += _profile((t[i0:i1] - t0) / dur, warp)[:, None] * delta[None, :]
        after[i1, :2] += delta
    for t0, dur, normal in motion.bows:
        i0, i1 = span(t0, dur)
        tau = np.clip((t[i0:i1] - t0) / dur, 0.0, 1.0)
        out[i0:i1, :2] += (16 * tau**2 * (1 - tau) ** 2)[:, None] * normal[None, :]
    for t0, dur, d_roll, warp in motion.roll_moves:
        i0, i1 = span(t0, dur)
        out[i0:i1, 2] += _profile((t[i0:i1] - t0) / dur, warp) * d_roll
        after[i1, 2] += d_roll
    return out + np.cumsum(after[:-1], axis=0)


def _band_noise(rng: np.random.Generator, n: int, rate_hz: float, lo_hz: float, hi_hz: float, rms: float) -> np.ndarray:
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    spec[(f < lo_hz) | (f > hi_hz)] = 0.0
    x = np.fft.irfft(spec, n)
    return x * (rms / (np.std(x) + 1e-12))


def _bank(pose: np.ndarray, person: Person) -> np.ndarray:
    """Roll the person adds toward the motion: following lateral velocity or acceleration, lagged."""
    if person.bank_max_rad == 0.0:
        return np.zeros(pose.shape[0])
    dt = 1.0 / DENSE_HZ
    drive = np.gradient(pose[:, 0], dt)
    if person.bank_mode == "acceleration":
        drive = np.gradient(drive, dt)
    peak = np.max(np.abs(drive))
    bank = person.bank_max_rad * drive / peak if peak > 0 else np.zeros_like(drive)
    if person.bank_lag_s > 0:  # first-order lag
        from scipy.signal import lfilter

        a = dt / (person.bank_lag_s + dt)
        bank = lfilter([a], [1.0, a - 1.0], bank)
    return bank


def _capture_times(t0: float, t1: float, cap: Capture, rng: np.random.Generator) -> np.ndarray:
    period = 1.0 / cap.rate_hz
    t = np.arange(t0, t1, period)
    t = t + np.clip(rng.normal(0, cap.jitter * period, t.shape[0]), -0.45 * period, 0.45 * period)
    keep = rng.random(t.shape[0]) >= cap.drop_fraction
    for _ in range(cap.dropouts):
        a = rng.uniform(t0, t1)
        keep &= ~((t > a) & (t < a + rng.uniform(0.05, 0.4)))
    keep[0] = keep[-1] = True
    t = np.sort(t[keep])
    return t[np.concatenate([[True], np.diff(t) > 1e-6])]


def generate(seed: int, task: Task | None = None, capture: Capture | None = None) -> HandheldDemo:
    """The demonstration of ``seed``: task, person and capture drawn (or given), motion made and sampled."""
    rng = np.random.default_rng(seed)
    drawn_task, person, drawn_capture = draw_task(rng), draw_person(rng), draw_capture(rng)
    task = task if task is not None else drawn_task
    cap = capture if capture is not None else drawn_capture
    motion, first, t_rec0, t_end, times = _plan(task, person, rng)
    t_dense = np.arange(0.0, t_end + 2.0 / DENSE_HZ, 1.0 / DENSE_HZ)
    pose = _evaluate(motion, first, t_dense)
    pose[:, 2] += _bank(pose, person)
    n = t_dense.shape[0]
    for axis in (0, 1):
        pose[:, axis] += _band_noise(rng, n, DENSE_HZ, 0.2, 1.0, person.sway_m)
        pose[:, axis] += _band_noise(rng, n, DENSE_HZ, 8.0, 12.0, person.tremor_m)
    pose[:, 2] += _band_noise(rng, n, DENSE_HZ, 0.2, 2.0, person.wobble_rad)
    t = _capture_times(t_rec0, t_end, cap, rng)
    samples = np.column_stack([np.interp(t, t_dense, pose[:, k]) for k in range(3)])
    samples[:, :2] += rng.normal(0, cap.noise_m, (t.shape[0], 2))
    samples[:, 2] += rng.normal(0, cap.noise_rad, t.shape[0])
    return HandheldDemo(
        seed=seed,
        samples=np.column_stack([t - t[0], samples]),
        task=task,
        person=person,
        capture=cap,
        visit_times_s=times - t[0],
    )


def long_task(rng: np.random.Generator, n_stations: int, n_visits: int) -> Task:
    """Scattered level stations, every pair joined by a clear leg, visited ``n_visits`` times in random
    order (long demonstrations)."""
    while True:
        xy = _scatter(rng, n_stations)
        stations = np.column_stack([xy, np.zeros(n_stations)])
        pairs = [(a, b) for a in range(n_stations) for b in range(a + 1, n_stations)]
        if all(_legs_clear(stations, [stations[a], stations[b]], [a, b]) for a, b in pairs):
            break
    visits = [int(rng.integers(n_stations))]
    while len(visits) < n_visits:
        nxt = int(rng.integers(n_stations))
        if nxt != visits[-1]:
            visits.append(nxt)
    return Task(
        stations=stations,
        visits=tuple(visits),
        dwell_s=tuple(rng.uniform(0.3, 3.0, n_visits)),
        start=None,
        end=None,
        layout="scatter",
        order="random",
    )


EVALUATION_SEEDS = range(1_000_000, 1_000_240)
"""The evaluation set: 240 demonstrations the defaults are never tuned on."""
TUNING_SEEDS = range(0, 100_000)
"""Seeds for tuning and development (disjoint from the evaluation set)."""
