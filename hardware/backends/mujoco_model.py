"""The MuJoCo model of the robot, built in code (``mujoco.MjSpec``) from the robot profile.

Same kinematic tree as the URDF / pinocchio model (``kinematics/robot_model.py``): a
free-floating pelvis carrying the upper body, and two 6-joint legs whose joint ``i`` sits at
the D-H frame origin o_{i-1} of Table 2.1 and turns about z_{i-1} (axes z, x, y, y, y, x),
every link frame parallel to the pelvis at zero angles. So the Table 2.1 angles are the
MuJoCo joint angles unchanged (field notes: same foot pose as Eq. 2.9 to 4e-16).

Masses and inertias are the profile's (Tables 5.1, 5.2), with one change MuJoCo forces:
every moving body needs mass, and the profile's hip yaw, hip roll and ankle pitch links have
none (Fig. 3.1's three concentrated masses ride on the thigh, shin and foot). Each of those
links gets :attr:`ModelOptions.link_mass_kg` (a small sphere at its joint origin) *taken from
the next massive link whose joints all pass through that origin* (thigh for the hip links,
foot for the ankle pitch link). The donor's COM and inertia are shifted so the pair has the
same mass, COM and inertia about the joint origin as the donor alone; since the joint axes
meet at that point, the robot's total mass and COM are the profile's at every pose (a test
checks them against pinocchio).

Drives (section 6.2: dual EX-106+ through 1:3 gears on hip roll, hip pitch and knee, one
servo directly on the others). A Dynamixel servo is a DC motor under proportional PWM
control, so its torque is ``tau = clamp(k_p e, +/- tau_stall) - (tau_stall / w_no_load) w``:

- a MuJoCo *position* actuator per joint: ``kp`` = the servo's proportional stiffness (full
  torque at ``compliance_slope_ticks`` x resolution of error, the EX-106+'s compliance slope,
  control table addresses 28-29) seen through the gear and the servos in parallel,
  ``k_joint = n r^2 k_servo``; force limited to the joint's stall torque
  (``profile.max_joint_torque_nm``);
- joint damping ``tau_stall / w_no_load`` at the joint: the motor's back-EMF, which makes the
  torque-speed line of ``kinematics/actuators.py`` (zero torque at the no-load speed);
- joint armature ``n r^2 J_servo``: the rotor inertia reflected through the servo's own gear
  train and the 1:r gear (:attr:`ModelOptions.servo_reflected_inertia_kg_m2`, assumed);
- joint range = the profile's limits.

Contact: a floor plane and one box per foot, the profile's sole rectangle (length, width,
centre offset) with the sole on the foot frame (the foot frame is at the sole, Eq. 2.9) and
``foot_height_m`` tall. Only the feet collide (with the floor and each other); the other links
carry visual geoms only. Sensors: an IMU site on the torso (gyro, accelerometer; axes x
forward, y left, z up) and a touch sensor on each sole (the foot's normal force); and for a
rollout with no Python per step (``hardware/physics_rollout.py``), per sole the net
foot-floor contact force and torque (MuJoCo's contact sensor, ``reduce="netforce"``; the
sole's centre of pressure follows from them: ``physics.sole_loads``), each foot frame's position and yaw
axis, the whole robot's COM (the pelvis subtree) and each actuator's torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ...kinematics.actuators import joint_stiffness_nm_per_rad
from ...kinematics.leg_fk import zero_pose_frames
from ...kinematics.profile import JOINTS, LEGS, RobotProfile
# the URDF / pinocchio model's names, so both trees name their bodies, joints and the foot
# frame of Eq. 2.9 alike
from ...kinematics.robot_model import PELVIS, joint_name, link_name
from ...kinematics.robot_model import foot_frame_name as foot_site_name

IMU_SITE = "imu"
FLOOR = "floor"
GYRO = "imu_gyro"
ACCEL = "imu_accel"


def foot_geom_name(leg: str) -> str:
    return f"{leg}_sole"


def touch_sensor_name(leg: str) -> str:
    return f"{leg}_foot_touch"


def contact_sensor_name(leg: str) -> str:
    return f"{leg}_sole_contact"


def foot_position_sensor_name(leg: str) -> str:
    return f"{leg}_foot_position"


def foot_axis_sensor_name(leg: str) -> str:
    return f"{leg}_foot_xaxis"


COM = "robot_com"
#: the contact sensor's fields (mjtConDataField bits): found, force, torque, pos = 1 + 3 + 3 + 3 values
_CONTACT_DATA = (1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)) \
    | (1 << int(mujoco.mjtConDataField.mjCONDATA_FORCE)) | (1 << int(mujoco.mjtConDataField.mjCONDATA_TORQUE)) \
    | (1 << int(mujoco.mjtConDataField.mjCONDATA_POS))
_NETFORCE = 3  # the contact sensor's reduce="netforce": one net force at the force-weighted centroid


@dataclass(frozen=True)
class ModelOptions:
    """Physics choices that are not in the profile (each an assumption, said why).

    timestep_s: integrator step [s]; implicitfast integrates the joint damping implicitly, so
        the stiff dual-servo joints (9.4 kN m/rad) are stable at 2 ms.
    floor_friction: sliding friction coefficient foot-floor (rubber sole on a hard floor ~1).
    contact_timeconst_s, contact_dampratio: MuJoCo's contact softness (solref): 20 ms,
        critically damped, a rubber sole a few mm soft under the robot's weight.
    compliance_slope_ticks: position error (servo ticks of 0.06 deg) over which an EX-106+
        goes from 0 to full torque (control table addresses 28-29; the register takes 2, 4,
        ..., 128). 16, one step stiffer than the factory 32, is what a walking robot's bridge
        should set: at 32 the single-servo ankle rolls (260 N m/rad) let the body ring after
        every step and forward_walk falls in 3 of 8 open-loop runs (docs/physics.md).
    servo_reflected_inertia_kg_m2: rotor inertia seen at one servo's horn (~1e-7 kg m^2
        coreless rotor x the EX-106+'s 184:1 gear train squared ~ 3.4e-3 kg m^2; assumed).
    servo_friction_nm: Coulomb friction of one servo's gear train at its horn [N m]
        (assumed ~3 % of stall); seen at the joint as n r times that.
    link_mass_kg: mass given to each massless leg link, taken from its donor (see module doc).
    """

    timestep_s: float = 0.002
    floor_friction: float = 1.0
    contact_timeconst_s: float = 0.02
    contact_dampratio: float = 1.0
    compliance_slope_ticks: float = 16.0
    servo_reflected_inertia_kg_m2: float = 3.4e-3
    servo_friction_nm: float = 0.3
    link_mass_kg: float = 0.02


@dataclass(frozen=True)
class ServoJointModel:
    """(6,) per-joint drive parameters at the joint, JOINTS order (see module doc)."""

    kp_nm_per_rad: np.ndarray
    force_limit_nm: np.ndarray
    damping_nm_s_per_rad: np.ndarray
    armature_kg_m2: np.ndarray
    friction_nm: np.ndarray


def servo_joint_model(profile: RobotProfile, options: ModelOptions) -> ServoJointModel:
    """The drive of each joint seen at the joint: n servos in parallel through 1:r gears."""
    n = np.array([a.servos for a in profile.actuators], dtype=float)
    r = np.array([a.gear_ratio for a in profile.actuators])
    return ServoJointModel(
        kp_nm_per_rad=joint_stiffness_nm_per_rad(profile, options.compliance_slope_ticks),
        force_limit_nm=profile.max_joint_torque_nm.copy(),
        damping_nm_s_per_rad=profile.max_joint_torque_nm / profile.max_joint_speed_rad_s,  # back-EMF
        armature_kg_m2=n * r**2 * options.servo_reflected_inertia_kg_m2,
        friction_nm=n * r * options.servo_friction_nm,
    )


def _parallel_axis(d: np.ndarray) -> np.ndarray:
    """P(d) = |d|^2 I - d d^T: inertia of a unit point mass at offset d."""
    return float(d @ d) * np.eye(3) - np.outer(d, d)


@dataclass(frozen=True)
class LinkInertial:
    mass_kg: float
    com_in_frame0: np.ndarray  # (3,) at zero pose, in the leg's hip frame 0 [m]
    inertia_kg_m2: np.ndarray  # (3, 3) about the COM, link axes (parallel to frame 0 at zero pose)


def leg_link_inertials(profile: RobotProfile, options: ModelOptions, leg: str = "right") -> list[LinkInertial]:
    """(6,) inertial of each link of ``leg`` (JOINTS order), the massless ones given a small mass.

    A massless link i gets a sphere of ``link_mass_kg`` at its joint origin o_i. The donor is
    the next link j > i that has a body such that every joint i+1..j passes through o_i: then
    o_i is fixed in link j's frame, and moving mass m_s from j's COM c to o_i while moving j's
    COM to c' = (m c - m_s o_i) / (m - m_s) and removing m m_s / (m - m_s) P(c - o_i) + I_s
    from its inertia keeps mass, first and second moments of the pair unchanged at every pose.
    """
    zero = zero_pose_frames(profile, leg)
    origins = zero[:6, :3, 3]  # o_{i-1}: where joint i sits, frame 0 at zero pose
    bodies = {b.joint_index: b for b in profile.leg_bodies_of(leg)}
    out: list[LinkInertial | None] = [None] * 6
    for i, b in bodies.items():
        out[i] = LinkInertial(b.mass_kg, b.com_m.copy(), b.inertia_kg_m2.copy())
    m_s = options.link_mass_kg
    radius = 0.02
    inertia_s = np.eye(3) * 0.4 * m_s * radius**2  # solid sphere
    for i in range(6):
        if i in bodies:
            continue
        j = i + 1
        while j < 6 and j not in bodies and np.allclose(origins[j], origins[i], atol=1e-12):
            j += 1
        if j >= 6 or j not in bodies or not all(np.allclose(origins[k], origins[i], atol=1e-12) for k in range(i + 1, j + 1)):
            raise ValueError(
                f"leg link {JOINTS[i]} has no mass and no massive descendant whose joints pass through its origin "
                "(MuJoCo needs mass on every moving body; give the profile a body on this link)"
            )
        donor = out[j]
        m, c, o = donor.mass_kg, donor.com_in_frame0, origins[i]
        if not m_s < 0.5 * m:
            raise ValueError(f"link_mass_kg {m_s} is too large for the donor link {JOINTS[j]} ({m} kg)")
        c_new = (m * c - m_s * o) / (m - m_s)
        inertia_new = donor.inertia_kg_m2 - m * m_s / (m - m_s) * _parallel_axis(c - o) - inertia_s
        if np.linalg.eigvalsh(inertia_new).min() <= 0:
            raise ValueError(f"link_mass_kg {m_s} leaves the donor link {JOINTS[j]} with a non-positive inertia")
        out[j] = LinkInertial(m - m_s, c_new, inertia_new)
        out[i] = LinkInertial(m_s, o.copy(), inertia_s)
    return out  # type: ignore[return-value]


def _full_inertia(inertia: np.ndarray) -> list[float]:
    """MuJoCo's fullinertia order: ixx, iyy, izz, ixy, ixz, iyz."""
    return [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]


