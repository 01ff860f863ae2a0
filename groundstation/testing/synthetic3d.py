"""Synthetic ArduCopter-like mission flights, with their truth (the waypoints), for tests and benchmarks.

A copter flies a waypoint mission the way ArduCopter's AUTO mode does with its default parameters: straight
legs at ``WPNAV_SPEED`` 5 m/s horizontally, climbing at ``WPNAV_SPEED_UP`` 2.5 m/s and descending at
``WPNAV_SPEED_DN`` 1.5 m/s (a leg's speed is scaled so that neither limit is exceeded, so it stays straight),
accelerating at ``WPNAV_ACCEL`` 2.5 m/s^2, turning toward the next waypoint 2-10 m before reaching the current
one (the corner cut of the S-curve navigator; the copter reports the waypoint reached there; into or out of a
vertical leg, whose corner is not blended, within ``WPNAV_RADIUS`` 2 m) after slowing to the speed the
corner's blend arc allows at that acceleration, facing the
waypoint it flies to (``WP_YAW_BEHAVIOR`` 2). Each flight: a few seconds armed on the ground, a vertical take-off
to ``takeoff_alt_m``, the mission ``laps`` times, then RTL (to 15 m, home, descent, 0.5 m/s below 10 m as
``LAND_SPEED``), a few seconds on the ground and disarm. Wind gusts push the copter (its velocity loop rejects
them with a lag); the log's position is the GPS track: truth plus a slowly wandering error of about a metre per
horizontal axis (0.5 m vertically) and 0.2 m of jitter.

:func:`simulate_log` gives the rows a 10 Hz log would hold (:class:`LogRows`); the writers in
:mod:`groundstation.testing.synthetic3d_files` turn them into a real ``.tlog``, DataFlash ``.bin`` or CSV, with
the pathologies of real logs on request (no fix at the start, reboots, duplicate links, gaps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from vehicle_sim.protocol.geodesy import DEFAULT_HOME, Home

SIM_RATE_HZ = 20.0
LOG_RATE_HZ = 10.0


@dataclass(frozen=True)
class CopterLimits:
    """ArduCopter's default navigation parameters (WPNAV_*, LAND_*), SI units."""

    speed_m_s: float = 5.0
    climb_m_s: float = 2.5
    descent_m_s: float = 1.5
    accel_m_s2: float = 2.5
    accel_z_m_s2: float = 1.0
    land_speed_m_s: float = 0.5
    land_alt_low_m: float = 10.0
    rtl_alt_m: float = 15.0
    wp_radius_m: float = 2.0
    """WPNAV_RADIUS: a waypoint whose corner is not blended (into or out of a vertical leg) is reached this close."""
    yaw_rate_rad_s: float = math.radians(90.0)
    velocity_gain_1_s: float = 2.0
    """Bandwidth of the velocity loop that rejects gusts."""
    position_gain_1_s: float = 1.0
    """POS_XY_P: the position loop of a hold (LOITER, a waypoint's hold time)."""
    cross_track_gain_1_s: float = 0.0
    """Correction toward the leg's line per metre off it (ArduCopter's position controller following a target that
    moves along the track, so wind does not push the vehicle off its line); 0: pure pursuit of the waypoint (the
    earlier generator)."""


@dataclass(frozen=True)
class FlightPlan:
    """One mission, flown ``laps`` times per flight, ``flights`` times per log."""

    waypoints: np.ndarray
    """(W, 3) north, east, up of home, metres."""
    takeoff_alt_m: float = 10.0
    laps: int = 2
    flights: int = 1
    reach_radius_m: float = 0.0
    """A waypoint is also reached within this distance (WPNAV_RADIUS); 0: only at the corner cut."""
    ground_s: tuple[float, float] = (3.0, 8.0)
    """Range of the time armed on the ground before take-off and after landing."""
    between_flights_s: tuple[float, float] = (20.0, 40.0)
    """Range of the time disarmed between flights."""
    cut_m: tuple[float, float] = (2.0, 10.0)
    """Range of the corner-cut distance."""
    limits: CopterLimits = field(default_factory=CopterLimits)
    gps_sigma_m: tuple[float, float] = (1.0, 0.5)
    """Standard deviation of the logged track's wandering error per horizontal axis (GPS) and vertically
    (barometer-aided, so smaller)."""
    gust_m_s2: float = 0.8
    """Standard deviation of the gusts' acceleration."""
    end_hover_s: float = 0.0
    """Seconds held at the last waypoint before the end (a NAV_LOITER_TIME, or a pilot pausing in LOITER); 0: none."""
    end: str = "rtl"
    """After the last waypoint: ``"rtl"`` (climb to at least RTL_ALT, fly home, descend, land) or ``"land"`` (LAND
    where it is)."""
    rtl_loiter_s: float = 0.0
    """RTL_LOIT_TIME: seconds held above home before the descent (ArduCopter's default is 5; 0 here by default)."""
    acceptance_m: float = 2.0
    """Acceptance radius written into the mission's waypoints (NAV_WAYPOINT param2)."""

    def __post_init__(self) -> None:
        if self.end not in ("rtl", "land"):
            raise ValueError(f"end must be 'rtl' or 'land', got {self.end!r}")


