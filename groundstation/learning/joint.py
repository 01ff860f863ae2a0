"""One mission from several flights of one route: the flights learned together, one set of subgoals shared by
all, one visit order, and the flights that do not fit named.

* The flights are joined into one demonstration (:func:`join_flights`): every flight in metres of the first
  flight's home (a flight with another home is shifted by the offset between the homes; flights without a home,
  a CSV, are taken to share the first one's origin), each flight its own segments, so nothing is interpolated
  across flights.
* When the flights hold more than ``MAX_OBSERVATIONS`` observations together, each keeps one sample in ``stride``
  (the least stride that fits), flight ``k`` starting at sample ``k mod stride`` of each segment, so the flights
  together still sample the route at the learning rate (:func:`thin_flights`).
* The joined demonstration is learned once with the frame's settings: the candidates come from every flight,
  each subgoal explains observations of any flight, and the post-processing merges what several flights
  visited.
* Each flight's own visits are read from its observations' subgoals (the visit rule of the post-processing); the
  one visit order is the flights' medoid sequence (least total edit distance to the others).
* A flight **fits** when its visits differ from the one order by at most ``max_edits`` (a quarter of the order's
  length, at least 1), at least ``MIN_SHARED`` of its observations are assigned to subgoals in the one order, and
  the action of at least ``MIN_EXPLAINED`` of them is explained by one of those subgoals better than by the
  likelihood's outlier floor (a posterior that lumps unrelated flights into a few subgoals assigns everything to
  them, but explains little).
  When some flights do not fit and at least two do, the route is learned again from the fitting flights only,
  and the others are named with the reason; when fewer than two fit, the route learned from all is given and every
  flight that does not fit is named (there is no shared route to speak of).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from groundstation.frames import Frame
from groundstation.ingest.track import Demonstration
from groundstation.learning.controller import action_sq_distances
from groundstation.learning.mission_match import log_mission_json
from groundstation.learning.pipeline import LearnResult, LearnSettings, learn_demonstration, subgoal_distances_m
from groundstation.learning.subgoals import visit_sequence
from vehicle_sim.protocol.geodesy import Home, offsets_from_home_m

MAX_OBSERVATIONS = 20_000
"""More observations than this over all flights and each flight is thinned (:func:`thin_flights`): many flights of
one route say the same thing again, and the learner's time grows with the observations."""
MIN_SHARED = 0.8
"""Share of a flight's observations that subgoals of the one visit order must explain for the flight to fit."""
MIN_EXPLAINED = 0.8
"""Share of a flight's observations whose action the route's subgoals must explain better than the outlier floor
(:func:`explained_by_route`) for the flight to fit. Flights of one generated route: 0.99 each; a flight of another
route joined to them: 0.51; five real flights of different routes joined (dronekit's replay log): 0.25-0.49."""


def edit_distance(a: Sequence[int], b: Sequence[int]) -> int:
    """Levenshtein distance (insertions, deletions, substitutions) between two sequences."""
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, start=1):
        diagonal, row[0] = row[0], i
        for j, y in enumerate(b, start=1):
            diagonal, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, diagonal + (x != y))
    return row[-1]


def medoid_sequence(sequences: Sequence[Sequence[int]]) -> tuple[int, ...]:
    """The sequence with the least total edit distance to the others (the first of equals)."""
    if not sequences:
        return ()
    totals = [sum(edit_distance(s, t) for t in sequences) for s in sequences]
    return tuple(sequences[int(np.argmin(totals))])


def home_offset_neu_m(home: Home | None, reference: Home | None) -> np.ndarray:
    """(3,) metres north, east, up of ``home`` from ``reference`` (zero when either is unknown)."""
    if home is None or reference is None:
        return np.zeros(3)
    north, east = offsets_from_home_m(home.lat_deg, home.lon_deg, reference)
    return np.array([float(north), float(east), home.alt_m - reference.alt_m])


def join_flights(demos: Sequence[Demonstration]) -> tuple[Demonstration, np.ndarray]:
    """One demonstration of all ``demos`` (module docstring) and ``(N,)`` the index of the flight of each sample.

    Each flight's times follow the previous flight's after a pause longer than the frame's gap (so no smoothing,
    hold or visit runs across two flights) and its segments are numbered after the previous flight's."""
    first = demos[0]
    frame = first.frame
    if any(d.frame is not frame for d in demos):
        raise ValueError("the flights of a joint learning must all be in one frame")
    if any(d.n == 0 for d in demos):
        raise ValueError("a flight of a joint learning has no samples")
    cols = list(frame.position_columns())
    pause_s = 2.0 * frame.max_gap_s + 1.0 if math.isfinite(frame.max_gap_s) else 1.0
    poses, segments, times, which = [], [], [], []
    t_next_s, seg_next = 0.0, 0
    for k, d in enumerate(demos):
        pose = d.pose.copy()
        pose[:, cols] += frame_offset_m(frame, d.home, first.home)[None, :]
        poses.append(pose)
        segments.append(d.segment + seg_next)
        times.append(d.t_s - d.t_s[0] + t_next_s)
        which.append(np.full(d.n, k, dtype=np.int64))
        seg_next += int(d.segment.max()) + 1
        t_next_s += d.duration_s + pause_s
    attitudes = [d.roll_pitch for d in demos]
    joined = Demonstration(
        t_s=np.concatenate(times),
        pose=np.vstack(poses),
        vel=np.vstack([d.vel for d in demos]),
        rate_hz=first.rate_hz,
        source=" + ".join(flight_name(d) for d in demos),
        frame=frame,
        segment=np.concatenate(segments),
        roll_pitch=None if any(a is None for a in attitudes) else np.vstack([a for a in attitudes if a is not None]),
        home=first.home,
        home_source=first.home_source,
    )
    return joined, np.concatenate(which)


