"""Foxglove's messages as JSON: the JSON schemas of those gaitdeck writes to MCAP, and builders.

Written from Foxglove's published message definitions (the names and the JSON shape Foxglove
expects of a JSON-encoded message). The ``foxglove-sdk`` package publishes the same schemas as
protobuf only (``FrameTransform.get_schema()``: encoding ``protobuf``, a FileDescriptorSet, and
messages encoded to protobuf), so a JSON channel cannot use them.
"""

from __future__ import annotations

__all__ = ["NUM", "INT", "BOOL", "STR", "TIME", "json_object", "json_array", "FRAME_TRANSFORM_SCHEMA",
           "SCENE_UPDATE_SCHEMA", "timestamp", "frame_transform"]


def json_object(title: str | None, properties: dict, description: str = "", required=None) -> dict:
    d = {"type": "object"}
    if title:
        d["title"] = title
    if description:
        d["description"] = description
    d["properties"] = properties
    d["required"] = list(properties) if required is None else required
    return d


def json_array(items: dict, description: str = "") -> dict:
    d = {"type": "array", "items": items}
    if description:
        d["description"] = description
    return d


NUM = {"type": "number"}
INT = {"type": "integer"}
BOOL = {"type": "boolean"}
STR = {"type": "string"}
TIME = json_object("time", {"sec": {"type": "integer", "minimum": 0},
                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_DURATION = json_object("duration", {"sec": INT,
                                     "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}})
_VEC3 = json_object("foxglove.Vector3", {"x": NUM, "y": NUM, "z": NUM})
_POINT3 = json_object("foxglove.Point3", {"x": NUM, "y": NUM, "z": NUM})
_QUAT = json_object("foxglove.Quaternion", {"x": NUM, "y": NUM, "z": NUM, "w": NUM})
_POSE = json_object("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_COLOR = json_object("foxglove.Color", {"r": NUM, "g": NUM, "b": NUM, "a": NUM})
_KEY_VALUE = json_object("foxglove.KeyValuePair", {"key": STR, "value": STR})
_LINE = json_object("foxglove.LinePrimitive", {
    "type": {"type": "integer", "enum": [0, 1, 2], "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
    "pose": _POSE, "thickness": NUM, "scale_invariant": BOOL, "points": json_array(_POINT3), "color": _COLOR,
    "colors": json_array(_COLOR), "indices": json_array({"type": "integer", "minimum": 0}),
})
_SPHERE = json_object("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR})
_CUBE = json_object("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR})
_TEXT = json_object("foxglove.TextPrimitive", {"pose": _POSE, "billboard": BOOL, "font_size": NUM,
                                               "scale_invariant": BOOL, "color": _COLOR, "text": STR})
_UNUSED = json_array({"type": "object", "description": "not used by gaitdeck (always empty)"})
_ENTITY = json_object("foxglove.SceneEntity", {
    "timestamp": TIME, "frame_id": STR, "id": STR, "lifetime": _DURATION, "frame_locked": BOOL,
    "metadata": json_array(_KEY_VALUE), "arrows": _UNUSED, "cubes": json_array(_CUBE),
    "spheres": json_array(_SPHERE), "cylinders": _UNUSED, "lines": json_array(_LINE), "triangles": _UNUSED,
    "texts": json_array(_TEXT), "models": _UNUSED,
}, "A visual element in a 3D scene")
_DELETION = json_object("foxglove.SceneEntityDeletion",
                        {"timestamp": TIME, "type": {"type": "integer", "enum": [0, 1]}, "id": STR})

SCENE_UPDATE_SCHEMA = json_object("foxglove.SceneUpdate",
                                  {"deletions": json_array(_DELETION), "entities": json_array(_ENTITY)},
                                  "An update to the entities displayed in a 3D scene")
FRAME_TRANSFORM_SCHEMA = json_object("foxglove.FrameTransform", {
    "timestamp": TIME, "parent_frame_id": STR, "child_frame_id": STR, "translation": _VEC3, "rotation": _QUAT,
}, "A transform between two reference frames in 3D space")


def timestamp(ns: int) -> dict:
    """A Foxglove time of ``ns`` nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def frame_transform(ns: int, parent: str, child: str, position_m, quat_xyzw) -> dict:
    """A ``foxglove.FrameTransform``: the pose of ``child`` in ``parent`` (translation [m], unit quaternion)."""
    return {"timestamp": timestamp(ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": float(position_m[0]), "y": float(position_m[1]), "z": float(position_m[2])},
            "rotation": {"x": float(quat_xyzw[0]), "y": float(quat_xyzw[1]), "z": float(quat_xyzw[2]),
                         "w": float(quat_xyzw[3])}}
