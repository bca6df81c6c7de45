"""Pure numpy geometry for the 3D view: robot part poses, quaternions, line and mesh buffers.

No viser here, so the shapes can be tested without a server. Conventions: world z up, x
forward at the start of the cycle; quaternions are ``wxyz`` (viser's order).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ...gait.analysis import GaitResult
from ...kinematics.profile import LEGS, RobotProfile
from ...kinematics.robot_model import quaternion_wxyz

#: Unit cube centred at the origin (the batched robot parts scale it per part).
CUBE_VERTICES = np.array(
    [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32
)
CUBE_FACES = np.array(
    [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.uint32
)

# Frames of ``GaitResult.leg_frames_in_hip``: D-H frames 0..6, then the foot frame.
HIP_FRAME, KNEE_FRAME, ANKLE_FRAME, SOLE_FRAME, FOOT_FRAME = 2, 3, 4, 6, 7

#: Drawing sizes [m]. The dissertation gives no link cross-sections or body shapes: these are
#: only for the picture; lengths and positions come from the profile and the FK.
THIGH_WIDTH, SHIN_WIDTH, ANKLE_WIDTH = 0.075, 0.065, 0.05
SOLE_THICKNESS = 0.02
UPPER_BODY_BOXES = {  # name in profile.upper_bodies -> box dimensions (x, y, z)
    "torso": (0.14, 0.26, 0.34),
    "head": (0.13, 0.12, 0.15),
    "upper_arm_left": (0.05, 0.05, 0.21),
    "upper_arm_right": (0.05, 0.05, 0.21),
    "forearm_left": (0.045, 0.045, 0.23),
    "forearm_right": (0.045, 0.045, 0.23),
}

LEG_COLORS = {"right": (220, 70, 60), "left": (50, 110, 220)}


def wxyz_to_rotation(q: np.ndarray) -> np.ndarray:
    """(..., 4) ``wxyz`` -> (..., 3, 3)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def _segment_rotation(p0: np.ndarray, p1: np.ndarray, forward: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations whose z axis runs from p0 to p1 and x axis leans to ``forward``."""
    z = p1 - p0
    z /= np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), 1e-12)
    x = forward - np.sum(forward * z, axis=-1, keepdims=True) * z
    x /= np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


@dataclass(frozen=True)
class RobotPoses:
    """Every drawn robot part over the cycle: one unit cube per part, scaled and posed."""

    names: tuple[str, ...]  # (K,)
    scales: np.ndarray  # (K, 3) box dimensions [m]
    colors: np.ndarray  # (K, 3) uint8
    positions: np.ndarray  # (n, K, 3) box centres in the world [m]
    wxyzs: np.ndarray  # (n, K, 4)


@dataclass(frozen=True)
class RobotParts:
    """The same parts with rotation matrices (what the box meshes need; no quaternions)."""

    names: tuple[str, ...]  # (K,)
    scales: np.ndarray  # (K, 3)
    colors: np.ndarray  # (K, 3) uint8
    positions: np.ndarray  # (n, K, 3)
    rotations: np.ndarray  # (n, K, 3, 3)


def robot_parts(result: GaitResult, profile: RobotProfile, samples=slice(None)) -> RobotParts:
    """Pose the robot's parts at ``samples`` from the FK frames of ``result``.

    Legs: thigh (hip to knee), shin (knee to ankle) and ankle link (ankle to sole) as boxes
    between consecutive D-H frame origins, the sole as a box on the foot frame. Upper body:
    pelvis, and a box per profile upper body (torso, head, arms) centred on its COM, all rigid
    on the pelvis (the waist and arms are held still while walking). ``samples`` (a slice
    or index array) poses only those samples: the animation poses one frame at a time.
    """
    frames = result.link_frames_in_world(samples)  # (2, n, 8, 4, 4)
    names, scales, colors, pos, rot = [], [], [], [], []
    seg_p0, seg_p1, seg_fwd = [], [], []
    for li, leg in enumerate(LEGS):
        f = frames[li]
        origin = f[:, :, :3, 3]  # (n, 8, 3)
        foot_r = f[:, FOOT_FRAME, :3, :3]
        col = np.array(LEG_COLORS[leg])
        for name, a, b, width in (("thigh", HIP_FRAME, KNEE_FRAME, THIGH_WIDTH),
                                  ("shin", KNEE_FRAME, ANKLE_FRAME, SHIN_WIDTH),
                                  ("ankle", ANKLE_FRAME, SOLE_FRAME, ANKLE_WIDTH)):
            p0, p1 = origin[:, a], origin[:, b]
            length = float(np.linalg.norm(p1[0] - p0[0]))  # rigid links: the same at every sample
            names.append(f"{leg}_{name}")
            scales.append((width, width, max(length, 1e-3)))
            colors.append(col if name != "ankle" else col * 0.7)
            pos.append((p0 + p1) / 2)
            rot.append(None)  # filled below, all segments in one batch
            seg_p0.append(p0)
            seg_p1.append(p1)
            seg_fwd.append(foot_r[:, :, 0])
        centre_in_foot = np.append(profile.sole_centre_of(leg), SOLE_THICKNESS / 2)
        names.append(f"{leg}_sole")
        scales.append((profile.sole_length_m, profile.sole_width_m, SOLE_THICKNESS))
        colors.append(col * 0.55)
        pos.append(origin[:, FOOT_FRAME] + foot_r @ centre_in_foot)
        rot.append(foot_r)
    seg_rot = _segment_rotation(np.stack(seg_p0, 1), np.stack(seg_p1, 1), np.stack(seg_fwd, 1))  # (n, S, 3, 3)
    it = iter(range(seg_rot.shape[1]))
    rot = [seg_rot[:, next(it)] if r is None else r for r in rot]
    pelvis = result.pelvis_in_world[samples]
    pr, pp = pelvis[:, :3, :3], pelvis[:, :3, 3]
    upper = [("pelvis", np.zeros(3), (0.11, profile.hip_spacing_m + 0.09, 0.07), np.eye(3))]
    for body in profile.upper_bodies:
        if body.name in UPPER_BODY_BOXES:
            upper.append((body.name, np.asarray(body.com_m, dtype=float), UPPER_BODY_BOXES[body.name], np.eye(3)))
        else:  # an imported robot's part: the box of its mass and inertia
            dims, axes = equivalent_box(body.mass_kg, body.inertia_kg_m2)
            upper.append((body.name, np.asarray(body.com_m, dtype=float), dims, axes))
    centres = np.array([c for _, c, _, _ in upper])  # (U, 3) in the pelvis frame
    pos.extend(np.moveaxis(pp[:, None] + np.einsum("nij,uj->nui", pr, centres), 1, 0))
    for name, _, dims, axes in upper:
        names.append(name)
        scales.append(dims)
        colors.append((200, 200, 205) if name != "pelvis" else (120, 120, 130))
        rot.append(pr @ axes)
    return RobotParts(tuple(names), np.asarray(scales, dtype=np.float64),
                      np.clip(np.asarray(colors), 0, 255).astype(np.uint8), np.stack(pos, axis=1),
                      np.stack(rot, axis=1))


def equivalent_box(mass_kg: float, inertia_kg_m2: np.ndarray) -> tuple[tuple[float, float, float], np.ndarray]:
    """Edges (3,) [m] and axes (3, 3) of the uniform box with this mass and inertia about its
    centre: I_x = m (b^2 + c^2) / 12 and so on, so a^2 = 6 (I_y + I_z - I_x) / m; edges kept
    within 1 cm .. 0.6 m (a point mass, a slab)."""
    moments, axes = np.linalg.eigh(inertia_kg_m2)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    total = moments.sum()
    edges = [float(np.sqrt(max(6.0 * (total - 2.0 * i) / mass_kg, 0.0))) for i in moments]
    return tuple(min(max(e, 0.01), 0.6) for e in edges), axes


def robot_poses(result: GaitResult, profile: RobotProfile, samples=slice(None)) -> RobotPoses:
    """:func:`robot_parts` with ``wxyz`` quaternions and float32 arrays (viser's wire types)."""
    parts = robot_parts(result, profile, samples)
    return RobotPoses(parts.names, parts.scales.astype(np.float32), parts.colors,
                      parts.positions.astype(np.float32), quaternion_wxyz(parts.rotations).astype(np.float32))


def box_vertices(parts: RobotParts, sample: int = 0) -> np.ndarray:
    """(K, 8, 3) float32 corners of every part's box at ``sample`` (index into ``parts``)."""
    corners = CUBE_VERTICES[None].astype(np.float64) * parts.scales[:, None]  # (K, 8, 3)
    verts = np.einsum("kij,kvj->kvi", parts.rotations[sample], corners) + parts.positions[sample][:, None]
    return verts.astype(np.float32)


#: The ground grid [m]: a small cross every GRID_MAJOR_M, a dot at every GRID_MINOR_M crossing.
#: No lines: software WebGL (SwiftShader) pays for every long thin triangle across the whole
#: height it spans, whatever its width. Measured in headless Chromium on the 2-core VM: 38
#: lines at 0.1 m added 15-30 ms to every frame, 10 lines at 0.5 m 3-5 ms, viser's grid
#: shader ~15 ms; the dots and crosses about 1 ms.
GRID_X = (-0.5, 1.5)
GRID_Y = (-1.0, 1.0)
GRID_MAJOR_M = 0.5
GRID_MINOR_M = 0.1


def ground_crosses(x_range=GRID_X, y_range=GRID_Y, cell: float = GRID_MAJOR_M, arm: float = 0.03) -> np.ndarray:
    """(S, 2, 3) segments of a small "+" at every ``cell`` crossing of the ground grid (short
    segments: cheap to rasterise, unlike lines across the view)."""
    pts = ground_dots(x_range, y_range, cell)
    dx = np.array([arm, 0.0, 0.0], np.float32)
    dy = np.array([0.0, arm, 0.0], np.float32)
    return np.concatenate([np.stack([pts - dx, pts + dx], 1), np.stack([pts - dy, pts + dy], 1)]).astype(np.float32)


def ground_dots(x_range=GRID_X, y_range=GRID_Y, cell: float = GRID_MINOR_M) -> np.ndarray:
    """(P, 3) points at the crossings of a ``cell`` grid on the ground (drawn as a point
    cloud: a few pixels each, nearly free to render in software)."""
    xs = np.arange(x_range[0], x_range[1] + 1e-9, cell)
    ys = np.arange(y_range[0], y_range[1] + 1e-9, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1).astype(np.float32)


def ribbon(segments: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """(S, 2, 3) segments -> a flat ribbon mesh ((4S, 3) vertices, (2S, 3) faces): one quad
    per segment, ``width`` wide in the horizontal plane.

    Used instead of line primitives: a browser without a GPU renders viser's fat lines in
    software at several ms per line node and frame, a few flat quads in a fraction of that.
    Seen from above, a ground path drawn this way reads like a line of that width.
    """
    seg = np.asarray(segments, dtype=np.float32)
    if len(seg) == 0:
        seg = np.zeros((1, 2, 3), np.float32)
    d = seg[:, 1, :2] - seg[:, 0, :2]
    length = np.linalg.norm(d, axis=1, keepdims=True)
    normal = np.where(length > 1e-9, np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(length, 1e-9),
                      np.array([[0.0, 1.0]], np.float32))
    off = np.zeros((len(seg), 3), np.float32)
    off[:, :2] = normal * (width / 2)
    verts = np.stack([seg[:, 0] - off, seg[:, 0] + off, seg[:, 1] + off, seg[:, 1] - off], axis=1).reshape(-1, 3)
    base = (np.arange(len(seg), dtype=np.uint32) * 4)[:, None]
    faces = np.concatenate([base + np.array([0, 1, 2], np.uint32), base + np.array([0, 2, 3], np.uint32)])
    return verts.astype(np.float32), faces.astype(np.uint32)


def strip(paths, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Polylines ((m, 3) points each, or one array) -> one flat ribbon mesh along each, ``width``
    wide in the horizontal plane: two vertices per point ((2M, 3) vertices, (2M - 2P, 3) faces
    for P paths of M points in all). Half the vertices of :func:`ribbon` on the same points (a
    path's segments share their ends), so half the bytes per redraw, and no gaps at the joints."""
    if isinstance(paths, np.ndarray):
        paths = [paths]
    verts, faces, base = [], [], 0
    for pts in paths:
        pts = np.asarray(pts, dtype=np.float32)
        if len(pts) < 2:
            pts = np.zeros((2, 3), np.float32)
        d = np.empty((len(pts), 2), np.float32)  # horizontal tangent at each point
        d[1:-1] = pts[2:, :2] - pts[:-2, :2]
        d[0] = pts[1, :2] - pts[0, :2]
        d[-1] = pts[-1, :2] - pts[-2, :2]
        length = np.linalg.norm(d, axis=1, keepdims=True)
        normal = np.where(length > 1e-9, np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(length, 1e-9),
                          np.array([[0.0, 1.0]], np.float32))
        off = np.zeros((len(pts), 3), np.float32)
        off[:, :2] = normal * (width / 2)
        verts.append(np.stack([pts - off, pts + off], axis=1).reshape(-1, 3))
        k = base + 2 * np.arange(len(pts) - 1, dtype=np.uint32)[:, None]
        faces.append(np.concatenate([k + np.array([0, 1, 3], np.uint32), k + np.array([0, 3, 2], np.uint32)]))
        base += 2 * len(pts)
    return np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.uint32)


def polyline_segments(points: np.ndarray, closed: bool = False) -> np.ndarray:
    """(m, 3) points -> (m - 1, 2, 3) segments (or (m, 2, 3) when ``closed``)."""
    points = np.asarray(points, dtype=np.float32)
    end = np.roll(points, -1, axis=0) if closed else points[1:]
    start = points if closed else points[:-1]
    return np.stack([start, end], axis=1)


def lift(xy: np.ndarray, z: float) -> np.ndarray:
    """(m, 2) ground points -> (m, 3) at height ``z``."""
    xy = np.asarray(xy, dtype=np.float32)
    return np.concatenate([xy, np.full((len(xy), 1), z, dtype=np.float32)], axis=1)


def footprint_outlines(result: GaitResult, leg: str | None = None, z: float = 0.002) -> np.ndarray:
    """The footprints (of one leg, or all) as closed outlines: (4F, 2, 3) segments."""
    segs = [polyline_segments(lift(fp.corners, z), closed=True) for fp in result.footprints
            if leg is None or fp.leg == leg]
    if not segs:
        return np.zeros((1, 2, 3), np.float32)
    return np.concatenate(segs).astype(np.float32)


def footprint_mesh(result: GaitResult, leg: str, z: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """Filled sole rectangles of one leg: ((4F, 3) vertices, (2F, 3) faces); a degenerate
    triangle when the leg has no footprint (viser needs a non-empty mesh)."""
    corners = [fp.corners for fp in result.footprints if fp.leg == leg]
    if not corners:
        return np.zeros((3, 3), np.float32), np.array([[0, 1, 2]], np.uint32)
    verts = np.concatenate([lift(c, z) for c in corners]).astype(np.float32)
    base = np.arange(len(corners))[:, None] * 4
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]]).astype(np.uint32)
    return verts, faces


def hull_loop(hull: np.ndarray, z: float = 0.004) -> np.ndarray:
    """One support polygon (8, 2) NaN padded -> (8, 2, 3) closed loop with a fixed shape
    (the padding repeats the last vertex as zero-length segments), so updates are in place."""
    valid = hull[np.all(np.isfinite(hull), axis=1)]
    if len(valid) == 0:
        return np.zeros((len(hull), 2, 3), np.float32)
    pts = np.concatenate([valid, np.repeat(valid[-1:], len(hull) - len(valid), axis=0)])
    loop = polyline_segments(lift(pts, z), closed=True)
    return loop


#: Drawn paths keep at most this many points: a 100 Hz cycle is smooth at a third of its
#: samples, and software WebGL (no GPU) pays per line segment.
MAX_PATH_POINTS = 60


@lru_cache(maxsize=64)
def _decimation(n: int, max_points: int) -> np.ndarray:
    idx = np.unique(np.append(np.linspace(0, n - 1, max_points).round().astype(int), n - 1))
    idx.setflags(write=False)
    return idx


def decimate(points: np.ndarray, max_points: int = MAX_PATH_POINTS) -> np.ndarray:
    """Every k-th sample so at most ``max_points`` remain (the last sample is kept)."""
    n = len(points)
    if n <= max_points:
        return points
    return points[_decimation(n, max_points)]


def path_points(points: np.ndarray, max_points: int = MAX_PATH_POINTS) -> np.ndarray:
    """(n, 3) path -> at most ``max_points`` of its samples, NaN samples dropped."""
    points = np.asarray(points, dtype=np.float32)
    return decimate(points[np.all(np.isfinite(points), axis=1)], max_points)


def path_segments(points: np.ndarray, max_points: int = MAX_PATH_POINTS) -> np.ndarray:
    """(n, 3) path -> (m - 1, 2, 3) segments over at most ``max_points`` of its samples,
    NaN samples dropped."""
    points = np.asarray(points, dtype=np.float32)
    points = decimate(points[np.all(np.isfinite(points), axis=1)], max_points)
    if len(points) < 2:
        return np.zeros((1, 2, 3), np.float32)
    return polyline_segments(points)
