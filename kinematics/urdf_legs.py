"""The two legs of a URDF robot, and each leg as Table 2.1's chain with constant signs and offsets.

Finding the legs (:func:`find_legs`): the feet are the lowest leaves of the tree at the
all-zero pose (by their collision geometry where they have one), one on each side; the trunk
is the deepest link both hang from; a leg is the moving joints between the trunk and its foot,
whatever their names. Six are expected, in Table 2.1's order: hip yaw, roll, pitch, the knee,
ankle pitch, ankle roll. A ``mapping`` (role -> joint name, per leg) overrides the guess.

Mapping a leg onto Table 2.1 (:func:`table_2_1_map`). In the trunk's frame at the all-zero
pose the leg satisfies the closed form's conditions when

* the hip yaw axis is the trunk's z; the hip roll axis is perpendicular to it; the three
  pitch axes are parallel and perpendicular to the roll axis; the ankle roll axis is
  perpendicular to them;
* the three hip axes meet in one point (the hip centre), the ankle's two axes in another
  (the ankle centre), and the hip centre, the knee axis and the ankle centre lie in one
  plane perpendicular to the pitch axes.

Then the leg is Table 2.1's with l3 = the hip centre's distance from the knee axis, l4 = the
knee axis's from the ankle centre, l6 = the ankle centre's height above the sole, and each
joint's Table 2.1 angle is ``sign * q_urdf + offset``: the signs from the axis directions, the
yaw and roll offsets from where the roll and pitch axes point at q = 0, the pitch offsets from
the thigh's, the shin's and the foot's pitch at q = 0 (a bent knee or a thigh set forward in
the file). The foot link's pose in Table 2.1's foot frame is a constant. The map is then
checked: Table 2.1's FK at the mapped angles against the file's chain at random angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .profile_file import JOINTS, LEGS
from .urdf_file import UrdfError, UrdfRobot

#: directions closer than this are parallel / perpendicular [rad]; points closer than POINT_TOL_M coincide
ANGLE_TOL_RAD = 1e-6
POINT_TOL_M = 1e-6
#: a leg's map (Table 2.1's chain or its D-H rows) is used when its FK reproduces the file's to this
#: at random angles [m, and rad for rotations]
MAP_CHECK_TOL = 1e-6
#: Table 2.1's rows (theta_offset, alpha, a, d) with l3, l4, l6 put in by :func:`table_rows`
TABLE_2_1_ROWS = np.array([[math.pi / 2, math.pi / 2, 0, 0], [-math.pi / 2, -math.pi / 2, 0, 0], [0, 0, 1, 0],
                           [0, 0, 1, 0], [0, math.pi / 2, 0, 0], [0, 0, 1, 0]], dtype=float)
TABLE_2_1_FOOT = np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]], dtype=float)


@dataclass(frozen=True)
class LegChain:
    """One leg: ``joints`` the six moving joints in Table 2.1's order, ``foot`` the link the
    ankle roll carries, ``leaf`` the lowest link below it (where it was found)."""

    side: str
    joints: tuple[str, ...]
    foot: str
    leaf: str


@dataclass(frozen=True)
class LegMap:
    """A leg as Table 2.1's chain: theta_table = sign * q_urdf + offset_rad (JOINTS order);
    ``hip_centre_m`` in the trunk's frame; ``foot_in_table_foot`` (4, 4) the foot link's pose
    in the Table 2.1 foot frame; ``map_error`` the largest FK difference of the check."""

    side: str
    joints: tuple[str, ...]
    sign: np.ndarray
    offset_rad: np.ndarray
    l3: float
    l4: float
    l6: float
    hip_centre_m: np.ndarray
    ankle_centre_m: np.ndarray  # in frame 0 (at the hip centre, trunk axes) at the Table 2.1 zero pose
    foot_in_table_foot: np.ndarray
    map_error: float
    l6_source: str
    kinematics: str = "closed_form"  # or "numerical" (module doc)
    why: str = ""  # why the closed form does not apply, for a numerical leg
    dh: np.ndarray = field(default_factory=lambda: TABLE_2_1_ROWS.copy())  # (6, 4) theta_offset, alpha [rad], a, d [m]
    foot_rotation: np.ndarray = field(default_factory=lambda: TABLE_2_1_FOOT.copy())  # Eq. 2.8's role

    def table_angles(self, q_urdf: np.ndarray) -> np.ndarray:
        return self.sign * np.asarray(q_urdf) + self.offset_rad

    def urdf_angles(self, theta: np.ndarray) -> np.ndarray:
        return (np.asarray(theta) - self.offset_rad) * self.sign


class NotClosedFormError(UrdfError):
    """A leg that Table 2.1's closed form cannot solve; ``reason`` says which condition fails."""


