"""A robot profile from a URDF: ``gaitdeck profile import ROBOT.urdf``.

The legs are found and mapped onto Table 2.1 by :mod:`.urdf_legs`; this module takes the rest
from the file and writes the profile document (today's format, :mod:`.profile_file`):

* l3, l4, l6 and the hip spacing from the legs' geometry; the joint limits in Table 2.1's
  angles (the two legs' intersected where they differ); effort and velocity limits as each
  joint's servo (stall torque, no-load speed);
* every link's mass, COM and inertia: the links each leg joint carries (with the links fixed
  to them) merged into one body on that joint, in frame 0 at the straight-leg pose (the right
  leg's; the left carries their mirror images); every other link (trunk, arms, head) a rigid
  upper-body part at a stance you choose (``stance_deg``; the joints outside the legs at 0
  otherwise), in the pelvis frame (the trunk link's axes, its origin midway between the hip
  centres);
* the sole from the foot's collision geometry (boxes, cylinders, spheres, and meshes' bounds
  when the mesh files are there).

Every number carries its source ("from ROBOT.urdf link X"). What the file lacks (the servo's
electrical model, the bus map, a sole without geometry) is marked "assumed" and listed in
``imported.assumed``; doubtful values (inertias with a unit slip, legs that do not quite
mirror) are kept and listed in ``imported.warnings``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .profile_file import JOINTS, LEGS
from .urdf_file import UrdfError, UrdfRobot, parse_urdf
from .urdf_geometry import check_link_inertials, foot_points
from .urdf_legs import LegChain, LegMap, find_legs, leg_map

#: the legs mirror each other when their lengths agree to this [m] and their masses to MASS_MIRROR_REL
MIRROR_TOL_M = 1e-4
MASS_MIRROR_REL = 0.01
#: the assumed servo electrical model where the URDF gives only effort and velocity
ASSUMED_SUPPLY_V = 12.0
ASSUMED_TORQUE_CONSTANT = 1.0  # [N m / A] at the joint
ASSUMED_STANDBY_A = 0.05
ASSUMED_RESOLUTION_DEG = 0.088  # a 4096-tick encoder


@dataclass(frozen=True)
class ImportResult:
    """The profile ``document`` (a dict ready for ``profile_from_dict`` or YAML), the legs'
    maps, and what was assumed or warned about."""

    document: dict
    trunk: str
    chains: dict[str, LegChain]
    maps: dict[str, LegMap]
    assumed: tuple[str, ...]
    warnings: tuple[str, ...]


def _src(value, source: str) -> dict:
    return {"value": value, "source": source}


def _parallel_axis(d: np.ndarray) -> np.ndarray:
    return float(d @ d) * np.eye(3) - np.outer(d, d)


def _merge(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """(mass, COM, inertia about it) of rigid parts (mass, COM, inertia about their COM, one frame)."""
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = sum(i + m * _parallel_axis(c - com) for m, c, i in parts)
    return mass, com, inertia


def _inertia_values(inertia: np.ndarray) -> list[float]:
    """The profile's 6-value form, rounded to 1e-12 kg m^2 (products that are round-off: 0)."""
    v = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    return [float(round(x, 12)) + 0.0 for x in v]


def _link_parts(robot: UrdfRobot, links: list[str], poses: dict[str, np.ndarray], origin: np.ndarray):
    parts, names = [], []
    for name in links:
        ine = robot.links[name].inertial
        if ine is None or ine.mass_kg <= 0:
            continue
        frame = poses[name] @ ine.origin
        rot = frame[:3, :3]
        parts.append((ine.mass_kg, frame[:3, 3] - origin, rot @ ine.inertia_kg_m2 @ rot.T))
        names.append(name)
    return parts, names


def _leg_links(robot: UrdfRobot, chain: LegChain) -> list[list[str]]:
    """For each of the six joints, the links it carries up to the next moving joint."""
    out = []
    for k, name in enumerate(chain.joints):
        below = set(robot.subtree(robot.joints[name].child))
        if k < 5:
            below -= set(robot.subtree(robot.joints[chain.joints[k + 1]].child))
        out.append(sorted(below))
    return out


