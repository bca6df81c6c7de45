"""A robot profile from an uploaded URDF: the one rule ``POST /api/profile/import`` and the
page's Files tab share (``kinematics/urdf_import.py`` does the work; the command line's
``gaitdeck profile import`` is the same import with files on disk).

Plain URDF only: a xacro file runs Python when it is expanded, so an upload is never
expanded (the command line expands the files its user names). Meshes are not uploaded: a
sole whose mesh is missing is assumed, and said. Nothing is stored on the server: the
answer is the profile as YAML, for ``gaitdeck serve --profile`` on the robot's machine.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..kinematics.errors import InputError
from ..kinematics.profile import JOINTS, LEGS, profile_from_dict
from ..kinematics.urdf_import import import_urdf, profile_yaml
from .export import safe_file_stem


@dataclass(frozen=True)
class RobotImport:
    """``report``: what was found (JSON-ready); ``yaml_text``: the profile file; ``filename``."""

    report: dict
    yaml_text: str
    filename: str


def import_robot(content: bytes, filename: str | None = None) -> RobotImport:
    """The profile of an uploaded URDF. Raises an ``InputError`` naming the field (the file, a
    link or a joint) and the reason."""
    name = filename or "robot.urdf"
    if name.endswith(".xacro") or b"xmlns:xacro" in content[:8192]:
        raise InputError("file", "a xacro file runs Python when it is expanded, so an upload is not: expand it "
                                 "where it lives with gaitdeck profile import ROBOT.urdf.xacro")
    result = import_urdf(content, name)
    profile = profile_from_dict(result.document)  # what is offered loads
    rec = profile.source_file.imported
    stem = safe_file_stem(name.rsplit(".", 1)[0] if "." in name else name, "robot")
    report = {
        "robot": rec.robot, "trunk_link": rec.trunk_link, "mass_kg": profile.total_mass_kg,
        "legs": {side: {role: getattr(getattr(rec.legs, side), role).joint for role in JOINTS} for side in LEGS},
        "kinematics": rec.kinematics, "kinematics_reason": rec.kinematics_reason,
        "links_m": {"l3": profile.l3, "l4": profile.l4, "l6": profile.l6}, "hip_spacing_m": profile.hip_spacing_m,
        "sole_m": {"length": profile.sole_length_m, "width": profile.sole_width_m,
                   "center_offset": profile.sole_center_offset_m.tolist()},
        "assumed": list(rec.assumed), "warnings": list(rec.warnings), "profile_file": f"{stem}.yaml",
    }
    return RobotImport(report, profile_yaml(result), f"{stem}.yaml")


__all__ = ["RobotImport", "import_robot"]
