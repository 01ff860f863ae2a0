"""An evaluation set that looks like real mission flights: a quadcopter flying a box of waypoints by ArduCopter's
waypoint navigation, hovering at the last waypoint, then returning (RTL) or landing, each flight recorded twice:
the onboard DataFlash log (10 Hz, in the layout of one firmware generation) and a ground station's telemetry log
over a slow radio link (1-2 Hz, jittered, some messages lost), with the mission in both.

A case is drawn from its seed (:func:`draw_case`); the seeds used to tune the learner (:data:`TUNING_SEEDS`) and
those it is evaluated on (:data:`EVALUATION_SEEDS`) never overlap. What is drawn, per case:

* the mission: 4 corners of a box (sometimes 5-6 of a polygon) 30-110 m across, rotated, at 15-25 m, corners
  cut by 0-3.8 m (the flown track passes that close), acceptance radius 2-4 m;
* the navigator: WPNAV_SPEED 3-6.5 m/s, climb 1.5-2.5 m/s, descent 1-1.5 m/s, acceleration 2-3.5 m/s^2, the leg's
  line held against the wind (a waypoint reached within its acceptance radius or at the corner cut); take-off to
  5-12 m;
* the end: a hover at the last waypoint of 5-20 s (none on one case in six), then RTL (two in three: climb to 15 m
  if lower, fly home, RTL_LOIT_TIME 5 s above home, descend, land) or LAND in place;
* the weather and sensors: gusts 0.2-0.7 m/s^2, a logged track wandering 0.3-1.2 m (GPS) and 0.2-0.5 m vertically;
* the logs: DataFlash of ArduCopter 3.2, 3.5 or 4.5 (binary; one in five as a text ``.log``); telemetry at 1 or 2
  Hz with up to 0.15 s of jitter and 0-15 % of position messages lost, the mission uploaded or downloaded, as
  MISSION_ITEM_INT or legacy MISSION_ITEM.

``flights`` > 1 flies the same route several times in one log (for learning one mission from several flights).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from groundstation.testing import synthetic3d as s3
from groundstation.testing.dataflash_writer import write_dataflash
from groundstation.testing.log_faults import LogFaults
from groundstation.testing.synthetic3d_files import write_tlog
from vehicle_sim.protocol.geodesy import DEFAULT_HOME

TUNING_SEEDS = tuple(range(0, 100))
EVALUATION_SEEDS = tuple(range(1000, 1060))
FIRMWARES = ("3.2", "3.5", "4.5")


@dataclass(frozen=True)
class BoxCase:
    """One drawn case: the plan flown, how its two logs are written, and its seed."""

    seed: int
    plan: s3.FlightPlan
    firmware: str
    text_dataflash: bool
    telemetry: LogFaults
    mission_transfer: str
    float_items: bool


def box_mission(rng: np.random.Generator) -> np.ndarray:
    """(W, 3) waypoints: a rotated box (or a 5-6 sided polygon) 30-110 m across at 15-25 m."""
    corners = 4 if rng.random() < 0.75 else int(rng.integers(5, 7))
    width, depth = rng.uniform(30.0, 110.0, 2)
    angles = np.linspace(0.0, 2 * math.pi, corners, endpoint=False) + math.pi / corners
    if corners == 4:
        pts = np.array(
            [[width / 2, depth / 2], [width / 2, -depth / 2], [-width / 2, -depth / 2], [-width / 2, depth / 2]]
        )
    else:
        radius = rng.uniform(0.8, 1.0, corners) * max(width, depth) / 2
        pts = np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])
    rot = rng.uniform(-math.pi, math.pi)
    c, s = math.cos(rot), math.sin(rot)
    pts = pts @ np.array([[c, s], [-s, c]])
    offset = rng.uniform(-30.0, 30.0, 2)
    up = rng.uniform(15.0, 25.0, corners)
    return np.column_stack([pts + offset, up])


def draw_case(seed: int, flights: int = 1) -> BoxCase:
    """The case of ``seed`` (module docstring); ``flights`` flights of it in one log."""
    rng = np.random.default_rng([seed, 20])
    limits = s3.CopterLimits(
        speed_m_s=float(rng.uniform(3.0, 6.5)),
        climb_m_s=float(rng.uniform(1.5, 2.5)),
        descent_m_s=float(rng.uniform(1.0, 1.5)),
        accel_m_s2=float(rng.uniform(2.0, 3.5)),
        cross_track_gain_1_s=1.0,
    )
    hover = 0.0 if rng.random() < 1 / 6 else float(rng.uniform(5.0, 20.0))
    plan = s3.FlightPlan(
        waypoints=box_mission(rng),
        takeoff_alt_m=float(rng.uniform(5.0, 12.0)),
        laps=1,
        flights=flights,
        cut_m=(0.0, float(rng.uniform(0.5, 3.8))),
        limits=limits,
        gps_sigma_m=(float(rng.uniform(0.3, 1.2)), float(rng.uniform(0.2, 0.5))),
        gust_m_s2=float(rng.uniform(0.2, 0.7)),
        end_hover_s=hover,
        end="rtl" if rng.random() < 2 / 3 else "land",
        rtl_loiter_s=5.0,
        acceptance_m=float(rng.uniform(2.0, 4.0)),
    )
    telemetry = LogFaults(
        no_fix_s=float(rng.uniform(0.0, 15.0)),
        telemetry_hz=float(rng.choice([1.0, 2.0])),
        telemetry_jitter_s=float(rng.uniform(0.0, 0.15)),
        telemetry_drop=float(rng.uniform(0.0, 0.15)),
        telemetry_seed=seed,
    )
    return BoxCase(
        seed=seed,
        plan=plan,
        firmware=str(rng.choice(FIRMWARES)),
        text_dataflash=bool(rng.random() < 0.2),
        telemetry=telemetry,
        mission_transfer=str(rng.choice(["upload", "download"])),
        float_items=bool(rng.random() < 0.3),
    )


def simulate_case(case: BoxCase) -> s3.LogRows:
    """The rows of a case's flights (the truth and what the logs are written from)."""
    return s3.simulate_log(case.plan, np.random.default_rng([case.seed, 21]), home=DEFAULT_HOME)


def write_case(case: BoxCase, directory: str | Path, rows: s3.LogRows | None = None) -> dict[str, Path]:
    """Write a case's onboard log (``onboard``: ``.bin`` or ``.log``) and telemetry log (``telemetry``: ``.tlog``)
    into ``directory``; returns their paths."""
    rows = rows if rows is not None else simulate_case(case)
    d = Path(directory)
    onboard = d / f"box{case.seed}.{'log' if case.text_dataflash else 'bin'}"
    no_fix = replace(LogFaults(), no_fix_s=case.telemetry.no_fix_s)
    return {
        "onboard": write_dataflash(rows, onboard, no_fix, firmware=case.firmware, text=case.text_dataflash),
        "telemetry": write_tlog(
            rows,
            d / f"box{case.seed}.tlog",
            case.telemetry,
            mission=case.mission_transfer,
            float_items=case.float_items,
        ),
    }
