"""3-D flight logs from PX4 ULog files (``.ulg``), read with pyulog.

Topics read: ``vehicle_global_position`` (latitude, longitude, altitude above mean sea level; published only while
the estimator has a global position) and ``vehicle_local_position`` (``x, y, z`` NED metres of the EKF origin with
``vx, vy, vz``; samples whose ``xy_valid`` or ``z_valid`` is false, i.e. without a position fix, are dropped). The
global position is preferred (its home is a latitude and longitude, as the missions' are), with the local
topic's velocities (the same north, east, down in both); without it the local position is used,
``vehicle_attitude``
(quaternion ``q``, body FRD to NED), ``vehicle_status`` (``arming_state`` = ``ARMED``, 2, splits flights) and
``home_position`` (latitude, longitude, altitude and its local ``x, y, z``, when ``valid_hpos``). Times are the
topics' ``timestamp``, microseconds since boot; samples stamped 0 (a topic's initial, never-published value)
are dropped. A ULog file covers one boot, so there are no reboots to find.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from groundstation.ingest.errors import DemoFormatError
from groundstation.ingest.logstreams import LogStreams, Sample, assemble_streams, require_file
from vehicle_sim.model.rotation import euler_from_quaternion

TOPICS = ("vehicle_global_position", "vehicle_local_position", "vehicle_attitude", "vehicle_status", "home_position")
ARMING_STATE_ARMED = 2
"""``vehicle_status.arming_state`` when armed (PX4 msg/VehicleStatus.msg)."""


def _topic(ulog, name: str) -> dict[str, np.ndarray] | None:
    for d in ulog.data_list:
        if d.name == name and d.multi_id == 0:
            return d.data
    return None


def _samples(kind: str, t_us: np.ndarray, columns: list[np.ndarray]) -> list[Sample]:
    """Samples of one kind from column arrays; time-0 samples (never published) dropped."""
    keep = t_us > 0
    values = np.column_stack(columns)[keep] if columns else np.empty((int(keep.sum()), 0))
    return [Sample(kind, float(t) * 1e-6, tuple(v)) for t, v in zip(t_us[keep], values.tolist(), strict=True)]


def samples_from_ulog(ulog) -> tuple[list[Sample], list[str]]:
    """The 3-D samples of a parsed ULog (time-ordered), plus notes on what was dropped."""
    notes: list[str] = []
    samples: list[Sample] = []
    lpos = _topic(ulog, "vehicle_local_position")
    if lpos is not None:
        valid = (lpos["xy_valid"] > 0) & (lpos["z_valid"] > 0)
        if not valid.all():
            notes.append(
                f"{int((~valid).sum())} vehicle_local_position sample(s) without a valid position "
                "(xy_valid or z_valid false) dropped"
            )
        t = np.where(valid, lpos["timestamp"].astype(np.int64), 0)
        nan = np.full(t.shape[0], math.nan)
        samples += _samples("local", t, [lpos["x"], lpos["y"], -lpos["z"], nan])
        samples += _samples("velocity_local", t, [lpos["vx"], lpos["vy"], -lpos["vz"]])
        samples += _samples("velocity_global", t, [lpos["vx"], lpos["vy"], -lpos["vz"]])
        samples += [Sample("no_fix", float(ts) * 1e-6, ()) for ts in lpos["timestamp"][~valid]]
    gpos = _topic(ulog, "vehicle_global_position")
    if gpos is not None:
        t = gpos["timestamp"].astype(np.int64)
        fixed = (gpos["lat"] != 0) | (gpos["lon"] != 0)
        nan = np.full(t.shape[0], math.nan)
        samples += _samples("global", np.where(fixed, t, 0), [gpos["lat"], gpos["lon"], gpos["alt"], nan])
    att = _topic(ulog, "vehicle_attitude")
    if att is not None:
        roll, pitch, yaw = euler_from_quaternion(np.column_stack([att[f"q[{k}]"] for k in range(4)]))
        samples += _samples("attitude", att["timestamp"].astype(np.int64), [roll, pitch, yaw])
    status = _topic(ulog, "vehicle_status")
    if status is not None:
        armed = (status["arming_state"] == ARMING_STATE_ARMED).astype(float)
        samples += _samples("armed", status["timestamp"].astype(np.int64), [armed])
    home = _topic(ulog, "home_position")
    if home is not None:
        valid = home["valid_hpos"] > 0 if "valid_hpos" in home else np.ones(home["timestamp"].shape, bool)  # older PX4
        t = np.where(valid, home["timestamp"].astype(np.int64), 0)
        samples += _samples("home", t, [home["lat"], home["lon"], home["alt"], home["x"], home["y"], -home["z"]])
    samples.sort(key=lambda s: s.t_s)
    return samples, notes


def read_ulog(path: str | Path) -> LogStreams:
    """Read the 3-D streams of a PX4 ULog; :class:`DemoFormatError` when it has no usable poses."""
    from pyulog import ULog

    path = Path(path)
    require_file(path)
    try:
        ulog = ULog(str(path), message_name_filter_list=list(TOPICS), disable_str_exceptions=True)
    except Exception as exc:  # noqa: BLE001 - pyulog raises bare Exceptions on malformed files
        raise DemoFormatError(path, None, f"cannot read ULog: {exc}") from exc
    try:
        samples, notes = samples_from_ulog(ulog)
    except KeyError as exc:  # a topic without a field this reader needs (another PX4 version's message format)
        raise DemoFormatError(
            path, None, f"a topic lacks field {exc} (a PX4 version whose log format this reader does not know)"
        ) from None
    return assemble_streams(
        str(path),
        samples,
        notes,
        "vehicle_global_position or vehicle_local_position samples",
        "vehicle_attitude samples",
        "xy_valid or z_valid never set: no GPS or other position fix",
    )
