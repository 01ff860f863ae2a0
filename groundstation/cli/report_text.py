"""Human-readable summaries printed by ``gcs learn`` and ``gcs fly`` (``--json`` prints the data instead)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from groundstation.learning.pipeline import LearnResult


def format_learn_table(result: LearnResult) -> str:
    """Human-readable summary of a learning run (one flight): its subgoals in the frame's columns (angles in
    degrees), their share, latitude and longitude when known, and the visit sequence."""
    demo, frame = result.demo, result.frame
    flight = f" flight {demo.flight}" if demo.flight is not None else ""
    lines = [
        f"{demo.source}{flight}: {demo.n} observations at {demo.rate_hz:g} Hz, {result.candidates.g} candidate "
        f"subgoals, {len(result.subgoals)} subgoals learned in {result.timing_s['total']:.3f} s ({frame.description})",
        "   #"
        + "".join(
            f"{name + (' [deg]' if k == frame.angle else ' [m]'):>12s}" for k, name in enumerate(frame.pose_names)
        )
        + "  support",
    ]
    for k, s in enumerate(result.subgoals):
        pose = s.pose()
        cells = "".join(f"{math.degrees(v) if c == frame.angle else v:12.2f}" for c, v in enumerate(pose))
        where = f"  {s.lat_deg:.7f}, {s.lon_deg:.7f}" if s.lat_deg is not None else ""
        lines.append(f"  {k:2d}{cells}  {s.support:7.1%}{where}")
    seq = " -> ".join(str(k) for k in result.sequence) or "(none)"
    lines.append(f"visit sequence: {seq}")
    return "\n".join(lines)


def format_fly_report(out: dict) -> str:
    """Human-readable flight report (of the ``gcs fly --json`` object)."""
    if out["upload_s"] is None:
        uploaded = f"{out['mission_items']} items followed (resumed: nothing uploaded)"
    else:
        uploaded = f"{out['mission_items']} items uploaded in {out['upload_s']:.3f} s (verified: {out['verified']})"
    lines = [
        f"flight {'completed' if out['completed'] else 'NOT completed'}: {uploaded}, flown in "
        f"{out['flight_s']:.1f} s wall / {out['vehicle_flight_s']:.1f} s vehicle time"
    ]
    if out.get("failure"):
        lines.append(f"  why: {out['failure']}")
    lines.append("  seq  command                  reached  closest [m]")
    for w in out["waypoints"]:
        closest = "" if w.get("closest_m") is None else f"{w['closest_m']:.3f}"
        extra = "" if w.get("roll_error_deg") is None else f"  roll error {w['roll_error_deg']:.1f} deg"
        reached = "yes" if w["reached"] else "NO "
        lines.append(f"  {w['seq']:3d}  {w['command']:<24s} {reached:>7s}  {closest:>10s}{extra}")
    for s in out.get("subgoals", []):
        roll = "" if s.get("roll_error_deg") is None else f", roll error {s['roll_error_deg']:.1f} deg"
        closest = "?" if s.get("closest_m") is None else f"{s['closest_m']:.3f} m"
        verdict = "reached" if s["reached"] else "NOT reached"
        if s.get("in_mission") is False:  # learned, but never visited long enough to become a mission item
            verdict += " (not in the mission: never visited long enough)"
        lines.append(f"subgoal {s['subgoal']}: closest {closest}{roll}: {verdict}")
    dev = (out.get("path_deviation") or {}).get("flight_to_demo")
    if dev:
        lines.append(
            f"flown path to demonstration: mean {dev['mean_m']:.3f} m, 95% {dev['p95_m']:.3f} m, "
            f"max {dev['max_m']:.3f} m"
        )
    gaps = out.get("link", {}).get("gaps", [])
    if gaps:
        lines.append(f"link gaps: {len(gaps)}, longest {max(g['duration_s'] for g in gaps):.1f} s")
    lines.extend(f"event: {text}" for text in out.get("events", []))
    lines.append(f"telemetry log: {out['files']['tlog']}")
    if "rrd" in out["files"]:
        lines.append(f"recording: {out['files']['rrd']}")
    return "\n".join(lines)