@dataclass(frozen=True)
class LogRows:
    """What a 10 Hz flight log holds, row by row, plus the truth."""

    t_s: np.ndarray
    """(M,) time since power-up, seconds (continuous; reboots are the writers' business)."""
    armed: np.ndarray
    """(M,) bool."""
    pose: np.ndarray
    """(M, 4) logged north, east, up of home (the GPS track) and yaw."""
    vel: np.ndarray
    """(M, 3) logged velocity north, east, up."""
    roll_pitch: np.ndarray
    """(M, 2) logged roll and pitch."""
    flight: np.ndarray
    """(M,) 1-based flight each row belongs to (0 between flights)."""
    home: Home
    waypoints: np.ndarray
    """(W, 3) the mission (the truth the learner should recover)."""
    reached_s: tuple[tuple[float, int], ...]
    """(time, waypoint index) of every "waypoint reached" (the corner-cut switch)."""
    holds: tuple[tuple[float, float, int], ...] = ()
    """(start, end, waypoint index or -1) of every hold in place: the hover at the last waypoint, RTL's loiter above
    home."""
    plan: FlightPlan | None = None
    """The plan flown (its mission is what the writers put into the logs)."""


def _ou(rng: np.random.Generator, n: int, dt: float, tau_s: float, sigma: float) -> np.ndarray:
    """Ornstein-Uhlenbeck samples (stationary, standard deviation ``sigma``, correlation time ``tau_s``)."""
    phi = math.exp(-dt / tau_s)
    x = lfilter([sigma * math.sqrt(1 - phi * phi)], [1.0, -phi], rng.standard_normal(n))
    return x + sigma * rng.standard_normal() * phi ** np.arange(n)


def random_mission(rng: np.random.Generator, n_waypoints: int = 5, size_m: float = 160.0) -> np.ndarray:
    """A mission of ``n_waypoints`` at 10-45 m, legs at least 30 m long, one leg straight up or down."""
    points: list[np.ndarray] = []
    while len(points) < n_waypoints:
        p = np.array(
            [rng.uniform(-size_m / 2, size_m / 2), rng.uniform(-size_m / 2, size_m / 2), rng.uniform(10.0, 45.0)]
        )
        if points and np.linalg.norm(p[:2] - points[-1][:2]) < 30.0:
            continue
        points.append(p)
    k = int(rng.integers(1, n_waypoints))
    # a vertical leg: the waypoint after k sits above or below it
    vertical = points[k].copy()
    vertical[2] = points[k][2] + (20.0 if points[k][2] < 25.0 else -20.0)
    points.insert(k + 1, vertical)
    return np.array(points)