def _lowest_z(robot: UrdfRobot, link: str, pose: np.ndarray) -> float:
    """The lowest point of a link's collision shapes' bounding boxes (a mesh: its origin; no
    file is read to find the feet) at ``pose``, or the link's origin."""
    from .urdf_geometry import shape_points

    z = []
    for shape in robot.links[link].collisions:
        frame = pose @ shape.origin
        local = shape_points(shape) if shape.kind != "mesh" else np.zeros((1, 3))
        z.extend((frame[:3, :3] @ local.T + frame[:3, 3:4])[2])
    return min(z) if z else float(pose[2, 3])


def _common_link(robot: UrdfRobot, a: str, b: str) -> str:
    """The deepest link both ``a`` and ``b`` hang from."""
    pa, pb = robot.path_from_root(a), robot.path_from_root(b)
    common = 0
    while common < min(len(pa), len(pb)) and pa[common] == pb[common]:
        common += 1
    return robot.joints[pa[common - 1]].child if common else robot.root


def _moving_between(robot: UrdfRobot, top: str, link: str) -> list[str]:
    path = robot.path_from_root(link)
    start = robot.path_from_root(top)
    return [j for j in path[len(start):] if robot.joints[j].moving]


def _chain_of(robot: UrdfRobot, side: str, joints: list[str], leaf: str, trunk: str) -> LegChain:
    if len(joints) != 6:
        found = ", ".join(joints) if joints else "none"
        raise UrdfError(f"legs.{side}", f"{len(joints)} moving joints between the trunk link {trunk} and the foot "
                                        f"({leaf}): {found}; a leg needs six: hip yaw, roll, pitch, knee, "
                                        "ankle pitch, ankle roll")
    for j in joints:
        if robot.joints[j].type == "prismatic":
            raise UrdfError(f"joint {j}", f"is prismatic: a leg of the {side} side must have revolute joints")
    return LegChain(side, tuple(joints), robot.joints[joints[-1]].child, leaf)


def find_legs(robot: UrdfRobot, mapping: dict[str, dict[str, str]] | None = None) -> tuple[str, dict[str, LegChain]]:
    """(trunk link, {"right": chain, "left": chain}) (module doc). Raises :class:`UrdfError`."""
    if mapping is not None:
        return _mapped_legs(robot, mapping)
    poses = robot.link_poses()
    leaves = [name for name in robot.links if not robot.children.get(name)
              and any(robot.joints[j].moving for j in robot.path_from_root(name))]
    if len(leaves) < 2:
        raise UrdfError("legs", f"no two legs found: {len(leaves)} chain(s) of moving joints end in a leaf link")
    by_height = sorted(leaves, key=lambda n: (_lowest_z(robot, n, poses[n]), n))
    first = by_height[0]
    y0 = poses[first][1, 3]
    other = next((n for n in by_height[1:] if abs(poses[n][1, 3]) > POINT_TOL_M and np.sign(poses[n][1, 3]) != np.sign(y0)
                  and n not in robot.subtree(robot.joints[robot.parent_joint[first]].child)), None)
    if other is None or abs(y0) <= POINT_TOL_M:
        raise UrdfError("legs", f"no two legs found: the lowest link {first} has no counterpart on the other side "
                                "(give the legs' joints with --map)")
    trunk = _common_link(robot, first, other)
    chains = {}
    for leaf in (first, other):
        side = "left" if poses[leaf][1, 3] - poses[trunk][1, 3] > 0 else "right"
        chains[side] = _chain_of(robot, side, _moving_between(robot, trunk, leaf), leaf, trunk)
    if set(chains) != set(LEGS):
        raise UrdfError("legs", "both feet found on the same side of the trunk")
    return trunk, chains


