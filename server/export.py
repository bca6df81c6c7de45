"""Export of a parameter set: JSON / YAML parameter files and an MCAP of the analysed cycle.

JSON and YAML are the params_io envelope (units and schema version), the same files
``gaitdeck analyze`` and ``POST /api/import`` read.

The MCAP holds the parameter set and the whole analysed cycle, JSON-encoded, each channel
with a JSON schema (schema encoding ``jsonschema``). Channels Foxglove draws with its own
schemas (the schema name and the JSON shape match Foxglove's):

========================  =======================  ==============================================
topic                     schema                   content
========================  =======================  ==============================================
``/tf``                   foxglove.FrameTransform  per sample: ``world -> pelvis`` and, per leg,
                                                   ``world -> {leg}_dh0 .. {leg}_dh6`` (D-H frames
                                                   0-6 of Table 2.1) and ``world -> {leg}_foot``
``/scene/footprints``     foxglove.SceneUpdate     at t = 0: every footprint of the cycle (sole
                                                   outlines on the ground)
``/scene/paths``          foxglove.SceneUpdate     at t = 0: COM path, its ground projection, the
                                                   LIPM, multi-mass and exact ZMP paths
``/scene/support``        foxglove.SceneUpdate     per sample: the support polygon and the COM
                                                   projection / ZMP points of that instant
========================  =======================  ==============================================

and plain JSON channels, each with its own schema: ``/gaitdeck/params`` (the parameter file),
``/gaitdeck/summary`` (summary, warnings, energy table), ``/gaitdeck/joints`` (angles in the
Table 2.1 convention, speeds, accelerations, limit excess per leg and joint),
``/gaitdeck/torques`` (joint torque, available torque, current) and ``/gaitdeck/balance``
(COM, the three ZMPs, margins, contact). Log times are the sample times in ns; one cycle
starts at t = 0. Non-finite numbers are written as null (JSON has no NaN).
"""

from __future__ import annotations

import io
import json
import math
import re
from dataclasses import dataclass

import numpy as np

from ..gait.analysis import GaitResult
from ..gait.params import GaitParams
from ..gait.params_io import dump_params, params_document
from ..hardware.foxglove_messages import (
    BOOL, FRAME_TRANSFORM_SCHEMA, INT, NUM, SCENE_UPDATE_SCHEMA, STR, frame_transform, json_array, timestamp,
)
from ..kinematics.robot_model import PELVIS, foot_frame_name, quaternion_xyzw

FORMATS = ("json", "yaml", "mcap")
MEDIA_TYPES = {"json": "application/json", "yaml": "application/yaml", "mcap": "application/octet-stream"}
WORLD = "world"
#: Child frame names of the leg frames in ``/tf``: D-H frames 0..6, then the foot frame.
DH_FRAME_COUNT = 7


def leg_frame_names(leg: str) -> list[str]:
    return [f"{leg}_dh{i}" for i in range(DH_FRAME_COUNT)] + [foot_frame_name(leg)]


@dataclass(frozen=True)
class Exported:
    """A file ready to download."""

    content: bytes
    media_type: str
    filename: str


_UNSAFE_RUN = re.compile(r"[^A-Za-z0-9_.-]+")
MAX_STEM = 64


def safe_file_stem(name: str | None, fallback: str = "gaitdeck-params") -> str:
    """``name`` as a file name safe on every file system and in an HTTP header (and a valid
    preset name): each run of other characters becomes ``_``, no leading or trailing dot,
    at most 64 characters."""
    stem = _UNSAFE_RUN.sub("_", name or "")[:MAX_STEM].strip(".")
    return stem or fallback


def export_filename(name: str | None, fmt: str, version: int | None = None) -> str:
    """``NAME.FMT``, or ``NAME-vVERSION.FMT`` for a session's set (its version tells edits apart)."""
    stem = safe_file_stem(name)
    return f"{stem}-v{version}.{fmt}" if version is not None else f"{stem}.{fmt}"