class _Copter:
    """Kinematic copter under ArduCopter-like position and velocity control (plain floats: it runs per step).

    The navigator moves along the straight line to its target at a path speed that ramps at the acceleration
    limit (so the velocity points along the line while it accelerates, as ArduCopter's S-curves keep it); the
    velocity loop follows it, and its acceleration limit rounds the corners.
    """

    def __init__(self, limits: CopterLimits) -> None:
        self.lim = limits
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.a = [0.0, 0.0, 0.0]
        self.yaw = 0.0
        self.speed = 0.0

    def desired_velocity(
        self,
        target: tuple[float, float, float],
        cut_m: float,
        corner_m_s: float,
        dt: float,
        start: list[float] | None = None,
    ) -> list[float]:
        """Straight toward ``target`` at the path speed: within the horizontal and vertical limits (scaled, so
        the line stays straight), slowed at 60 % of the acceleration limit to reach the corner-cut point at
        ``corner_m_s`` (0: stop), and changed at most at the acceleration limit along the line; with a cross-track
        gain, along the leg from ``start`` and pulled back onto its line."""
        lim = self.lim
        d = [target[k] - self.p[k] for k in range(3)]
        dh = math.hypot(d[0], d[1])
        dist = math.sqrt(dh * dh + d[2] * d[2])
        if dist < 1e-6:
            return [0.0, 0.0, 0.0]
        u = [c / dist for c in d]
        uh = dh / dist
        limit = lim.speed_m_s / uh if uh > 1e-6 else 1e9
        if u[2] > 1e-6:
            limit = min(limit, lim.climb_m_s / u[2])
        elif u[2] < -1e-6:
            limit = min(limit, lim.descent_m_s / -u[2])
        accel = min(lim.accel_m_s2 / max(uh, 1e-6), lim.accel_z_m_s2 / max(abs(u[2]), 1e-6))
        profile = math.sqrt(corner_m_s**2 + 2.0 * 0.6 * accel * max(dist - cut_m, 0.0))
        wanted = min(limit, profile)
        self.speed = (
            min(wanted, self.speed + accel * dt) if wanted > self.speed else max(wanted, self.speed - accel * dt)
        )
        if lim.cross_track_gain_1_s > 0 and start is not None:
            return self._along_track(target, start, u, max(3.0, 2.0 * cut_m))
        return [c * self.speed for c in u]

    def _along_track(self, target, start, u: list[float], near_m: float) -> list[float]:
        """The path speed along the leg's line, plus a correction toward it (at most half the path speed); within
        ``near_m`` of the waypoint along the leg, straight at it."""
        leg = [target[k] - start[k] for k in range(3)]
        span = math.sqrt(sum(c * c for c in leg))
        if span < 1e-6:
            return [c * self.speed for c in u]
        ul = [c / span for c in leg]
        rel = [self.p[k] - start[k] for k in range(3)]
        along = sum(rel[k] * ul[k] for k in range(3))
        if span - along < near_m:
            return [c * self.speed for c in u]
        off = [rel[k] - along * ul[k] for k in range(3)]
        pull = [-self.lim.cross_track_gain_1_s * c for c in off]
        norm = math.sqrt(sum(c * c for c in pull))
        cap = 0.5 * max(self.speed, 0.5)
        if norm > cap:
            pull = [c * cap / norm for c in pull]
        return [ul[k] * self.speed + pull[k] for k in range(3)]

    def step(self, v_des: list[float], gust: tuple[float, float, float], yaw_target: float | None, dt: float) -> None:
        """Velocity loop (acceleration-limited), gusts, heading toward ``yaw_target`` at a limited rate."""
        lim = self.lim
        acc = [lim.velocity_gain_1_s * (v_des[k] - self.v[k]) for k in range(3)]
        ah = math.hypot(acc[0], acc[1])
        if ah > lim.accel_m_s2:
            acc[0] *= lim.accel_m_s2 / ah
            acc[1] *= lim.accel_m_s2 / ah
        acc[2] = max(-lim.accel_z_m_s2, min(lim.accel_z_m_s2, acc[2]))
        self.a = [acc[k] + gust[k] for k in range(3)]
        for k in range(3):
            self.v[k] += self.a[k] * dt
            self.p[k] += self.v[k] * dt
        if self.p[2] < 0.0:  # the ground
            self.p[2] = 0.0
            self.v[2] = max(self.v[2], 0.0)
        if yaw_target is not None:
            err = math.remainder(yaw_target - self.yaw, 2 * math.pi)
            step = max(-lim.yaw_rate_rad_s * dt, min(lim.yaw_rate_rad_s * dt, err))
            self.yaw = math.remainder(self.yaw + step, 2 * math.pi)


def _corner_speed(lim: CopterLimits, before: np.ndarray, at: np.ndarray, after: np.ndarray, cut_m: float) -> float:
    """Speed through a corner cut ``cut_m`` early: the blend arc's radius ``cut / tan(turn / 2)`` at the
    acceleration limit (the S-curve navigator's rule in spirit); 0 for a reversal."""
    a, b = at - before, after - at
    cos = float(np.dot(a, b) / max(np.linalg.norm(a) * np.linalg.norm(b), 1e-9))
    half = math.acos(max(-1.0, min(1.0, cos))) / 2.0
    if half > math.radians(80.0):
        return 0.0
    return min(lim.speed_m_s, math.sqrt(lim.accel_m_s2 * cut_m / max(math.tan(half), 1e-3)))


Leg = tuple[tuple[float, float, float], float, float, int, float]
"""(target, corner-cut distance (0: stop there), speed through the corner, waypoint index or -1, seconds held there
after stopping)."""