def _limits(robot: UrdfRobot, chain: LegChain, leg: LegMap) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.zeros(6), np.zeros(6)
    for k, name in enumerate(chain.joints):
        j = robot.joints[name]
        if j.type == "continuous" or j.limit is None or j.limit.lower is None or j.limit.upper is None:
            raise UrdfError(f"joint {name}.limit", "a leg joint needs lower and upper limits (the analysis checks "
                                                   "every sample against them)")
        if not j.limit.lower < j.limit.upper:
            raise UrdfError(f"joint {name}.limit", f"lower {j.limit.lower:g} is not below upper {j.limit.upper:g}")
        a, b = sorted((leg.sign[k] * j.limit.lower + leg.offset_rad[k], leg.sign[k] * j.limit.upper + leg.offset_rad[k]))
        lo[k], hi[k] = a, b
    return lo, hi


def _drive(robot: UrdfRobot, name: str) -> tuple[float, float]:
    lim = robot.joints[name].limit
    for key in ("effort", "velocity"):
        v = getattr(lim, key) if lim is not None else None
        if v is None or not v > 0:
            raise UrdfError(f"joint {name}.limit.{key}", "missing or not > 0: the torque and speed checks need it")
    return float(lim.effort), float(lim.velocity)


@dataclass(frozen=True)
class ServoChoice:
    """The Dynamixel servo every leg joint has (``--servo``): its name, its profile entry
    (``actuators.models`` form, from its e-manual) and its bus protocol."""

    name: str
    entry: dict
    protocol: int