def flight_name(demo: Demonstration) -> str:
    """``FILE`` for a one-flight file, ``FILE flight N`` for a flight of a log."""
    return demo.source if demo.flight is None else f"{demo.source} flight {demo.flight}"


def frame_offset_m(frame: Frame, home: Home | None, reference: Home | None) -> np.ndarray:
    """The offset of ``home`` from ``reference`` in the frame's position columns, metres."""
    neu = home_offset_neu_m(home, reference)
    return np.array([neu[("north", "east", "up").index(frame.world[c])] for c in frame.position_columns()])


def thinning_stride(demos: Sequence[Demonstration], max_observations: int) -> int:
    """The least stride (1: none) that brings the flights' observations to at most ``max_observations``."""
    total = sum(d.n for d in demos)
    return max(1, math.ceil(total / max(1, max_observations)))


def thin_demo(demo: Demonstration, stride: int, phase: int) -> Demonstration:
    """Every ``stride``-th sample of each segment of ``demo`` from sample ``phase mod stride`` (uniform again, at
    ``rate_hz / stride``); a segment shorter than the phase keeps its first sample."""
    if stride <= 1:
        return demo
    starts = np.concatenate([[0], np.flatnonzero(np.diff(demo.segment)) + 1])
    index_in_segment = np.arange(demo.n) - np.repeat(starts, np.diff(np.concatenate([starts, [demo.n]])))
    keep = index_in_segment % stride == phase % stride
    keep[starts] |= ~np.array([keep[a:b].any() for a, b in zip(starts, [*starts[1:], demo.n], strict=True)])
    return replace(
        demo,
        t_s=demo.t_s[keep],
        pose=demo.pose[keep],
        vel=demo.vel[keep],
        rate_hz=demo.rate_hz / stride,
        segment=demo.segment[keep],
        roll_pitch=None if demo.roll_pitch is None else demo.roll_pitch[keep],
    )


def thin_flights(demos: Sequence[Demonstration], max_observations: int) -> tuple[list[Demonstration], int]:
    """The flights thinned to at most about ``max_observations`` together (module docstring), and the stride."""
    stride = thinning_stride(demos, max_observations)
    return [thin_demo(d, stride, k) for k, d in enumerate(demos)], stride


@dataclass(frozen=True)
class FlightFit:
    """How one flight fits the route learned from all."""

    source: str
    flight: int
    observations: int
    sequence: tuple[int, ...]
    edits: int
    """Edit distance of its visits to the one visit order."""
    shared: float
    """Share of its observations assigned to subgoals of the one visit order."""
    explained: float
    """Share of its observations whose action a subgoal of the one visit order explains above the outlier floor."""
    fits: bool
    reason: str
    log_mission: list[dict[str, Any]] | None = None
    """The flight's own mission beside the route's subgoals (:func:`~groundstation.learning.mission_match.log_mission_json`),
    when its log holds one."""

    def as_json(self) -> dict[str, Any]:
        """The ``flights`` entry of the joint JSON object."""
        return {
            "file": self.source,
            "flight": self.flight,
            "observations": self.observations,
            "sequence": list(self.sequence),
            "edits": self.edits,
            "shared": round(self.shared, 4),
            "explained": round(self.explained, 4),
            "fits": self.fits,
            "reason": self.reason,
        } | ({} if self.log_mission is None else {"log_mission": self.log_mission})


@dataclass(frozen=True)
class JointResult:
    """The route learned from several flights: the joint learning run (its ``sequence`` is the one visit order)
    and how each flight fits."""

    result: LearnResult
    flights: tuple[FlightFit, ...]
    """Every flight given, the ones left out included (``fits`` False)."""
    timing_s: dict[str, float]
    stride: int = 1
    """Each flight kept one sample in ``stride`` (1: all; :func:`thin_flights`)."""

    def as_json(self) -> dict[str, Any]:
        """``gcs learn --joint --json``: the learning run's 3-D object (one visit order) with ``joint: true``,
        ``files``, ``flights`` (per flight: file, flight, observations, its own visits, edits, shared, explained, fits,
        reason, and ``log_mission`` when its log holds a mission), ``misfits`` (the flights left out, one line each) and ``observation_stride`` (1: every observation learned from;
        ``k``: one in ``k`` of each flight, the flights holding more than ``MAX_OBSERVATIONS`` together)."""
        out = self.result.as_json()
        out.pop("file", None)
        out.pop("flight", None)
        out.pop("log_mission", None)
        files = list(dict.fromkeys(f.source for f in self.flights))
        head = {"frame": out.pop("frame", self.result.frame.name), "joint": True, "files": files}
        head["observation_stride"] = self.stride
        misfits = [f"{f.source} flight {f.flight}: {f.reason}" for f in self.flights if not f.fits]
        return (
            head
            | out
            | {"flights": [f.as_json() for f in self.flights], "misfits": misfits}
            | {"timing_s": self.timing_s}
        )