def _legs(plan: FlightPlan, rng: np.random.Generator) -> list[Leg]:
    """The legs of one flight after take-off: the laps, then RTL and land."""
    lim = plan.limits
    wps = plan.waypoints
    takeoff = np.array([0.0, 0.0, plan.takeoff_alt_m])
    legs: list[Leg] = []
    for lap in range(plan.laps):
        for w, wp in enumerate(wps):
            cut = float(rng.uniform(*plan.cut_m))
            before = wps[w - 1] if (lap, w) != (0, 0) else takeoff
            after = wps[(w + 1) % len(wps)]
            if min(np.hypot(*(wp[:2] - before[:2])), np.hypot(*(after[:2] - wp[:2]))) < 1.0:
                cut = min(cut, lim.wp_radius_m)  # a vertical leg's corner is not blended: reached at WPNAV_RADIUS
            north, east, up = (float(c) for c in wp)  # (W, 3) waypoints
            legs.append(((north, east, up), cut, _corner_speed(lim, before, wp, after, cut), w, 0.0))
    last = legs[-1][0]
    legs[-1] = (last, 0.0, 0.0, legs[-1][3], plan.end_hover_s)  # the last waypoint is reached (and held) first
    if plan.end == "land":  # LAND where it is: down at WPNAV_SPEED_DN to LAND_ALT_LOW, then at LAND_SPEED
        if last[2] > lim.land_alt_low_m:
            legs.append(((last[0], last[1], lim.land_alt_low_m), 0.0, 0.0, -1, 0.0))
        return legs
    rtl_alt = max(lim.rtl_alt_m, last[2])
    legs.append(((last[0], last[1], rtl_alt), 0.0, 0.0, -1, 0.0))
    legs.append(((0.0, 0.0, rtl_alt), 0.0, 0.0, -1, plan.rtl_loiter_s))
    legs.append(((0.0, 0.0, lim.land_alt_low_m), 0.0, 0.0, -1, 0.0))
    return legs


def _fly(plan: FlightPlan, rng: np.random.Generator, gust: np.ndarray, t0: float, out: dict, flight: int) -> float:
    """Simulate one flight from ``t0`` (armed on the ground); append rows to ``out``; return the end time."""
    dt = 1.0 / SIM_RATE_HZ
    cop = _Copter(plan.limits)
    t = t0
    k = int(round(t0 * SIM_RATE_HZ))

    def record(armed: bool) -> None:
        nonlocal t, k
        out["t"].append(t)
        out["armed"].append(armed)
        out["p"].append(tuple(cop.p))
        out["v"].append(tuple(cop.v))
        out["a"].append(tuple(cop.a))
        out["yaw"].append(cop.yaw)
        out["flight"].append(flight)
        t += dt
        k += 1

    cop.yaw = float(rng.uniform(-math.pi, math.pi))
    for _ in range(int(rng.uniform(*plan.ground_s) * SIM_RATE_HZ)):
        record(True)
    # take-off straight up, then the legs; each leg ends at its corner-cut distance (or at the target)
    legs = [((0.0, 0.0, plan.takeoff_alt_m), 0.0, 0.0, -1, 0.0)] + _legs(plan, rng)
    for target, cut, corner_m_s, wp, hold_s in legs:
        stop = cut <= 0.0
        done_at = max(cut, 0.3)
        start = list(cop.p)
        span = math.dist(start, target)
        while True:
            d = math.dist(cop.p, target)
            if stop and d < done_at and math.hypot(*cop.v) < 0.3:
                break
            # a waypoint counts as reached within the cut distance, or once passed along the leg (as ArduCopter)
            along = sum((target[c] - start[c]) * (target[c] - cop.p[c]) for c in range(3)) / max(span, 1e-9)
            if not stop and (d < max(done_at, plan.reach_radius_m) or along < cut):
                break
            yaw_target = (
                math.atan2(target[1] - cop.p[1], target[0] - cop.p[0])
                if math.hypot(target[0] - cop.p[0], target[1] - cop.p[1]) > 2.0
                else None
            )
            g = gust[k % gust.shape[0]]
            v_des = cop.desired_velocity(target, cut, corner_m_s, dt, start)
            cop.step(v_des, (g[0], g[1], 0.2 * g[2]), yaw_target, dt)
            record(True)
        if wp >= 0:
            out["reached"].append((t, wp))
        if hold_s > 0.0:  # position hold (LOITER): the position loop's P gain toward the target, gusts rejected
            start_s = t
            for _ in range(int(round(hold_s * SIM_RATE_HZ))):
                err = [target[c] - cop.p[c] for c in range(3)]
                g = gust[k % gust.shape[0]]
                hold_v = [plan.limits.position_gain_1_s * e for e in err]
                cop.step(hold_v, (g[0], g[1], 0.2 * g[2]), None, dt)
                record(True)
            out["holds"].append((start_s, t, wp))
    # final descent at LAND_SPEED to the ground
    while cop.p[2] > 0.0 or cop.v[2] < -0.05:
        g = gust[k % gust.shape[0]]
        cop.step([0.0, 0.0, -plan.limits.land_speed_m_s], (0.3 * g[0], 0.3 * g[1], 0.0), None, dt)
        record(True)
    cop.v = [0.0, 0.0, 0.0]
    cop.a = [0.0, 0.0, 0.0]
    for _ in range(int(rng.uniform(*plan.ground_s) * SIM_RATE_HZ)):
        record(True)
    return t