def import_urdf(text: str | bytes, file_name: str = "robot.urdf", base_dir: str | Path | None = None,
                mapping: dict | None = None, stance_deg: dict[str, float] | None = None,
                servo: ServoChoice | None = None) -> ImportResult:
    """The profile of the URDF ``text`` (module doc). ``base_dir``: where mesh paths are
    resolved; ``mapping``: {"right": {role: joint}, "left": ...} instead of the guess;
    ``stance_deg``: angles of joints outside the legs; ``servo``: the servo on every joint
    (its datasheet replaces the URDF's effort and velocity, and an assumed servo map is
    written). Raises :class:`UrdfError`."""
    robot = parse_urdf(text, file_name)
    base = Path(base_dir) if base_dir is not None else None
    warnings: list[str] = []
    assumed: list[str] = []
    check_link_inertials(robot, file_name, warnings)
    trunk, chains = find_legs(robot, mapping)
    leg_joints = {j for c in chains.values() for j in c.joints}
    stance = {}
    for name, deg in (stance_deg or {}).items():
        if name not in robot.joints or not robot.joints[name].moving:
            raise UrdfError(f"stance.{name}", "no moving joint of that name")
        if name in leg_joints:
            raise UrdfError(f"stance.{name}", "is a leg joint (the gait moves it)")
        stance[name] = float(deg)
    stance_q = {n: math.radians(d) if robot.joints[n].type != "prismatic" else d for n, d in stance.items()}
    notes: dict[str, list[str]] = {side: [] for side in LEGS}

    def sole_bottom(robot_, chain, poses):
        pts = foot_points(robot_, chain, poses, base, notes[chain.side])
        if not pts.size:
            return None, ""
        return float(pts[:, 2].min()), f"from {file_name}: the bottom of link {chain.foot}'s collision geometry"

    maps = {side: leg_map(robot, trunk, chains[side], sole_bottom) for side in LEGS}
    right, left = maps["right"], maps["left"]
    if right.kinematics != left.kinematics or not _mirror_chains(right, left):
        raise UrdfError("legs", f"the legs do not mirror: the right leg's chain is {right.kinematics}"
                                f"{' (' + right.why + ')' if right.why else ''}, the left's {left.kinematics}"
                                f"{' (' + left.why + ')' if left.why else ''}")
    for key in ("l3", "l4", "l6"):
        a, b = getattr(right, key), getattr(left, key)
        if abs(a - b) > MIRROR_TOL_M:
            raise UrdfError(f"legs.{key}", f"the legs do not mirror: {a:.4f} m on the right, {b:.4f} m on the left")
    hr, hl = right.hip_centre_m, left.hip_centre_m
    if abs(hr[0] - hl[0]) > MIRROR_TOL_M or abs(hr[2] - hl[2]) > MIRROR_TOL_M or not hl[1] > hr[1]:
        raise UrdfError("legs", f"the hip centres do not mirror: right at {np.round(hr, 4).tolist()}, left at "
                                f"{np.round(hl, 4).tolist()} (trunk link {trunk}'s frame)")
    pelvis_origin = (hr + hl) / 2
    hip_spacing = float(hl[1] - hr[1])

    # the straight-leg pose in the file's angles, the stance elsewhere
    q = dict(stance_q)
    for side in LEGS:
        q.update({n: float(v) for n, v in zip(maps[side].joints, maps[side].urdf_angles(np.zeros(6)))})
    poses = robot.link_poses(q)
    t_inv = np.linalg.inv(poses[trunk])
    poses = {n: t_inv @ p for n, p in poses.items()}

    # legs: the right leg's bodies, each in frame 0 (its hip centre, trunk axes)
    bodies = {}
    right_parts = [_link_parts(robot, links, poses, hr) for links in _leg_links(robot, chains["right"])]
    for k, (parts, names) in enumerate(right_parts):
        if parts:
            m, c, inertia = _merge(parts)
            key = names[0] if names[0] not in bodies else f"{names[0]}_{JOINTS[k]}"
            bodies[key] = {"joint": JOINTS[k], "mass": _src(float(m), f"from {file_name} link(s) {', '.join(names)}"),
                           "inertia": _src(_inertia_values(inertia), f"from {file_name} link(s) {', '.join(names)}, "
                                                                      "about their COM in frame 0 axes"),
                           "com": _src([float(x) for x in c], f"from {file_name}: in frame 0 at the straight-leg pose")}
    if not bodies:
        raise UrdfError("legs.right", "no link of the leg has a mass")
    left_parts = [_link_parts(robot, links, poses, hl)[0] for links in _leg_links(robot, chains["left"])]
    for k, ((rp, _), lp) in enumerate(zip(right_parts, left_parts)):
        mr, ml = sum(p[0] for p in rp), sum(p[0] for p in lp)
        if abs(mr - ml) > MASS_MIRROR_REL * max(mr, ml, 1e-9):
            warnings.append(f"legs.{JOINTS[k]}: the right leg's links weigh {mr:.4g} kg, the left's {ml:.4g} kg; "
                            "the profile carries the right leg's on both (mirrored)")
        elif rp and lp:
            cr, cl = _merge(rp)[1], _merge(lp)[1]
            if np.abs(cr * [1, -1, 1] - cl).max() > 1e-3:
                warnings.append(f"legs.{JOINTS[k]}: the left leg's COM is not the right's mirror image (by "
                                f"{np.abs(cr * [1, -1, 1] - cl).max() * 1000:.1f} mm); the right leg's is used")

    # the rest of the robot: rigid on the trunk at the stance
    leg_links = {n for side in LEGS for n in robot.subtree(robot.joints[chains[side].joints[0]].child)}
    others = [trunk] + sorted(n for n in robot.links if n not in leg_links and n != trunk)
    upper = {}
    for name in others:
        parts, _ = _link_parts(robot, [name], poses, pelvis_origin)
        if not parts:
            continue
        m, c, inertia = parts[0]
        where = f"from {file_name} link {name}"
        upper[name] = {"mass": _src(float(m), where),
                       "inertia": _src(_inertia_values(inertia), f"{where}, about its COM in the trunk's axes"),
                       "com": _src([float(x) for x in c], f"{where}, in the pelvis frame at the stance")}
    if not upper:
        raise UrdfError("links", f"no mass above the legs (the trunk {trunk}, arms, head)")

    # the sole, at the straight-leg pose in the right foot frame
    foot_origin = hr + np.array([right.ankle_centre_m[0], right.ankle_centre_m[1], right.ankle_centre_m[2] - right.l6])
    side_notes = notes["right"]
    pts = foot_points(robot, chains["right"], poses, base, side_notes)
    sole_src = f"from {file_name}: link {chains['right'].foot}'s collision geometry"
    if pts.size:
        local = pts - foot_origin
        (x0, y0, _), (x1, y1, z1) = local.min(axis=0), local.max(axis=0)
        length, width, height = float(x1 - x0), float(y1 - y0), float(min(z1, right.l6))
        cx, cy = float((x0 + x1) / 2), float((y0 + y1) / 2)  # the right sole's; the left is its mirror image
        if height <= 0:
            height = 0.2 * length
        sole = {"length": _src(length, sole_src), "width": _src(width, sole_src),
                "center_offset": _src([cx, cy], sole_src), "height": _src(height, sole_src)}
    else:
        leg_length = right.l3 + right.l4 + right.l6
        why = "; ".join(side_notes) or "no collision geometry on the foot"
        text_ = f"assumed: {why}; proportions of CHARLI-2's sole scaled to the leg length"
        sole = {"length": _src(0.36 * leg_length, text_), "width": _src(0.21 * leg_length, text_),
                "center_offset": _src([0.0, 0.0], text_), "height": _src(0.09 * leg_length, text_)}
        assumed.append(f"sole: {why}")
    warnings.extend(n for n in side_notes if n not in warnings and pts.size)

    # joint limits in Table 2.1's angles: both legs' intersected
    lo_r, hi_r = _limits(robot, chains["right"], right)
    lo_l, hi_l = _limits(robot, chains["left"], left)
    joints = {}
    for k, role in enumerate(JOINTS):
        lo, hi = max(lo_r[k], lo_l[k]), min(hi_r[k], hi_l[k])
        if abs(lo_r[k] - lo_l[k]) > 1e-6 or abs(hi_r[k] - hi_l[k]) > 1e-6:
            warnings.append(f"joints.{role}: the legs' limits differ ({math.degrees(lo_r[k]):.1f}..."
                            f"{math.degrees(hi_r[k]):.1f} deg right, {math.degrees(lo_l[k]):.1f}..."
                            f"{math.degrees(hi_l[k]):.1f} left, in Table 2.1's angles); both get their overlap")
        if not lo < hi:
            raise UrdfError(f"joints.{role}", "the two legs' limits do not overlap")
        # to 1e-6 deg: a file's printed digits leave noise (a knee stop at -2e-14 deg would open
        # the negative-knee branches to the IK)
        joints[role] = {"min_deg": round(math.degrees(lo), 6) + 0.0, "max_deg": round(math.degrees(hi), 6) + 0.0,
                        "source": f"from {file_name} joints {chains['right'].joints[k]}, {chains['left'].joints[k]} "
                                  "limits, in Table 2.1's angles"}

    # a servo per joint from its effort and velocity limits
    models, drives = {}, {}
    for k, role in enumerate(JOINTS):
        name = chains["right"].joints[k]
        effort, velocity = _drive(robot, name)
        span = math.degrees(max(hi_r[k] - lo_r[k], hi_l[k] - lo_l[k]))
        models[f"urdf_{role}"] = {
            "stall_torque": _src(effort, f"from {file_name} joint {name} limit effort"),
            "stall_current": _src(effort / ASSUMED_TORQUE_CONSTANT,
                                  f"assumed: {ASSUMED_TORQUE_CONSTANT:g} N m/A (the URDF has no electrical model)"),
            "rated_voltage": _src(ASSUMED_SUPPLY_V, "assumed: the supply voltage (the URDF has none)"),
            "no_load_speed_rpm": _src(velocity * 60 / (2 * math.pi), f"from {file_name} joint {name} limit velocity"),
            "standby_current": _src(ASSUMED_STANDBY_A, "assumed: a Dynamixel's standby current"),
            "range_deg": _src(max(360.0, span), "assumed: the joint's travel fits the servo's"),
            "resolution_deg": _src(ASSUMED_RESOLUTION_DEG, "assumed: a 4096-tick encoder"),
        }
        drives[role] = {"model": f"urdf_{role}", "servos": 1, "gear_ratio": 1,
                        "source": "assumed: one servo, direct drive (the URDF gives the joint's limits only)"}
    supply = ASSUMED_SUPPLY_V
    servo_map = None
    if servo is None:
        assumed.append("servos: stall current, rated voltage, standby current, range and resolution (the URDF gives "
                       "effort and velocity only)")
        assumed.append("servo_map: none (the bridge's Dynamixel backend needs one: IDs, directions, offsets; "
                       "--servo MODEL writes an assumed one)")
    else:
        stall = float(servo.entry["stall_torque"]["value"])
        for k, role in enumerate(JOINTS):
            effort = _drive(robot, chains["right"].joints[k])[0]
            if abs(effort - stall) > 0.25 * stall:
                warnings.append(f"actuators.{role}: the URDF's effort limit {effort:g} N m is not the {servo.name}'s "
                                f"stall torque {stall:g} N m (geared or paired servos? set servos and gear_ratio)")
        models = {servo.name: servo.entry}
        drives = {role: {"model": servo.name, "servos": 1, "gear_ratio": 1,
                         "source": f"assumed: one {servo.name} per joint, direct drive (--servo)"} for role in JOINTS}
        supply = float(servo.entry["rated_voltage"]["value"])
        servo_map = _servo_map(maps, servo)
        assumed.append("servo_map: IDs 1-6 right, 11-16 left, each servo's angle the URDF joint's (directions and "
                       "offsets from the file); check every joint with gaitdeck calibrate before walking")

    doc = {
        "schema_version": 1,
        "name": robot.name,
        "description": f"Imported from {file_name} by gaitdeck profile import.",
        "dh": _dh_section(right, file_name, left),
        "links": {"l3": _src(right.l3, f"from {file_name}: hip centre to the knee axis ({chains['right'].joints[3]})"),
                  "l4": _src(right.l4, f"from {file_name}: knee axis to the ankle centre"),
                  "l6": _src(right.l6, right.l6_source or f"from {file_name}: ankle centre to the sole")},
        "hip_spacing": _src(hip_spacing, f"from {file_name}: between the hip centres"),
        "sole": sole,
        "joints": joints,
        "bodies": bodies,
        "upper_body": upper,
        "actuators": {"supply_voltage": _src(supply, "assumed: the URDF has no supply voltage"
                                             + (f"; the {servo.name}'s rated voltage" if servo else "")),
                      "models": models, "joints": drives},
        "imported": {
            "file": file_name, "robot": robot.name, "trunk_link": trunk,
            "legs": {side: _imported_leg(chains[side], maps[side]) for side in LEGS},
            "stance_deg": stance, "kinematics": right.kinematics,
            "kinematics_reason": _reason(right, left),
            "assumed": assumed, "warnings": warnings,
        },
    }
    if servo_map is not None:
        doc["servo_map"] = servo_map
    if right.l6_source.startswith("assumed"):
        assumed.append(f"l6: {right.l6_source}")
    return ImportResult(doc, trunk, chains, maps, tuple(assumed), tuple(warnings))