def export_params(params: GaitParams, fmt: str, name: str | None = None, version: int | None = None) -> Exported:
    """The JSON or YAML parameter file (params_io envelope)."""
    if fmt not in ("json", "yaml"):
        raise ValueError(f"export_params writes json or yaml, not {fmt!r}")
    text = dump_params(params, fmt, name)
    return Exported(text.encode("utf-8"), MEDIA_TYPES[fmt], export_filename(name, fmt, version))


def export_mcap(result: GaitResult, name: str | None = None, version: int | None = None) -> Exported:
    return Exported(mcap_bytes(result, name), MEDIA_TYPES["mcap"], export_filename(name, "mcap", version))


_NUM_OR_NULL = {"type": ["number", "null"]}


def _per_leg_joint(value: dict, description: str) -> dict:
    from ..kinematics.profile import JOINTS, LEGS

    leg = {"type": "object", "properties": {j: value for j in JOINTS}, "required": list(JOINTS)}
    return {"type": "object", "description": description, "properties": {lg: leg for lg in LEGS},
            "required": list(LEGS)}


def _plain_schemas() -> dict[str, dict]:
    from ..kinematics.profile import LEGS

    xy = {"type": "object", "properties": {"x": _NUM_OR_NULL, "y": _NUM_OR_NULL}, "required": ["x", "y"]}
    xyz = {"type": "object", "properties": {"x": _NUM_OR_NULL, "y": _NUM_OR_NULL, "z": _NUM_OR_NULL},
           "required": ["x", "y", "z"]}
    per_leg_num = {"type": "object", "properties": {lg: _NUM_OR_NULL for lg in LEGS}, "required": list(LEGS)}
    per_leg_bool = {"type": "object", "properties": {lg: BOOL for lg in LEGS}, "required": list(LEGS)}
    params_schema = GaitParams.model_json_schema(ref_template="#/$defs/{model}")
    defs = params_schema.pop("$defs", {})
    defs["GaitParams"] = params_schema
    return {
        "gaitdeck.ParamsDocument": {
            "title": "gaitdeck.ParamsDocument", "type": "object",
            "description": "the parameter file (params_io envelope): kind, schema version, units, the set",
            "properties": {"gaitdeck": {"const": "gait-params"}, "schema_version": INT, "name": STR,
                           "units": {"type": "object", "additionalProperties": STR},
                           "params": {"$ref": "#/$defs/GaitParams"}},
            "required": ["gaitdeck", "schema_version", "units", "params"], "$defs": defs,
        },
        "gaitdeck.CycleSummary": {
            "title": "gaitdeck.CycleSummary", "type": "object",
            "description": "verdict of the analysed cycle: summary, located warnings, Table 7.1 energy layout",
            "properties": {"profile": STR, "options": {"type": "object"}, "summary": {"type": "object"},
                           "warnings": json_array({"type": "object", "properties": {
                               "code": STR, "severity": STR, "message": STR, "time_s": _NUM_OR_NULL,
                               "leg": {"type": ["string", "null"]}, "joint": {"type": ["string", "null"]},
                               "value": _NUM_OR_NULL, "limit": _NUM_OR_NULL}}),
                           "energy": {"type": "object"}},
            "required": ["profile", "options", "summary", "warnings", "energy"],
        },
        "gaitdeck.JointState": {
            "title": "gaitdeck.JointState", "type": "object",
            "description": "joint angles (Table 2.1 convention) and their derivatives, per leg and joint",
            "properties": {
                "time_s": NUM,
                "position_rad": _per_leg_joint(_NUM_OR_NULL, "joint angle [rad]"),
                "velocity_rad_s": _per_leg_joint(_NUM_OR_NULL, "joint speed [rad/s]"),
                "acceleration_rad_s2": _per_leg_joint(_NUM_OR_NULL, "joint acceleration [rad/s^2]"),
                "limit_excess_rad": _per_leg_joint(_NUM_OR_NULL, "distance beyond the joint limit [rad], 0 inside"),
            },
            "required": ["time_s", "position_rad", "velocity_rad_s", "acceleration_rad_s2", "limit_excess_rad"],
        },
        "gaitdeck.JointLoad": {
            "title": "gaitdeck.JointLoad", "type": "object",
            "description": "joint torque against what the actuator gives at that speed, and the current",
            "properties": {
                "time_s": NUM,
                "torque_nm": _per_leg_joint(_NUM_OR_NULL, "joint torque [N m] (RNEA with the ground wrench)"),
                "available_torque_nm": _per_leg_joint(_NUM_OR_NULL, "actuator torque available at the joint speed [N m]"),
                "current_a": _per_leg_joint(_NUM_OR_NULL, "current of the joint's servos [A]"),
            },
            "required": ["time_s", "torque_nm", "available_torque_nm", "current_a"],
        },
        "gaitdeck.Balance": {
            "title": "gaitdeck.Balance", "type": "object",
            "description": "COM (Eq. 5.1), ZMP three ways (Eq. 4.5, 4.3, 4.1) and their margins to the support polygon",
            "properties": {
                "time_s": NUM, "stance": {"type": "string", "enum": ["right", "left", "none"]},
                "contact": per_leg_bool, "contact_share": per_leg_num,
                "contact_cop_m": {"type": "object", "description": "each foot's centre of pressure (world x-y), "
                                  "null off the ground", "properties": {lg: xy for lg in LEGS}, "required": list(LEGS)},
                "com_m": xyz,
                "zmp_lipm_m": xy, "zmp_multimass_m": xy, "zmp_exact_m": xy,
                "margin_m": {"type": "object", "properties": {"lipm": _NUM_OR_NULL, "multimass": _NUM_OR_NULL,
                                                              "exact": _NUM_OR_NULL},
                             "required": ["lipm", "multimass", "exact"]},
                "ground_force_n": xyz,
            },
            "required": ["time_s", "stance", "contact", "contact_share", "contact_cop_m", "com_m", "zmp_lipm_m", "zmp_multimass_m",
                         "zmp_exact_m", "margin_m", "ground_force_n"],
        },
    }


