"""The telemetry sample, once: what one control tick reports (the engine's ring, the bridge's
``telemetry`` batches, the dashboard's window and the MCAP ``/robot/telemetry`` channel).

Each field says its JSON type and, for arrays, its shape; :data:`TELEMETRY_SCHEMA` (the MCAP
schema) and :data:`SHAPES` (what the dashboard checks a remote bridge's samples against) are
made from them. On the wire a sample is the dict of :meth:`TelemetrySample.to_dict`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np


def _field(json_type, description: str = "", shape: tuple[int, ...] | None = None, default=None, has_default=False):
    meta = {"json_type": json_type, "description": description, "shape": shape}
    return field(default=default, metadata=meta) if has_default else field(metadata=meta)


_NUM = "number"


@dataclass(frozen=True, eq=False)
class TelemetrySample:
    """One control tick of the bridge (SI units; joints as [leg][joint], legs right, left;
    Table 2.1 angles). Arrays may be null (not measured) and hold nulls (not read this tick).
    A flat record of many fields: they are the wire's keys."""

    t: float = _field(_NUM, "engine time [s]")
    tick: int = _field("integer")
    state: str = _field("string")
    phase: float = _field(_NUM, "[cycles]")
    applied_version: str | None = _field(["string", "null"])
    #: the ramp under way: {"kind", "version", "progress"} (``Ramp.describe``), or None
    ramp: dict | None = _field(["object", "null"])
    goal_rad: np.ndarray = _field("array", shape=(2, 6))
    measured_rad: np.ndarray | None = _field("array", shape=(2, 6))
    current_a: np.ndarray | None = _field("array", shape=(2, 6))
    gyro_rad_s: np.ndarray | None = _field("array", shape=(3,))
    accel_m_s2: np.ndarray | None = _field("array", shape=(3,))
    torso_quat_wxyz: np.ndarray | None = _field("array", shape=(4,))
    torso_position_m: np.ndarray | None = _field("array", shape=(3,))
    cop_m: np.ndarray | None = _field("array", shape=(2,))
    foot_force_n: np.ndarray | None = _field("array", shape=(2,))
    fallen: bool = _field("boolean")
    late_ms: float = _field(_NUM)
    compute_ms: float = _field(_NUM)
    #: its number in the engine's ring (set there, from 1)
    seq: int | None = _field("integer", default=None, has_default=True)

    def to_dict(self) -> dict:
        """The sample as the ring, the wire and the recording hold it (arrays as they are)."""
        return {name: getattr(self, name) for name in FIELDS}


#: the sample's keys, in order
FIELDS: tuple[str, ...] = tuple(f.name for f in fields(TelemetrySample))
#: the arrays' shapes by key: (legs, joints) or a vector
SHAPES: dict[str, tuple[int, ...]] = {f.name: f.metadata["shape"] for f in fields(TelemetrySample)
                                      if f.metadata["shape"] is not None}


def _property_schema(f) -> dict:
    meta = f.metadata
    if meta["shape"] is not None:
        out = {"type": ["array", "null"], "items": {"type": ["number", "null", "array"]}}
    else:
        out = {"type": meta["json_type"]}
    if meta["description"]:
        out["description"] = meta["description"]
    return out


#: the MCAP channel's JSON schema (``gaitdeck.RobotTelemetry``)
TELEMETRY_SCHEMA = {
    "title": "gaitdeck.RobotTelemetry", "type": "object",
    "description": "one control tick of the bridge (SI units; joints as [leg][joint], legs right, left; "
                   "Table 2.1 angles)",
    "properties": {f.name: _property_schema(f) for f in fields(TelemetrySample)},
}

__all__ = ["TelemetrySample", "FIELDS", "SHAPES", "TELEMETRY_SCHEMA"]
