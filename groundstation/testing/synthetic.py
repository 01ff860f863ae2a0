"""Synthetic hand-held demonstrations (square, cluttered, flip) like the paper's.

A person carries the vehicle between stations in the vertical y-z plane:
minimum-jerk moves between stations with a slight sideways bow and a
random duration, dwells of random length at each station, and the imperfections
of a hand: postural sway (0.2-1 Hz, about 6 mm), physiological tremor
(8-12 Hz, about 1 mm), a placement error of about 1 cm per visit, small roll
wobble; plus motion-capture marker noise (0.5 mm, 0.2 deg) and time-stamp
jitter (1 ms) at 100 Hz. Used by ``missions/make_demos.py`` (the sample data),
the benchmarks and the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RATE_HZ = 100.0
SQUARE = [(-0.5, 1.0, 0.0), (0.5, 1.0, 0.0), (0.5, 2.0, 0.0), (-0.5, 2.0, 0.0)]
FLIP = [(0.0, 1.0, 0.0), (0.0, 2.0, math.pi)]


@dataclass(frozen=True)
class Visit:
    """Dwell at a station for ``dwell_s`` after arriving over ``move_s``."""

    station: int
    move_s: float
    dwell_s: float


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile on [0, 1]."""
    return 10 * tau**3 - 15 * tau**4 + 6 * tau**5


def band_noise(rng: np.random.Generator, n: int, lo_hz: float, hi_hz: float, rms: float) -> np.ndarray:
    """Gaussian noise band-limited to [lo, hi] Hz with the given RMS."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / RATE_HZ)
    spec[(f < lo_hz) | (f > hi_hz)] = 0.0
    x = np.fft.irfft(spec, n)
    return x * (rms / (np.std(x) + 1e-12))


def synthesize(
    stations: list[tuple[float, float, float]],
    visits: list[Visit],
    first_dwell_s: float,
    rng: np.random.Generator,
    roll_turns: list[float] | None = None,
) -> np.ndarray:
    """Samples ``(t, y, z, theta)`` of a carried demonstration."""
    segs: list[np.ndarray] = []
    start = np.array(stations[visits[0].station][:2]) + rng.normal(0, 0.01, 2)
    theta = stations[visits[0].station][2]
    n0 = int(first_dwell_s * RATE_HZ)
    segs.append(np.column_stack([np.full(n0, start[0]), np.full(n0, start[1]), np.full(n0, theta)]))
    pos = start
    for k, v in enumerate(visits[1:], start=1):
        target = np.array(stations[v.station][:2]) + rng.normal(0, 0.01, 2)
        turn = roll_turns[k - 1] if roll_turns else 0.0
        theta_target = theta + turn
        n_move = int(v.move_s * RATE_HZ)
        tau = np.arange(1, n_move + 1) / n_move
        s = min_jerk(tau)
        d = target - pos
        normal = np.array([-d[1], d[0]]) / (np.linalg.norm(d) + 1e-9)
        bow = rng.normal(0, 0.04) * np.sin(math.pi * tau)
        path = pos[None, :] + s[:, None] * d[None, :] + bow[:, None] * normal[None, :]
        th = theta + s * (theta_target - theta)
        segs.append(np.column_stack([path, th]))
        n_dwell = int(v.dwell_s * RATE_HZ)
        segs.append(
            np.column_stack([np.full(n_dwell, target[0]), np.full(n_dwell, target[1]), np.full(n_dwell, theta_target)])
        )
        pos, theta = target, theta_target
    body = np.vstack(segs)
    n = body.shape[0]
    for axis in (0, 1):
        body[:, axis] += band_noise(rng, n, 0.2, 1.0, 0.006) + band_noise(rng, n, 8.0, 12.0, 0.001)
        body[:, axis] += rng.normal(0, 0.0005, n)
    body[:, 2] += band_noise(rng, n, 0.2, 2.0, math.radians(2.0)) + rng.normal(0, math.radians(0.2), n)
    t = np.arange(n) / RATE_HZ
    # time stamps of a real capture system jitter a little
    t = t + rng.uniform(-0.001, 0.001, n)
    t[0] = 0.0
    t = np.maximum.accumulate(t + np.arange(n) * 1e-9)
    return np.column_stack([t, body])


def square(rng: np.random.Generator) -> tuple[np.ndarray, list, list[int]]:
    """Around the square once, back to the first corner."""
    order = [0, 1, 2, 3, 0]
    visits = [Visit(order[0], 0.0, 0.0)] + [Visit(s, rng.uniform(1.6, 2.2), rng.uniform(1.2, 1.8)) for s in order[1:]]
    return synthesize(SQUARE, visits, 1.5, rng), SQUARE, order


def cluttered(rng: np.random.Generator, moves: int = 14) -> tuple[np.ndarray, list, list[int]]:
    """Randomly among the four corners (diagonals included), ``moves`` moves."""
    order = [0]
    while len(order) < moves + 1:
        nxt = int(rng.integers(0, 4))
        if nxt != order[-1]:
            order.append(nxt)
    visits = [Visit(order[0], 0.0, 0.0)] + [Visit(s, rng.uniform(1.4, 2.4), rng.uniform(0.6, 1.8)) for s in order[1:]]
    return synthesize(SQUARE, visits, 1.2, rng), SQUARE, order


def flip(rng: np.random.Generator) -> tuple[np.ndarray, list, list[int]]:
    """Bottom (upright) -> top (inverted) -> bottom, rolling the same way: a full flip."""
    order = [0, 1, 0]
    visits = [
        Visit(0, 0.0, 0.0),
        Visit(1, rng.uniform(1.6, 2.0), rng.uniform(1.8, 2.4)),
        Visit(0, rng.uniform(1.6, 2.0), rng.uniform(1.8, 2.4)),
    ]
    data = synthesize(FLIP, visits, 2.0, rng, roll_turns=[math.pi, math.pi])
    return data, FLIP, order


MAKERS = {"square": square, "cluttered": cluttered, "flip": flip}