def _servo_map(maps: dict[str, LegMap], servo: ServoChoice) -> dict:
    """One servo per joint whose angle from its centre is the URDF joint's: with the Table 2.1
    angle theta = s q + c, the servo angle is s theta - s c (direction s, offset -s c)."""
    legs = {}
    for side, first in (("right", 1), ("left", 11)):
        leg = maps[side]
        legs[side] = {role: [{"id": first + k, "direction": int(leg.sign[k]),
                              "offset_deg": float(round(-leg.sign[k] * math.degrees(leg.offset_rad[k]), 6)) + 0.0}]
                      for k, role in enumerate(JOINTS)}
    return {"source": "assumed: gaitdeck profile import --servo; IDs 1-6 right, 11-16 left; directions and offsets "
                      "from the URDF's joint axes and zero pose",
            "bus": {"protocol": servo.protocol, "baud": 1_000_000,
                    "source": "assumed: 1 Mbps (the factory rate of most current Dynamixels is 57 600: set it)"},
            "legs": legs}


#: a mirrored leg at Table 2.1's angles: yaw and both rolls turn the other way
MIRROR_ANGLES = np.array([-1.0, -1.0, 1.0, 1.0, 1.0, -1.0])


def _mirror_chains(right: LegMap, left: LegMap, seed: int = 5) -> bool:
    """True when the left chain is the right one's mirror image: FK_left(theta) = M FK_right(theta') M
    with theta' the mirrored angles (Table 2.1's one convention for both legs)."""
    from .urdf_legs import dh_fk

    theta = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(16, 6))
    m = np.diag([1.0, -1.0, 1.0, 1.0])
    return bool(np.abs(dh_fk(left, theta) - m @ dh_fk(right, theta * MIRROR_ANGLES) @ m).max() < 1e-9)


