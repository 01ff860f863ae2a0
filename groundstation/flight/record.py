"""``gcs record``: capture a live demonstration from a vehicle's pose stream into the demonstration CSV.

Rows are written as they arrive, flushed one by one into ``OUT.part`` (so
nothing recorded is lost if the ground station dies). The first pose decides
the columns: with the rates where the vehicle measures them (LOCAL_POSITION_NED
with ATTITUDE), without where it does not (ATT_POS_MOCAP), and poses of the
other kind are left out (one source per demonstration). The file is renamed
to ``OUT`` when the recording ends: at the SITL's "carry: finished" message,
after ``duration_s`` of vehicle time, or on Ctrl-C.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

from groundstation.atomic_file import OutputError
from groundstation.mavlink.link import Link, LinkError, LinkTimeout
from groundstation.wire.dialect import mavlink
from groundstation.wire.telemetry import PoseAssembler, statustext_of

HEADER = "t,y,z,theta,vy,vz,omega\n"
"""Header of a recording whose pose source gives rates (LOCAL_POSITION_NED with ATTITUDE)."""
HEADER_POSE_ONLY = "t,y,z,theta\n"
"""Header of a recording from a source without rates (ATT_POS_MOCAP): the reader estimates them."""
POSE_RATE_HZ = 50.0


def record_demonstration(
    link: Link,
    out: str | Path,
    *,
    duration_s: float | None = None,
    until_text: str | None = "carry: finished",
    progress: Callable[[str], None] = print,
    silence_timeout_s: float = 5.0,
) -> dict:
    """Record pose samples from the vehicle until told to stop; returns a summary."""
    out = Path(out)
    part = out.with_name(out.name + ".part")
    assembler = PoseAssembler()
    t0: float | None = None
    last_t = -1.0
    samples = 0
    last_rx = time.monotonic()
    stopped_by = "interrupt"
    with_rates: bool | None = None
    try:
        fh = open(part, "wb", buffering=0)  # noqa: SIM115 - unbuffered: closing it has nothing left to write
    except OSError as exc:
        raise OutputError(part, exc.strerror or str(exc)) from None

    def write(text: str) -> None:
        """One unbuffered write (on disk as it comes); a disk that cannot take it is an OutputError naming the
        file that keeps what came before."""
        try:
            fh.write(text.encode())
        except OSError as exc:
            raise OutputError(part, f"{exc.strerror or exc} (what was recorded before is kept in it)") from None

    with (
        fh,
        link.subscribe({"LOCAL_POSITION_NED", "ATTITUDE", "ATT_POS_MOCAP", "STATUSTEXT"}) as sub,
    ):
        for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            try:
                link.set_message_interval(msg_id, POSE_RATE_HZ)
            except LinkError:  # a vehicle that streams at its own rate is still recordable
                pass
        try:
            while True:
                msg = sub.get(0.5)
                if msg is None:
                    if time.monotonic() - last_rx > silence_timeout_s:
                        raise LinkTimeout(
                            f"no pose from the vehicle for {silence_timeout_s:g} s (recorded so far: {part})"
                        )
                    continue
                last_rx = time.monotonic()
                if msg.get_type() == "STATUSTEXT":
                    text = statustext_of(msg)
                    if until_text is not None and text.strip() == until_text and samples:
                        stopped_by = "vehicle"
                        break
                    continue
                sample = assembler.add(msg)
                if sample is None or (with_rates is not None and sample.has_rates != with_rates):
                    continue
                if t0 is None:
                    with_rates = sample.has_rates
                    write(HEADER if with_rates else HEADER_POSE_ONLY)
                    t0 = sample.t_s
                t = sample.t_s - t0
                if t <= last_t:
                    continue
                last_t = t
                rates = f",{sample.vy_m_s:.5f},{sample.vz_m_s:.5f},{sample.omega_rad_s:.5f}" if with_rates else ""
                write(f"{t:.4f},{sample.y_m:.5f},{sample.z_m:.5f},{sample.theta_rad:.5f}{rates}\n")
                samples += 1
                if samples % 100 == 0:
                    progress(f"recording: {samples} samples, {t:.1f} s")
                if duration_s is not None and t >= duration_s:
                    stopped_by = "duration"
                    break
        except KeyboardInterrupt:
            stopped_by = "interrupt"
        try:
            os.fsync(fh.fileno())
        except OSError as exc:
            raise OutputError(part, exc.strerror or str(exc)) from None
    try:
        os.replace(part, out)
    except OSError as exc:
        raise OutputError(out, f"{exc.strerror or exc} (the recording is kept in {part})") from None
    return {"path": str(out), "samples": samples, "duration_s": max(last_t, 0.0), "stopped_by": stopped_by}