def simulate_log(
    plan: FlightPlan, rng: np.random.Generator, home: Home = DEFAULT_HOME, boot_s: float = 30.0
) -> LogRows:
    """All flights of a plan as the 10 Hz rows of one log (``boot_s`` of disarmed ground time first)."""
    dt = 1.0 / SIM_RATE_HZ
    gust_n = int(3600 * SIM_RATE_HZ)
    gust = np.column_stack([_ou(rng, gust_n, dt, 4.0, plan.gust_m_s2) for _ in range(3)])
    out: dict[str, list] = {k: [] for k in ("t", "armed", "p", "v", "a", "yaw", "flight", "reached", "holds")}

    def idle(t: float, seconds: float) -> float:
        for _ in range(int(seconds * SIM_RATE_HZ)):
            out["t"].append(t)
            out["armed"].append(False)
            out["p"].append((0.0, 0.0, 0.0))
            out["v"].append((0.0, 0.0, 0.0))
            out["a"].append((0.0, 0.0, 0.0))
            out["yaw"].append(out["yaw"][-1] if out["yaw"] else 0.0)
            out["flight"].append(0)
            t += dt
        return t

    t = idle(0.0, boot_s)
    for f in range(1, plan.flights + 1):
        t = _fly(plan, rng, gust, t, out, f)
        if f < plan.flights:
            t = idle(t, float(rng.uniform(*plan.between_flights_s)))
    t = idle(t, 5.0)
    return _as_log_rows(out, plan, rng, home)


def _as_log_rows(out: dict, plan: FlightPlan, rng: np.random.Generator, home: Home) -> LogRows:
    """Decimate to the log rate and add what the sensors get wrong: the GPS track's error, jitter, noise."""
    every = int(round(SIM_RATE_HZ / LOG_RATE_HZ))
    t = np.array(out["t"])[::every]
    n = t.shape[0]
    dt = 1.0 / LOG_RATE_HZ
    p = np.array(out["p"])[::every]
    sig_h, sig_v = plan.gps_sigma_m
    gps = np.column_stack([_ou(rng, n, dt, 20.0, sig_h), _ou(rng, n, dt, 20.0, sig_h), _ou(rng, n, dt, 60.0, sig_v)])
    pos = p + gps + rng.normal(0.0, 0.2, (n, 3))
    vel = np.array(out["v"])[::every] + rng.normal(0.0, 0.1, (n, 3))
    acc = np.array(out["a"])[::every]
    yaw = np.array(out["yaw"])[::every]
    # the tilt that produces the horizontal acceleration, in the heading frame: pitch forward, roll right
    fwd = acc[:, 0] * np.cos(yaw) + acc[:, 1] * np.sin(yaw)
    right = -acc[:, 0] * np.sin(yaw) + acc[:, 1] * np.cos(yaw)
    g = 9.80665
    roll_pitch = np.column_stack([np.arctan2(right, g), -np.arctan2(fwd, g)]) + rng.normal(0, 0.01, (n, 2))
    yaw_logged = np.array([math.remainder(y, 2 * math.pi) for y in yaw + rng.normal(0, 0.015, n)])
    return LogRows(
        t_s=t,
        armed=np.array(out["armed"])[::every],
        pose=np.column_stack([pos, yaw_logged]),
        vel=vel,
        roll_pitch=roll_pitch,
        flight=np.array(out["flight"])[::every],
        home=home,
        waypoints=np.array(plan.waypoints, dtype=float),
        reached_s=tuple(out["reached"]),
        holds=tuple(out["holds"]),
        plan=plan,
    )