def flight_sequences(result: LearnResult, which: np.ndarray, count: int) -> list[tuple[int, ...]]:
    """Each flight's own visits (the post-processing's visit rule on its observations)."""
    poses = {k: np.array(s.pose()) for k, s in enumerate(result.subgoals)}
    out = []
    for k in range(count):
        rows = which == k
        seq = visit_sequence(
            result.observation_subgoal[rows],
            result.demo.pose[rows],
            poses,
            result.frame.position_columns(),
            result.demo.rate_hz,
            result.settings.subgoals,
        )
        out.append(tuple(seq))
    return out


def explained_by_route(result: LearnResult, order: Sequence[int]) -> np.ndarray:
    """``(N,)`` whether the action of each observation of the learning run is explained by a subgoal of ``order``
    better than by the outlier floor (the sampler's log-likelihood: action comparison and locality)."""
    settings, demo = result.settings, result.demo
    route = sorted(set(order))
    if not route:
        return np.zeros(demo.n, dtype=bool)
    poses = np.array([result.subgoals[k].pose() for k in route])
    d2 = action_sq_distances(settings.controller, demo.pose, demo.vel, poses, result.scales, backend=settings.backend)
    loglik = -settings.effective_alpha * d2 - settings.locality_per_m * subgoal_distances_m(demo, poses)
    floor = settings.effective_outlier_nats
    return loglik.max(axis=1) > -floor if floor and floor > 0 else np.ones(demo.n, dtype=bool)


def judge_flights(
    demos: Sequence[Demonstration], result: LearnResult, which: np.ndarray, max_edits: int | None = None
) -> tuple[tuple[int, ...], list[FlightFit]]:
    """The one visit order and how each flight fits it (module docstring)."""
    sequences = flight_sequences(result, which, len(demos))
    order = medoid_sequence(sequences)
    allowed = max_edits if max_edits is not None else max(1, len(order) // 4)
    in_order = set(order)
    explained = explained_by_route(result, order)
    fits = []
    for k, (demo, seq) in enumerate(zip(demos, sequences, strict=True)):
        labels = result.observation_subgoal[which == k]
        shared = float(np.mean([int(g) in in_order for g in labels])) if labels.size else 0.0
        explained_share = float(np.mean(explained[which == k])) if labels.size else 0.0
        edits = edit_distance(seq, order)
        if edits > allowed:
            reason = f"its visits differ from the route's by {edits} (at most {allowed})"
        elif shared < MIN_SHARED:
            reason = f"only {shared:.0%} of it is assigned to the route's subgoals (at least {MIN_SHARED:.0%})"
        elif explained_share < MIN_EXPLAINED:
            reason = (
                f"the route's subgoals explain only {explained_share:.0%} of its motion (at least {MIN_EXPLAINED:.0%})"
            )
        else:
            reason = ""
        fits.append(
            FlightFit(demo.source, demo.flight or 1, demo.n, seq, edits, shared, explained_share, not reason, reason)
        )
    return order, fits


def with_log_missions(
    demos: Sequence[Demonstration], fits: Sequence[FlightFit], result: LearnResult
) -> list[FlightFit]:
    """Each flight's fit with its log's mission placed in the route's frame (the home of the joined flights)."""
    return [
        f
        if d.mission is None
        else replace(f, log_mission=log_mission_json(d.mission, result.demo.home, result.subgoals))
        for d, f in zip(demos, fits, strict=True)
    ]


def learn_joint(
    demos: Sequence[Demonstration], settings: LearnSettings | None = None, max_observations: int = MAX_OBSERVATIONS
) -> JointResult:
    """Learn one route from several flights (module docstring); ValueError when fewer than two flights are
    given."""
    if len(demos) < 2:
        raise ValueError(f"a joint learning needs two flights or more, got {len(demos)}")
    t0 = time.perf_counter()
    demos, stride = thin_flights(demos, max_observations)
    settings = settings if settings is not None else LearnSettings.for_frame(demos[0].frame)
    joined, which = join_flights(demos)
    result = learn_demonstration(joined, settings)
    order, fits = judge_flights(demos, result, which)
    kept = [d for d, f in zip(demos, fits, strict=True) if f.fits]
    if len(kept) < len(demos) and len(kept) >= 2:
        joined, which = join_flights(kept)
        result = learn_demonstration(joined, settings)
        order, refit = judge_flights(kept, result, which)
        again = iter(refit)
        fits = [next(again) if f.fits else f for f in fits]
    result = replace(result, sequence=order)
    fits = with_log_missions(demos, fits, result)
    timing = dict(result.timing_s) | {"total": time.perf_counter() - t0}
    return JointResult(result, tuple(fits), timing, stride)