#: topic -> schema name
TOPICS = {
    "/gaitdeck/params": "gaitdeck.ParamsDocument",
    "/gaitdeck/summary": "gaitdeck.CycleSummary",
    "/gaitdeck/joints": "gaitdeck.JointState",
    "/gaitdeck/torques": "gaitdeck.JointLoad",
    "/gaitdeck/balance": "gaitdeck.Balance",
    "/tf": "foxglove.FrameTransform",
    "/scene/footprints": "foxglove.SceneUpdate",
    "/scene/paths": "foxglove.SceneUpdate",
    "/scene/support": "foxglove.SceneUpdate",
}


# --- messages ----------------------------------------------------------------------------

def _f(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _color(r, g, b, a=1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


_IDENTITY_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
LEG_COLORS = {"right": _color(0.85, 0.25, 0.2), "left": _color(0.2, 0.45, 0.85)}
COM_COLOR, ZMP_COLORS = _color(0.95, 0.75, 0.1), {"lipm": _color(0.6, 0.6, 0.6), "multimass": _color(0.1, 0.7, 0.3),
                                                  "exact": _color(0.7, 0.2, 0.7)}


def _points(xyz: np.ndarray) -> list[dict]:
    """Foxglove points of the finite rows of an (N, 3) array."""
    ok = np.all(np.isfinite(xyz), axis=1)
    return [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2])} for p in xyz[ok]]


def _line(kind: int, points: list[dict], color: dict, thickness: float = 0.004) -> dict:
    return {"type": kind, "pose": _IDENTITY_POSE, "thickness": thickness, "scale_invariant": False, "points": points,
            "color": color, "colors": [], "indices": []}


def _sphere(p, diameter: float, color: dict) -> dict:
    return {"pose": {"position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
                     "orientation": _IDENTITY_POSE["orientation"]},
            "size": {"x": diameter, "y": diameter, "z": diameter}, "color": color}


def _entity(ns: int, eid: str, lines=(), spheres=(), metadata=None) -> dict:
    return {"timestamp": timestamp(ns), "frame_id": WORLD, "id": eid, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False, "metadata": [{"key": k, "value": str(v)} for k, v in (metadata or {}).items()],
            "arrows": [], "cubes": [], "spheres": list(spheres), "cylinders": [], "lines": list(lines),
            "triangles": [], "texts": [], "models": []}


