"""Where a learned mission came from: the demonstration's name and the learning settings it was learned with.

A learned mission carries this record so that ``gcs review TLOG --demo DEMO`` re-learns the demonstration
exactly as the mission was learned (same alpha, eta, sweeps, seed, controller, rates, tolerances):

* ``.plan`` files: a top-level key ``"bnirl"`` holding the record (QGroundControl ignores keys it does not know);
* ``.waypoints`` files: one comment line ``# bnirl {...}`` after the header (MAVProxy and pymavlink skip
  ``#`` lines);
* the tlog of a ``gcs fly``: one long STATUSTEXT ``bnirl {...}`` from the ground station (sysid 255), written
  into the log only, never sent to the vehicle (see :func:`groundstation.wire.tlog.write_note`).

The record is ``{"version": 1, "demonstration": NAME, "settings": {...}}`` with the fields of
:class:`groundstation.learning.pipeline.LearnSettings` (nested dataclasses as objects), its frame (``frame``) and
its controller's name (``controller.name``). Reading is tolerant: unknown keys are ignored and missing ones take
the defaults of the record's frame (planar when it names none, as records before 3-D provenance did), so a file
from an older or newer release still reviews; a value of the wrong type makes the record unusable
(:class:`ProvenanceError`), never half-applied.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

PREFIX = "bnirl "
"""Start of the provenance text in a .waypoints comment and in a tlog STATUSTEXT."""
VERSION = 1


class ProvenanceError(ValueError):
    """A provenance record that cannot be turned back into learning settings."""


def provenance_record(settings: Any, demonstration: str | Path | None) -> dict[str, Any]:
    """The record of a learning run: ``settings`` is a LearnSettings (a dataclass), ``demonstration`` its file."""
    values = dataclasses.asdict(settings)
    values["frame"] = settings.frame.name
    values["controller"] = {"name": settings.controller.name, **values["controller"]}
    return {
        "version": VERSION,
        "demonstration": None if demonstration is None else Path(demonstration).name,
        "settings": values,
    }


def to_text(record: dict[str, Any]) -> str:
    """``bnirl {json}`` on one line."""
    return PREFIX + json.dumps(record, separators=(",", ":"), sort_keys=True, allow_nan=False)


def from_text(text: str) -> dict[str, Any] | None:
    """The record in a ``bnirl {json}`` text, or None if the text is not one (or not valid JSON)."""
    if not text.startswith(PREFIX):
        return None
    try:
        record = json.loads(text[len(PREFIX) :])
    except (ValueError, RecursionError):
        return None
    return record if is_record(record) else None


def is_record(value: Any) -> bool:
    """Whether a JSON value has the shape of a provenance record."""
    return isinstance(value, dict) and isinstance(value.get("settings"), dict) and isinstance(value.get("version"), int)


def _rebuild(cls: type, default: Any, data: dict[str, Any], where: str) -> Any:
    """``default`` (a ``cls``) with the values of a JSON object: known fields only, nested dataclasses by their
    defaults' types, the rest as in ``default``."""
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        value, current = data[f.name], getattr(default, f.name)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ProvenanceError(f"{where}.{f.name}: expected an object")
            value = _rebuild(type(current), current, value, f"{where}.{f.name}")
        elif isinstance(value, list):
            value = tuple(value)
        kwargs[f.name] = value
    try:
        return dataclasses.replace(default, **kwargs)
    except (TypeError, ValueError) as exc:
        raise ProvenanceError(f"{where}: {exc}") from None


def settings_from_record(record: dict[str, Any]) -> Any:
    """The LearnSettings of a record (ProvenanceError if its values are unusable)."""
    from groundstation.frames import FRAME_NAMES, frame_named
    from groundstation.learning.controller import CONTROLLERS
    from groundstation.learning.pipeline import LearnSettings

    if not is_record(record):
        raise ProvenanceError("not a provenance record")
    data = record["settings"]
    frame = data.get("frame", "planar")
    named = data.get("controller", {})
    controller = named.get("name", "proportional") if isinstance(named, dict) else None
    if frame not in FRAME_NAMES or controller not in CONTROLLERS:
        raise ProvenanceError(f"settings: unknown frame {frame!r} or controller {controller!r}")
    base = LearnSettings.for_frame(frame_named(frame), controller)
    settings = _rebuild(LearnSettings, base, data, "settings")
    for f in dataclasses.fields(LearnSettings):
        value, default = getattr(settings, f.name), getattr(base, f.name)
        if (
            default is not None
            and not dataclasses.is_dataclass(default)
            and value is not None
            and not isinstance(value, type(default))
            and not (isinstance(default, float) and isinstance(value, int))
        ):
            raise ProvenanceError(f"settings.{f.name}: expected {type(default).__name__}, got {value!r}")
    return settings
