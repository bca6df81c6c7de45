"""What a URDF's shapes and inertials say, for the import (``kinematics/urdf_import.py``):
plausible inertias (the radius of gyration against a unit slip), and the points of a foot's
collision geometry (boxes, cylinders, spheres, and meshes' bounds through trimesh, found next
to the file or in a ``package://`` directory above it), from which the sole is taken.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from typing import TYPE_CHECKING

from .profile_file import inertia_problem
from .urdf_file import UrdfError, UrdfRobot

if TYPE_CHECKING:  # annotations only: urdf_legs uses this module to find the feet
    from .urdf_legs import LegChain

#: a link's radius of gyration outside this band is implausible for a humanoid [m]
GYRATION_BAND_M = (5e-4, 1.0)


def check_link_inertials(robot: UrdfRobot, file_name: str, warnings: list[str]) -> None:
    total = 0.0
    for name, link in robot.links.items():
        ine = link.inertial
        if ine is None or ine.mass_kg == 0:
            continue
        total += ine.mass_kg
        problem = inertia_problem(ine.inertia_kg_m2)
        if problem:
            raise UrdfError(f"link {name}.inertial.inertia", f"{problem}; {file_name} needs a physical inertia here")
        r = math.sqrt(float(np.linalg.eigvalsh(ine.inertia_kg_m2)[-1]) / ine.mass_kg)
        lo, hi = GYRATION_BAND_M
        if not lo <= r <= hi:
            k = round(math.log10(0.05 / r) * 2 / 3)  # powers of 1000: g, mm and their squares
            factor = 10.0 ** (3 * k)
            warnings.append(f"link {name}: radius of gyration {r:.3g} m for {ine.mass_kg:.3g} kg is implausible "
                            f"(the inertia is likely in other units); x {factor:.0e} would make it "
                            f"{r * math.sqrt(factor):.3g} m")
        if ine.mass_kg > 200:
            warnings.append(f"link {name}: mass {ine.mass_kg:g} kg is implausible for a humanoid link "
                            "(grams written as kilograms?)")
    if total <= 0:
        raise UrdfError("links", "no link has a mass: the profile needs the robot's masses")


def _resolve_mesh(filename: str, base_dir: Path | None) -> Path | None:
    if base_dir is None:
        return None
    if filename.startswith("file://"):
        p = Path(filename[len("file://"):])
        return p if p.is_file() else None
    if filename.startswith("package://"):
        package, _, rest = filename[len("package://"):].partition("/")
        for d in (base_dir, *base_dir.parents[:4]):
            for cand in (d / package / rest, d / rest):
                if cand.is_file():
                    return cand
        return None
    p = base_dir / filename
    return p if p.is_file() else None


def shape_points(shape, base_dir: Path | None = None, notes: list[str] | None = None,
                 where: str = "") -> np.ndarray | None:
    """(K, 3) points of a shape's bounding box in its own frame, or None (a mesh not found,
    said in ``notes``)."""
    if shape.kind == "box":
        half = np.array(shape.size) / 2
    elif shape.kind == "cylinder":
        half = np.array([shape.size[0], shape.size[0], shape.size[1] / 2])
    elif shape.kind == "sphere":
        half = np.full(3, shape.size[0])
    else:
        path = _resolve_mesh(shape.filename, base_dir)
        if path is None:
            if notes is not None:
                notes.append(f"{where}: mesh {shape.filename} not found")
            return None
        try:
            import trimesh

            mesh = trimesh.load(str(path), force="mesh")
            lo, hi = np.asarray(mesh.bounds) * np.array(shape.scale)
        except Exception as e:  # a mesh file trimesh cannot read: the sole is then assumed
            if notes is not None:
                notes.append(f"{where}: mesh {shape.filename} unreadable ({type(e).__name__})")
            return None
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half


def foot_points(robot: UrdfRobot, chain: LegChain, poses: dict[str, np.ndarray], base_dir: Path | None,
                 notes: list[str]) -> np.ndarray:
    pts = []
    for name in robot.subtree(chain.foot):
        for k, shape in enumerate(robot.links[name].collisions):
            local = shape_points(shape, base_dir, notes, f"link {name}.collision[{k}]")
            if local is not None:
                frame = poses[name] @ shape.origin
                pts.append(local @ frame[:3, :3].T + frame[:3, 3])
    return np.concatenate(pts) if pts else np.zeros((0, 3))


__all__ = ["check_link_inertials", "foot_points", "shape_points", "GYRATION_BAND_M"]