def _per_leg_joint_values(a: np.ndarray, legs, joints) -> dict:
    """(2, 6) -> {leg: {joint: value}}."""
    return {lg: {j: _f(a[li, k]) for k, j in enumerate(joints)} for li, lg in enumerate(legs)}


def _dumps(msg) -> bytes:
    return json.dumps(msg, allow_nan=False, separators=(",", ":")).encode("utf-8")


def mcap_bytes(result: GaitResult, name: str | None = None) -> bytes:
    """The MCAP file of one analysed cycle (see the module docstring for the channels)."""
    from mcap.writer import Writer

    r = result
    legs, joints = list(r.legs), list(r.joint_names)
    n = r.time_s.shape[0]
    ns = [int(round(float(t) * 1e9)) for t in r.time_s]

    out = io.BytesIO()
    w = Writer(out)
    w.start(profile="", library="gaitdeck")
    schemas = {"foxglove.SceneUpdate": SCENE_UPDATE_SCHEMA, "foxglove.FrameTransform": FRAME_TRANSFORM_SCHEMA,
               **_plain_schemas()}
    schema_ids = {sname: w.register_schema(name=sname, encoding="jsonschema", data=_dumps(s))
                  for sname, s in schemas.items()}
    ch = {topic: w.register_channel(topic=topic, message_encoding="json", schema_id=schema_ids[sname])
          for topic, sname in TOPICS.items()}
    seq = {topic: 0 for topic in TOPICS}

    def add(topic: str, t_ns: int, msg) -> None:
        w.add_message(channel_id=ch[topic], log_time=t_ns, publish_time=t_ns, data=_dumps(msg), sequence=seq[topic])
        seq[topic] += 1

    w.add_metadata("gaitdeck", {"profile": r.profile_name, "name": name or "", "samples": str(n),
                                "period_s": repr(float(r.summary.period_s)), "dt_s": repr(float(r.dt_s))})

    # Once, at t = 0: the parameter file, the verdict, the footprints and the paths.
    t0 = ns[0]
    add("/gaitdeck/params", t0, params_document(r.params, name))
    d = r.to_dict(arrays=False)
    add("/gaitdeck/summary", t0, {k: d[k] for k in ("profile", "options", "summary", "warnings", "energy")})
    feet = []
    for i, fp in enumerate(r.footprints):
        corners = np.column_stack([fp.corners, np.full(len(fp.corners), 0.001)])
        feet.append(_entity(t0, f"footprint_{i}_{fp.leg}", lines=[_line(1, _points(corners), LEG_COLORS[fp.leg])],
                            metadata={"leg": fp.leg, "t_on_s": f"{fp.t_on_s:.4f}", "t_off_s": f"{fp.t_off_s:.4f}",
                                      "slip_m": f"{fp.slip_m:.5f}"}))
    add("/scene/footprints", t0, {"deletions": [], "entities": feet})
    ground = lambda xy: np.column_stack([xy[:, 0], xy[:, 1], np.zeros(len(xy))])  # noqa: E731
    paths = [_entity(t0, "com_path", lines=[_line(0, _points(r.com), COM_COLOR)]),
             _entity(t0, "com_ground_path", lines=[_line(0, _points(ground(r.com[:, :2])), COM_COLOR, 0.002)])]
    for kind, arr in (("lipm", r.zmp_lipm), ("multimass", r.zmp_multimass), ("exact", r.zmp_exact)):
        paths.append(_entity(t0, f"zmp_{kind}_path", lines=[_line(0, _points(ground(arr)), ZMP_COLORS[kind])]))
    add("/scene/paths", t0, {"deletions": [], "entities": paths})

    # Per sample: frames, support polygon, joints, loads, balance.
    frames = r.link_frames_in_world()  # (2, n, 8, 4, 4)
    quat_frames = quaternion_xyzw(frames[..., :3, :3].reshape(-1, 3, 3)).reshape(frames.shape[:3] + (4,))
    quat_pelvis = quaternion_xyzw(r.pelvis_in_world[:, :3, :3])
    names = [leg_frame_names(lg) for lg in legs]
    stance_name = {0: "right", 1: "left"}
    for i in range(n):
        t = ns[i]
        add("/tf", t, frame_transform(t, WORLD, PELVIS, r.pelvis_in_world[i, :3, 3], quat_pelvis[i]))
        for li in range(len(legs)):
            for k, child in enumerate(names[li]):
                add("/tf", t, frame_transform(t, WORLD, child, frames[li, i, k, :3, 3], quat_frames[li, i, k]))
        hull = r.support_hull[i]
        hull = hull[np.all(np.isfinite(hull), axis=1)]
        support = [_line(1, _points(np.column_stack([hull, np.full(len(hull), 0.002)])), _color(0.1, 0.7, 0.3, 0.8))]
        marks = [_sphere((r.com[i, 0], r.com[i, 1], 0.0), 0.02, COM_COLOR)]
        for kind, arr in (("multimass", r.zmp_multimass), ("exact", r.zmp_exact)):
            if np.all(np.isfinite(arr[i])):
                marks.append(_sphere((arr[i, 0], arr[i, 1], 0.0), 0.015, ZMP_COLORS[kind]))
        add("/scene/support", t, {"deletions": [], "entities": [
            _entity(t, "support_polygon", lines=support), _entity(t, "balance_points", spheres=marks)]})
        ts = float(r.time_s[i])
        add("/gaitdeck/joints", t, {
            "time_s": ts,
            "position_rad": _per_leg_joint_values(r.joint_angles[:, i], legs, joints),
            "velocity_rad_s": _per_leg_joint_values(r.joint_velocities[:, i], legs, joints),
            "acceleration_rad_s2": _per_leg_joint_values(r.joint_accelerations[:, i], legs, joints),
            "limit_excess_rad": _per_leg_joint_values(r.joint_limit_excess[:, i], legs, joints),
        })
        add("/gaitdeck/torques", t, {
            "time_s": ts,
            "torque_nm": _per_leg_joint_values(r.joint_torques[:, i], legs, joints),
            "available_torque_nm": _per_leg_joint_values(r.available_torque[:, i], legs, joints),
            "current_a": _per_leg_joint_values(r.joint_current[:, i], legs, joints),
        })
        add("/gaitdeck/balance", t, {
            "time_s": ts, "stance": stance_name.get(int(r.stance[i]), "none"),
            "contact": {lg: bool(r.contact[li, i]) for li, lg in enumerate(legs)},
            "contact_share": {lg: _f(r.contact_share[li, i]) for li, lg in enumerate(legs)},
            "contact_cop_m": {lg: {"x": _f(r.contact_cop[li, i, 0]), "y": _f(r.contact_cop[li, i, 1])}
                              for li, lg in enumerate(legs)},
            "com_m": {"x": _f(r.com[i, 0]), "y": _f(r.com[i, 1]), "z": _f(r.com[i, 2])},
            "zmp_lipm_m": {"x": _f(r.zmp_lipm[i, 0]), "y": _f(r.zmp_lipm[i, 1])},
            "zmp_multimass_m": {"x": _f(r.zmp_multimass[i, 0]), "y": _f(r.zmp_multimass[i, 1])},
            "zmp_exact_m": {"x": _f(r.zmp_exact[i, 0]), "y": _f(r.zmp_exact[i, 1])},
            "margin_m": {"lipm": _f(r.margin_lipm[i]), "multimass": _f(r.margin_multimass[i]),
                         "exact": _f(r.margin_exact[i])},
            "ground_force_n": {"x": _f(r.ground_force[i, 0]), "y": _f(r.ground_force[i, 1]),
                               "z": _f(r.ground_force[i, 2])},
        })
    w.finish()
    return out.getvalue()


__all__ = ["FORMATS", "MEDIA_TYPES", "TOPICS", "Exported", "export_filename", "export_mcap", "export_params", "safe_file_stem",
           "leg_frame_names", "mcap_bytes"]