def _mapped_legs(robot: UrdfRobot, mapping: dict[str, dict[str, str]]) -> tuple[str, dict[str, LegChain]]:
    chains = {}
    for side in LEGS:
        roles = mapping.get(side)
        if not isinstance(roles, dict) or set(roles) != set(JOINTS):
            raise UrdfError(f"map.{side}", f"must name a joint for each of {', '.join(JOINTS)}")
        names = [roles[r] for r in JOINTS]
        for role, name in zip(JOINTS, names):
            if name not in robot.joints or not robot.joints[name].moving:
                raise UrdfError(f"map.{side}.{role}", f"no moving joint named {name}")
        path = robot.path_from_root(robot.joints[names[-1]].child)
        idx = [path.index(n) if n in path else -1 for n in names]
        if -1 in idx or idx != sorted(idx):
            raise UrdfError(f"map.{side}", "the joints do not form one chain in Table 2.1's order from the trunk down")
        between = [j for j in path[idx[0]:idx[-1] + 1] if robot.joints[j].moving]
        if between != names:
            extra = sorted(set(between) - set(names))
            raise UrdfError(f"map.{side}", f"moving joints between the mapped ones: {', '.join(extra)}")
        foot = robot.joints[names[-1]].child
        chains[side] = _chain_of(robot, side, names, foot, robot.joints[names[0]].parent)
    # the trunk: the deepest link above both hips
    return _common_link(robot, *(robot.joints[chains[s].joints[0]].parent for s in LEGS)), chains