def _dh_section(leg: LegMap, file_name: str, left: LegMap | None = None) -> dict:
    if leg.kinematics == "closed_form":
        return {"source": f"Table 2.1's chain, mapped from {file_name}'s legs (signs and offsets in imported.legs)",
                "rows": [{"theta_offset_deg": 90, "alpha_deg": 90, "a": 0, "d": 0},
                         {"theta_offset_deg": -90, "alpha_deg": -90, "a": 0, "d": 0},
                         {"theta_offset_deg": 0, "alpha_deg": 0, "a": "l3", "d": 0},
                         {"theta_offset_deg": 0, "alpha_deg": 0, "a": "l4", "d": 0},
                         {"theta_offset_deg": 0, "alpha_deg": 90, "a": 0, "d": 0},
                         {"theta_offset_deg": 0, "alpha_deg": 0, "a": "l6", "d": 0}],
                "foot_rotation": [[0, 0, -1], [0, 1, 0], [1, 0, 0]]}
    def rows(m: LegMap):
        return [{"theta_offset_deg": float(np.degrees(t)), "alpha_deg": float(np.degrees(al)), "a": float(a),
                 "d": float(d)} for t, al, a, d in m.dh]

    out = {"source": f"from {file_name}: the legs' joint axes at the straight pose as D-H rows (Eq. 2.1), frame 0 "
                     "on the hip yaw axis, the foot frame on the sole under the ankle",
           "solver": "numerical", "rows": rows(leg),
           "foot_rotation": [[float(x) for x in row] for row in leg.foot_rotation]}
    if left is not None and np.abs(left.dh - leg.dh).max() > 1e-9:  # a lateral offset: mirrored, not equal
        out["left_rows"] = rows(left)
        out["left_foot_rotation"] = [[float(x) for x in row] for row in left.foot_rotation]
    return out