def build_spec(profile: RobotProfile, options: ModelOptions | None = None) -> mujoco.MjSpec:
    """The robot standing at the origin in a world with a floor, as an editable MjSpec."""
    options = options or ModelOptions()
    spec = mujoco.MjSpec()
    spec.modelname = profile.name
    spec.compiler.degree = False  # angles in rad (MJCF defaults to degrees)
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE  # the profile's inertials only
    spec.compiler.balanceinertia = False
    spec.option.timestep = options.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    solref = [options.contact_timeconst_s, options.contact_dampratio]

    world = spec.worldbody
    world.add_geom(name=FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[20.0, 20.0, 0.1],
                   friction=[options.floor_friction, 0.005, 0.0001], solref=solref, rgba=[0.8, 0.8, 0.8, 1])
    world.add_light(pos=[0, 0, 4], dir=[0, 0, -1])

    # Pelvis = torso (the waist is held still while walking): a free body with the torso's
    # inertial; the arms and head are fixed masses on it, as in the URDF.
    leg_length = profile.leg_length_m
    pelvis = world.add_body(name=PELVIS, pos=[0, 0, leg_length])
    pelvis.add_freejoint(name="root")
    upper = {b.name: b for b in profile.upper_bodies}
    torso = upper.pop("torso", None) or profile.upper_bodies[0]
    upper.pop(torso.name, None)
    pelvis.explicitinertial = True
    pelvis.mass = torso.mass_kg
    pelvis.ipos = torso.com_m.tolist()
    pelvis.fullinertia = _full_inertia(torso.inertia_kg_m2)
    for b in upper.values():
        child = pelvis.add_body(name=b.name, pos=b.com_m.tolist())
        child.explicitinertial = True
        child.mass = b.mass_kg
        child.ipos = [0.0, 0.0, 0.0]  # set explicitly: MjSpec does not default it to the body origin here
        child.fullinertia = _full_inertia(b.inertia_kg_m2)
        child.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.04, 0, 0], contype=0, conaffinity=0, group=1,
                       rgba=[0.3, 0.4, 0.8, 1])
    pelvis.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.08, profile.hip_spacing_m / 2 + 0.04, 0.2],
                    pos=[0, 0, 0.22], contype=0, conaffinity=0, group=1, rgba=[0.3, 0.4, 0.8, 1])
    # IMU on the torso, axes of the pelvis frame (x forward, y left, z up), at the torso COM.
    pelvis.add_site(name=IMU_SITE, pos=torso.com_m.tolist(), size=[0.01, 0, 0])

    drive = servo_joint_model(profile, options)
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    for leg in LEGS:
        zero = zero_pose_frames(profile, leg)
        inertials = leg_link_inertials(profile, options, leg)
        hip = profile.hip_origin_in_pelvis(leg)
        parent, parent_origin = pelvis, -hip  # the parent link frame's position in frame 0
        for i, joint in enumerate(JOINTS):
            origin = zero[i, :3, 3]  # o_{i-1}
            body = parent.add_body(name=link_name(leg, i), pos=(origin - parent_origin).tolist())
            li = inertials[i]
            body.explicitinertial = True
            body.mass = li.mass_kg
            body.ipos = (li.com_in_frame0 - origin).tolist()
            body.fullinertia = _full_inertia(li.inertia_kg_m2)
            body.add_joint(name=joint_name(leg, joint), type=mujoco.mjtJoint.mjJNT_HINGE,
                           axis=zero[i, :3, 2].tolist(), range=[lo[i], hi[i]], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                           damping=drive.damping_nm_s_per_rad[i], armature=drive.armature_kg_m2[i],
                           frictionloss=drive.friction_nm[i])
            nxt = zero[i + 1, :3, 3] if i < 5 else zero[7, :3, 3]
            if np.linalg.norm(nxt - origin) > 1e-6:  # visual bone to the next joint (or the sole)
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.03, 0, 0],
                              fromto=np.concatenate([[0, 0, 0], nxt - origin]).tolist(),
                              contype=0, conaffinity=0, group=1, rgba=[0.6, 0.6, 0.65, 1])
            parent, parent_origin = body, origin
        foot_in_link = zero[7, :3, 3] - parent_origin
        cx, cy = profile.sole_centre_of(leg)
        h = profile.foot_height_m
        half = [profile.sole_length_m / 2, profile.sole_width_m / 2, h / 2]
        box_pos = (foot_in_link + [cx, cy, h / 2]).tolist()  # sole on the foot frame, box above it
        parent.add_geom(name=foot_geom_name(leg), type=mujoco.mjtGeom.mjGEOM_BOX, size=half, pos=box_pos,
                        friction=[options.floor_friction, 0.005, 0.0001], solref=solref, condim=3,
                        rgba=[0.2, 0.2, 0.2, 1])
        parent.add_site(name=foot_site_name(leg), pos=foot_in_link.tolist(), size=[0.01, 0, 0])
        # The touch zone: a thin box just around the sole (touch sums normal forces inside it).
        parent.add_site(name=f"{leg}_sole_zone", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[half[0] + 0.002, half[1] + 0.002, 0.01],
                        pos=(foot_in_link + [cx, cy, 0.0]).tolist(), rgba=[0, 0, 0, 0])

    for leg in LEGS:
        for i, joint in enumerate(JOINTS):
            act = spec.add_actuator(name=joint_name(leg, joint), target=joint_name(leg, joint),
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=float(drive.kp_nm_per_rad[i]))
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-float(drive.force_limit_nm[i]), float(drive.force_limit_nm[i])]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [float(lo[i]), float(hi[i])]

    spec.add_sensor(name=GYRO, type=mujoco.mjtSensor.mjSENS_GYRO, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=IMU_SITE)
    spec.add_sensor(name=ACCEL, type=mujoco.mjtSensor.mjSENS_ACCELEROMETER, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname=IMU_SITE)
    for leg in LEGS:
        spec.add_sensor(name=touch_sensor_name(leg), type=mujoco.mjtSensor.mjSENS_TOUCH,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{leg}_sole_zone")
    for leg in LEGS:
        spec.add_sensor(name=contact_sensor_name(leg), type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=foot_geom_name(leg),
                        reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=FLOOR, intprm=[_CONTACT_DATA, _NETFORCE, 1])
        spec.add_sensor(name=foot_position_sensor_name(leg), type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=foot_site_name(leg))
        spec.add_sensor(name=foot_axis_sensor_name(leg), type=mujoco.mjtSensor.mjSENS_FRAMEXAXIS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=foot_site_name(leg))
    spec.add_sensor(name=COM, type=mujoco.mjtSensor.mjSENS_SUBTREECOM, objtype=mujoco.mjtObj.mjOBJ_BODY, objname=PELVIS)
    for leg in LEGS:
        for joint in JOINTS:
            spec.add_sensor(name=f"{joint_name(leg, joint)}_torque", type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
                            objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=joint_name(leg, joint))
    return spec


@dataclass(frozen=True)
class ModelIndex:
    """Addresses into MjModel / MjData for the backend (leg, joint) = (2, 6) layout."""

    qpos_adr: np.ndarray  # (2, 6) int
    dof_adr: np.ndarray  # (2, 6) int
    actuator_id: np.ndarray  # (2, 6) int
    pelvis_body: int
    foot_geoms: np.ndarray  # (2,) int
    foot_sites: np.ndarray  # (2,) int
    floor_geom: int
    gyro_adr: int
    accel_adr: int
    touch_adr: np.ndarray  # (2,) int
    contact_adr: np.ndarray  # (2,) int: found, force (3), torque (3), pos (3)
    foot_position_adr: np.ndarray  # (2,) int: (3,)
    foot_axis_adr: np.ndarray  # (2,) int: the foot frame's x axis in the world (3,)
    com_adr: int  # (3,)
    torque_adr: np.ndarray  # (2, 6) int: each actuator's torque


def model_index(model: mujoco.MjModel) -> ModelIndex:
    def jid(leg, j):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint_name(leg, j))

    def sensor_adr(name):
        return int(model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)])

    return ModelIndex(
        qpos_adr=np.array([[model.jnt_qposadr[jid(leg, j)] for j in JOINTS] for leg in LEGS]),
        dof_adr=np.array([[model.jnt_dofadr[jid(leg, j)] for j in JOINTS] for leg in LEGS]),
        actuator_id=np.array([[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, joint_name(leg, j))
                               for j in JOINTS] for leg in LEGS]),
        pelvis_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PELVIS),
        foot_geoms=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, foot_geom_name(leg)) for leg in LEGS]),
        foot_sites=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, foot_site_name(leg)) for leg in LEGS]),
        floor_geom=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR),
        gyro_adr=sensor_adr(GYRO),
        accel_adr=sensor_adr(ACCEL),
        touch_adr=np.array([sensor_adr(touch_sensor_name(leg)) for leg in LEGS]),
        contact_adr=np.array([sensor_adr(contact_sensor_name(leg)) for leg in LEGS]),
        foot_position_adr=np.array([sensor_adr(foot_position_sensor_name(leg)) for leg in LEGS]),
        foot_axis_adr=np.array([sensor_adr(foot_axis_sensor_name(leg)) for leg in LEGS]),
        com_adr=sensor_adr(COM),
        torque_adr=np.array([[sensor_adr(f"{joint_name(leg, j)}_torque") for j in JOINTS] for leg in LEGS]),
    )


def build_model(profile: RobotProfile, options: ModelOptions | None = None) -> tuple[mujoco.MjModel, ModelIndex]:
    """Compiled model and its index. Raises ValueError if the profile cannot be modelled."""
    spec = build_spec(profile, options)
    model = spec.compile()
    return model, model_index(model)


def tilt_rad(quat_wxyz: np.ndarray) -> float:
    """Angle between the body's z axis and the world's vertical [rad]."""
    w, x, y, z = quat_wxyz
    zz = 1.0 - 2.0 * (x * x + y * y)  # R[2, 2]
    return math.acos(max(-1.0, min(1.0, zz)))