def _intersection(points: list[np.ndarray], axes: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The point nearest to every line (p, a) in the least-squares sense, and its largest distance."""
    m, rhs = np.zeros((3, 3)), np.zeros(3)
    for p, a in zip(points, axes):
        proj = np.eye(3) - np.outer(a, a)
        m += proj
        rhs += proj @ p
    x = np.linalg.lstsq(m, rhs, rcond=None)[0]
    dist = max(float(np.linalg.norm((np.eye(3) - np.outer(a, a)) @ (x - p))) for p, a in zip(points, axes))
    return x, dist


def _fold(angle: float) -> tuple[float, float]:
    """(sign, offset) with |offset| <= pi/2: an axis pointing the other way is a sign flip."""
    if abs(angle) > math.pi / 2:
        return -1.0, math.remainder(angle + math.pi, 2 * math.pi)
    return 1.0, angle


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def joint_frames_in_trunk(robot: UrdfRobot, trunk: str, joints: tuple[str, ...], q: dict[str, float] | None = None):
    """(axes (6, 3), origins (6, 3)) of the joints in the trunk's frame at ``q`` (others 0)."""
    poses = robot.link_poses(q)
    inv = np.linalg.inv(poses[trunk])
    axes, origins = [], []
    for name in joints:
        j = robot.joints[name]
        frame = inv @ poses[j.parent] @ j.origin
        axes.append(frame[:3, :3] @ j.axis)
        origins.append(frame[:3, 3])
    return np.array(axes), np.array(origins)


def leg_map(robot: UrdfRobot, trunk: str, chain: LegChain, sole_bottom, rng_seed: int = 11) -> LegMap:
    """The leg as Table 2.1's chain, or as a D-H chain for the numerical IK (module doc).
    ``sole_bottom(robot, chain, poses_in_trunk)`` returns (lowest z of the foot's geometry in
    the trunk's frame, or None; its source). Raises :class:`NotClosedFormError` naming the
    condition that neither path meets."""
    side, names = chain.side, chain.joints
    axes, pts = joint_frames_in_trunk(robot, trunk, names)

    def fail(role: str, why: str):
        raise NotClosedFormError(f"legs.{side}.{role}", f"joint {names[JOINTS.index(role)]}: {why}; the closed form of "
                                                        "section 2.2 does not apply, nor the numerical path")

    sign, offset = np.ones(6), np.zeros(6)
    yaw = axes[0]
    if abs(abs(yaw[2]) - 1) > ANGLE_TOL_RAD:
        fail("hip_yaw", f"the axis {np.round(yaw, 6).tolist()} is not the trunk's z")
    sign[0] = math.copysign(1.0, yaw[2])
    roll = axes[1]
    if abs(roll[2]) > ANGLE_TOL_RAD:
        fail("hip_roll", "the axis is not perpendicular to hip yaw's")
    sign[1], offset[0] = _fold(math.atan2(roll[1], roll[0]))
    f1 = _rot("z", offset[0])
    b = f1.T @ axes[2]
    if abs(b[0]) > ANGLE_TOL_RAD:
        fail("hip_pitch", "the axis is not perpendicular to hip roll's")
    sign[2], offset[1] = _fold(math.atan2(b[2], b[1]))
    f2 = f1 @ _rot("x", offset[1])  # the pitch plane's axes: its y along the pitch axes
    local = (f2.T @ axes.T).T
    for k, role in ((3, "knee"), (4, "ankle_pitch")):
        if np.linalg.norm(local[k][[0, 2]]) > ANGLE_TOL_RAD:
            fail(role, "the axis is not parallel to hip pitch's")
        sign[k] = math.copysign(1.0, local[k][1])
    if abs(local[5][1]) > ANGLE_TOL_RAD:
        fail("ankle_roll", "the axis is not perpendicular to the pitch axes")
    hip_c, hip_miss = _intersection(list(pts[:3]), list(axes[:3]))
    ankle_c, ankle_miss = _intersection(list(pts[4:6]), list(axes[4:6]))
    # the hip's reference point: on the yaw axis, nearest the roll axis (the hip centre when they meet)
    hip = _nearest_on(pts[0], axes[0], pts[1], axes[1])
    knee = f2.T @ (pts[3] - hip)  # any point of the knee axis: its x, z are the axis's in the plane
    ankle_p = f2.T @ (pts[4] - hip)  # the ankle pitch axis, likewise
    thigh, shin = knee[[0, 2]], ankle_p[[0, 2]] - knee[[0, 2]]
    l3, l4 = float(np.linalg.norm(thigh)), float(np.linalg.norm(shin))
    if not (l3 > POINT_TOL_M and l4 > POINT_TOL_M):
        fail("knee", "the knee axis passes through the hip or the ankle")
    phi_thigh = math.atan2(-thigh[0], -thigh[1])
    phi_shin = math.atan2(-shin[0], -shin[1])
    sign[5], phi_foot = _fold(math.atan2(-local[5][2], local[5][0]))
    offset[2], offset[3], offset[4] = phi_thigh, phi_shin - phi_thigh, phi_foot - phi_shin
    offset[:] = [math.remainder(o, 2 * math.pi) for o in offset]
    # Table 2.1's zero pose (theta = 0): the leg hangs straight and the foot is level
    straight = {n: float(v) for n, v in zip(names, -offset * sign)}
    poses = robot.link_poses(straight)
    t_inv = np.linalg.inv(poses[trunk])
    axes0, pts0 = joint_frames_in_trunk(robot, trunk, names, straight)
    axes0 = axes0 * sign[:, None]  # Table 2.1's directions: z, x, y, y, y, x
    lateral = {role: float(pts0[k][1] - hip[1]) for k, role in ((1, "hip roll"), (5, "ankle roll"))}
    beside = {role: y for role, y in lateral.items() if abs(y) > POINT_TOL_M}
    closed = hip_miss <= POINT_TOL_M and ankle_miss <= POINT_TOL_M and not beside
    reasons = [f"the {role} axis runs {abs(y) * 1000:.3f} mm beside the hip yaw axis" for role, y in beside.items()]
    if hip_miss > POINT_TOL_M and not beside:
        reasons.insert(0, f"the hip axes miss each other by {hip_miss * 1000:.3f} mm")
    if ankle_miss > POINT_TOL_M and "ankle roll" not in beside:
        reasons.append(f"the ankle axes miss each other by {ankle_miss * 1000:.3f} mm")
    why = "; ".join(reasons)
    ankle_ref = (_intersection(list(pts0[4:6]), list(axes0[4:6]))[0] if closed
                 else _nearest_on(pts0[4], axes0[4], pts0[5], axes0[5]))
    bottom, l6_source = sole_bottom(robot, chain, {n: t_inv @ p for n, p in poses.items()})
    l6 = float(ankle_ref[2] - bottom) if bottom is not None else 0.0
    if not l6 > POINT_TOL_M:  # no geometry: the lowest link origin of the foot (a sole frame, often)
        lowest = min(robot.subtree(chain.foot), key=lambda n: (t_inv @ poses[n])[2, 3])
        l6 = float(ankle_ref[2] - (t_inv @ poses[lowest])[2, 3])
        l6_source = f"assumed: the origin of link {lowest} as the sole (no collision geometry below the ankle)"
        if not l6 > POINT_TOL_M:
            l6 = 0.125 * (l3 + l4)
            l6_source = "assumed: a quarter of the mean of l3 and l4 (the foot link has no geometry below the ankle)"
    leg = LegMap(side, names, sign, offset, l3, l4, l6, hip if not closed else hip_c, ankle_ref - hip, np.eye(4),
                 float("nan"), l6_source)
    if closed:
        return _with_foot_frame(robot, trunk, chain, replace(leg, dh=table_rows(l3, l4, l6)), rng_seed)
    # the numerical path: the D-H chain of the lines at the straight pose, frame 0 at the hip's point
    from .dh_extract import dh_rows

    end = np.eye(4)
    end[:3, 3] = [ankle_ref[0] - hip[0], ankle_ref[1] - hip[1], ankle_ref[2] - l6 - hip[2]]  # the sole, under the ankle
    lines = pts0 - hip
    lines[0] = 0.0  # frame 0's origin: the hip's point, on the yaw axis
    rows, foot_rotation = dh_rows(lines, axes0, np.array([1.0, 0.0, 0.0]), end)
    leg = replace(leg, kinematics="numerical", why=why, dh=rows, foot_rotation=foot_rotation)
    return _with_foot_frame(robot, trunk, chain, leg, rng_seed)


def _nearest_on(p: np.ndarray, a: np.ndarray, q: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The point of line (p, a) nearest line (q, b) (p itself when they are parallel)."""
    w, c = p - q, float(a @ b)
    den = 1.0 - c * c
    if den < 1e-12:
        return np.asarray(p, dtype=float)
    s = (c * float(b @ w) - float(a @ w)) / den
    return p + s * a


def table_rows(l3: float, l4: float, l6: float) -> np.ndarray:
    """(6, 4) Table 2.1's D-H rows with its link lengths."""
    rows = TABLE_2_1_ROWS.copy()
    rows[[2, 3, 5], 2] = (l3, l4, l6)
    return rows


def dh_fk(leg: LegMap, theta: np.ndarray) -> np.ndarray:
    """(N, 4, 4) the leg's foot frame in frame 0 (Eq. 2.1-2.9 with its rows)."""
    from .leg_fk import foot_pose_of_rows

    return foot_pose_of_rows(leg.dh, leg.foot_rotation, theta)


def urdf_foot_in_frame0(robot: UrdfRobot, trunk: str, leg: LegMap, foot: str, q_urdf: np.ndarray) -> np.ndarray:
    """(N, 4, 4) the foot link in frame 0 (the hip centre, trunk axes) at (N, 6) leg angles."""
    out = []
    for q in np.atleast_2d(q_urdf):
        poses = robot.link_poses(dict(zip(leg.joints, map(float, q))))
        pose = np.linalg.inv(poses[trunk]) @ poses[foot]
        pose[:3, 3] -= leg.hip_centre_m
        out.append(pose)
    return np.array(out)


def _with_foot_frame(robot: UrdfRobot, trunk: str, chain: LegChain, leg: LegMap, seed: int) -> LegMap:
    zero = np.zeros(6)
    table0 = dh_fk(leg, leg.table_angles(zero))[0]
    foot0 = urdf_foot_in_frame0(robot, trunk, leg, chain.foot, zero)[0]
    x = np.linalg.inv(table0) @ foot0
    q = np.random.default_rng(seed).uniform(-1.2, 1.2, size=(24, 6))
    mapped = dh_fk(leg, leg.table_angles(q)) @ x
    err = float(np.abs(mapped - urdf_foot_in_frame0(robot, trunk, leg, chain.foot, q)).max())
    if not err < MAP_CHECK_TOL:
        what = "Table 2.1's chain" if leg.kinematics == "closed_form" else "the D-H chain"
        raise NotClosedFormError(f"legs.{leg.side}", f"{what} mapped onto the file's differs by {err:.3g} "
                                                     "(m or rad) at random angles")
    return replace(leg, foot_in_table_foot=x, map_error=err)


__all__ = ["LegChain", "LegMap", "NotClosedFormError", "find_legs", "leg_map", "table_rows", "dh_fk",
           "urdf_foot_in_frame0", "joint_frames_in_trunk", "MAP_CHECK_TOL"]