def _reason(right: LegMap, left: LegMap) -> str:
    err = max(right.map_error, left.map_error)
    if right.kinematics == "closed_form":
        return ("each leg meets section 2.2's conditions (hip axes meet, pitch axes parallel, ankle axes meet, the "
                f"leg in one pitch plane); Table 2.1 with these signs and offsets reproduces the file's FK to {err:.1e}")
    return (f"{right.why}: the closed form of section 2.2 does not apply; the D-H chain of the file's axes "
            f"reproduces its FK to {err:.1e}, solved by Newton's method (kinematics/leg_ik_numerical.py)")


def _rpy(rot: np.ndarray) -> list[float]:
    """URDF rpy of a rotation (R = Rz Ry Rx)."""
    pitch = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    if abs(rot[2, 0]) < 1 - 1e-12:
        roll, yaw = math.atan2(rot[2, 1], rot[2, 2]), math.atan2(rot[1, 0], rot[0, 0])
    else:  # gimbal lock: all of the rotation about z
        roll, yaw = 0.0, math.atan2(-rot[0, 1], rot[1, 1])
    return [roll, pitch, yaw]


def _imported_leg(chain: LegChain, leg: LegMap) -> dict:
    out = {role: {"joint": name, "sign": int(leg.sign[k]), "offset_deg": math.degrees(leg.offset_rad[k])}
           for k, (role, name) in enumerate(zip(JOINTS, chain.joints))}
    out.update(foot_link=chain.foot, foot_xyz=[float(x) for x in leg.foot_in_table_foot[:3, 3]],
               foot_rpy=_rpy(leg.foot_in_table_foot[:3, :3]), hip_centre=[float(x) for x in leg.hip_centre_m])
    return out


def profile_yaml(result: ImportResult) -> str:
    """The profile document as YAML, with a header saying where it came from and what to check."""
    import yaml

    rec = result.document["imported"]
    lines = [f"# Robot profile imported from {rec['file']} by gaitdeck profile import.",
             "# Every number says where it comes from; 'assumed' ones are not in the URDF: replace them with the",
             "# robot's real values (the servo model, the servo map, a sole without collision geometry).",
             f"# Kinematics: {rec['kinematics']} ({rec['kinematics_reason']}).",
             "# Legs found (Table 2.1 role: URDF joint):"]
    for side in LEGS:
        lines.append(f"#   {side}: " + ", ".join(f"{role} {rec['legs'][side][role]['joint']}" for role in JOINTS))
    for key, title in (("assumed", "Assumed"), ("warnings", "Warnings")):
        if rec[key]:
            lines.append(f"# {title}:")
            lines.extend(f"#   - {item}" for item in rec[key])
    return "\n".join(lines) + "\n" + yaml.safe_dump(result.document, sort_keys=False, width=120, allow_unicode=True)


def import_urdf_file(path: str | Path, mapping: dict | None = None, stance_deg: dict[str, float] | None = None,
                     xacro_args: dict[str, str] | None = None, servo: ServoChoice | None = None) -> ImportResult:
    """:func:`import_urdf` of a file (meshes resolved next to it); a ``.xacro`` is expanded
    first (:mod:`.xacro_expand`, with ``xacro_args``)."""
    from .xacro_expand import expand_xacro, is_xacro

    p = Path(path)
    if is_xacro(p):
        return import_urdf(expand_xacro(p, xacro_args), p.name, p.parent, mapping, stance_deg, servo)
    try:
        size = p.stat().st_size
        from .urdf_file import MAX_BYTES

        if size > MAX_BYTES:
            raise UrdfError("", f"{p.name} is larger than {MAX_BYTES // (1024 * 1024)} MB")
        text = p.read_bytes()
    except OSError as e:
        raise UrdfError("", f"cannot read {p}: {e.strerror or e}") from None
    return import_urdf(text, p.name, p.parent, mapping, stance_deg, servo)


__all__ = ["ImportResult", "ServoChoice", "import_urdf", "import_urdf_file", "profile_yaml"]
