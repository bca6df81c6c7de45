"""``analyze(params, profile) -> GaitResult``: everything about one walking cycle.

The pipeline is the simulation of section 5.2-5.3: feet trajectories (Eq. 4.7 with
harmonics) -> contact schedule -> world integration with the stance foot pinned -> foot
poses in each hip frame -> closed-form IK (section 2.2) -> FK of every link mass ->
COM (Eq. 5.1) -> ZMP by the LIPM (Eq. 4.5), by the concentrated masses (Eq. 4.3) and
exactly from inverse dynamics (Eq. 4.1) -> support polygon and signed margins -> joint
speeds, accelerations and torques (pinocchio RNEA with the ground wrench at the feet) ->
actuator load, current, power and energy (Table 7.1 layout) -> summary and located warnings.

The cycle is sampled exactly periodically (n samples, dt = period / n) with k samples of
padding each side; speeds and accelerations are central differences over +/- k samples,
k dt = ``derivative_step_s`` (10 ms), so an impact at touchdown is spread over that time and
the results converge as the sample rate rises. World quantities drift by a stride per cycle
and are differenced in the world frame. The per-sample loops run compiled
(``kinematics/_kernels.pyx``); each has a numpy form the tests compare it with
(tests/gait/references.py, tests/kinematics/references.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..kinematics import _kernels
from ..kinematics.actuators import EnergyTable, available_torque, energy_table, joint_current
from ..kinematics.dynamics import cross, ground_wrench
from ..kinematics.leg_ik import solve_legs_ik
from ..kinematics.profile import JOINTS, RobotProfile, default_profile
from ..kinematics.robot_model import RobotModel, leg_frames_in_world
from ..kinematics.zmp import GRAVITY, zmp_from_wrench, zmp_lipm
from .errors import ParamsError, params_error_from_validation
from .params import GaitParams
from .jsonable import to_jsonable
from .trajectory import LEGS, cycle_times, feet_trajectory
from .world import Footprint


class AnalysisOptions(BaseModel):
    """How the cycle is sampled and judged."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sample_rate_hz: float = Field(default=100.0, ge=10.0, le=20000.0, allow_inf_nan=False,
                                  description="samples per second over the cycle [Hz]")
    energy_window_s: float = Field(default=9.0, gt=0.0, le=3600.0, allow_inf_nan=False,
                                   description="time the energy is integrated over, Table 7.1 uses 9 s [s]")
    zmp_margin_threshold_m: float = Field(default=0.0, ge=-0.05, le=0.1, allow_inf_nan=False,
                                          description="the gait is stable if the multi-mass ZMP stays this far inside the support polygon [m]")
    slip_tolerance_m: float = Field(default=0.005, ge=0.0, le=0.1, allow_inf_nan=False,
                                    description="feet moving relative to each other by more than this in double support is a conflict [m]")
    min_clearance_m: float = Field(default=0.01, ge=0.0, le=0.2, allow_inf_nan=False,
                                   description="swing feet lower than this are flagged [m]")
    derivative_step_s: float = Field(default=0.01, ge=0.0, le=0.05, allow_inf_nan=False,
                                     description="time step of the central differences for speeds and accelerations [s]; "
                                                 "an impact at touchdown is spread over it (sole and servo compliance), "
                                                 "so results converge as the sample rate rises")


@dataclass(frozen=True)
class GaitWarning:
    """A located problem: what, where in the cycle, which leg / joint, value vs limit."""

    code: str
    severity: str  # "error" (makes the gait not ok) or "warning"
    message: str
    time_s: float | None = None
    leg: str | None = None
    joint: str | None = None
    value: float | None = None
    limit: float | None = None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Summary:
    stable: bool
    feasible: bool
    ok: bool
    reasons: tuple[str, ...]
    period_s: float
    samples: int
    min_zmp_margin_m: float  # multi-mass ZMP (Eq. 4.3): the stability criterion
    min_zmp_margin_time_s: float
    min_zmp_margin_lipm_m: float
    min_zmp_margin_lipm_time_s: float
    min_zmp_margin_exact_m: float
    min_zmp_margin_exact_time_s: float
    double_support_fraction: float
    flight_fraction: float
    stride_length_m: float
    forward_speed_m_s: float
    lateral_speed_m_s: float
    turn_rate_rad_s: float
    com_height_m: float
    worst_joint_speed: dict
    worst_joint_torque: dict
    max_joint_limit_excess_rad: float
    double_support_conflict: bool
    max_double_support_slip_m: float
    min_swing_clearance_m: float
    min_foot_distance_m: float
    foot_collision: bool
    max_touchdown_speed_m_s: float
    total_power_w: float
    energy_per_cycle_j: float

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["reasons"] = list(self.reasons)
        return d


@dataclass(frozen=True)
class GaitResult:
    """Every array of one analysed cycle (n samples at t = i dt, i = 0..n-1). SI units.

    Leg axis first where there is one (0 right, 1 left); joints in ``JOINTS`` order, angles
    in the Table 2.1 convention.
    """

    params: GaitParams
    options: AnalysisOptions
    profile_name: str
    time_s: np.ndarray  # (n,)
    dt_s: float
    contact: np.ndarray  # (2, n) bool
    stance: np.ndarray  # (n,) 0 right, 1 left, -1 none
    feet_in_walk: np.ndarray  # (2, n, 4) x, y, z, yaw relative to the walking frame
    feet_in_world: np.ndarray  # (2, n, 4)
    walk_in_world: np.ndarray  # (n, 3) x, y, yaw of the walking frame
    pelvis_in_world: np.ndarray  # (n, 4, 4)
    foot_pose_in_hip: np.ndarray  # (2, n, 4, 4)
    joint_angles: np.ndarray  # (2, n, 6) [rad]
    joint_velocities: np.ndarray  # (2, n, 6) [rad/s]
    joint_accelerations: np.ndarray  # (2, n, 6) [rad/s^2]
    joint_limit_excess: np.ndarray  # (2, n, 6) [rad], 0 inside limits
    leg_frames_in_hip: np.ndarray  # (2, n, 8, 4, 4) D-H frames 0..6 and the foot frame
    body_positions: np.ndarray  # (n, B, 3) concentrated masses in the world
    body_accelerations: np.ndarray  # (n, B, 3) their accelerations [m/s^2] (the inputs of Eq. 4.3)
    body_masses: np.ndarray  # (B,)
    com: np.ndarray  # (n, 3) Eq. 5.1
    com_acceleration: np.ndarray  # (n, 3)
    zmp_lipm: np.ndarray  # (n, 2) Eq. 4.5
    zmp_multimass: np.ndarray  # (n, 2) Eq. 4.3
    zmp_exact: np.ndarray  # (n, 2) Eq. 4.1 from the inverse-dynamics ground wrench
    support_hull: np.ndarray  # (n, 8, 2) counter-clockwise, NaN padded
    margin_lipm: np.ndarray  # (n,) [m], inside positive
    margin_multimass: np.ndarray
    margin_exact: np.ndarray
    ground_force: np.ndarray  # (n, 3) [N]
    contact_share: np.ndarray  # (2, n)
    joint_torques: np.ndarray  # (2, n, 6) [N m]
    available_torque: np.ndarray  # (2, n, 6) [N m] at the joint's speed
    joint_current: np.ndarray  # (2, n, 6) [A]
    energy: EnergyTable
    summary: Summary
    warnings: tuple[GaitWarning, ...]
    joint_names: tuple[str, ...] = JOINTS
    legs: tuple[str, ...] = LEGS

    def link_frames_in_world(self, samples=slice(None)) -> np.ndarray:
        """(2, n, 8, 4, 4) world poses of every D-H frame and the foot frame (of ``samples``)."""
        hips = np.zeros((2, 3))
        hips[:, 1] = self._hip_y
        return leg_frames_in_world(self.pelvis_in_world[samples], self.leg_frames_in_hip[:, samples], hips)

    _hip_y: tuple = field(default=(0.0, 0.0), repr=False)
    _footprint_args: tuple = field(default=(), repr=False, compare=False)

    @cached_property
    def footprints(self) -> tuple[Footprint, ...]:
        """Where each foot stood, one per contact that overlaps the cycle (built on first use)."""
        return _footprints(*self._footprint_args)

    def to_dict(self, arrays: bool = True) -> dict:
        """JSON-ready dict (lists of floats; NaN / inf become None)."""
        d = {
            "profile": self.profile_name,
            "params": self.params.model_dump(mode="json"),
            "options": self.options.model_dump(mode="json"),
            "summary": self.summary.to_dict(),
            "warnings": [w.to_dict() for w in self.warnings],
            "footprints": [f.to_dict() for f in self.footprints],
            "energy": self.energy.to_dict(),
            "legs": list(self.legs),
            "joint_names": list(self.joint_names),
        }
        if arrays:
            for name in ARRAY_FIELDS:
                d[name] = getattr(self, name)
        return to_jsonable(d)


ARRAY_FIELDS = (
    "time_s", "contact", "stance", "feet_in_walk", "feet_in_world", "walk_in_world", "pelvis_in_world",
    "foot_pose_in_hip", "joint_angles", "joint_velocities", "joint_accelerations", "joint_limit_excess",
    "body_positions", "body_accelerations", "com", "com_acceleration", "zmp_lipm", "zmp_multimass", "zmp_exact", "support_hull", "margin_lipm",
    "margin_multimass", "margin_exact", "ground_force", "contact_share", "joint_torques", "available_torque",
    "joint_current",
)


_MODELS: dict[int, tuple[RobotProfile, RobotModel]] = {}


def robot_model(profile: RobotProfile) -> RobotModel:
    """The (cached) rigid-body model of a profile."""
    hit = _MODELS.get(id(profile))
    if hit is None or hit[0] is not profile:
        hit = (profile, RobotModel(profile))
        _MODELS[id(profile)] = hit
    return hit[1]


def coerce_params(params) -> GaitParams:
    """A GaitParams from a GaitParams or a mapping; ParamsError names the bad field."""
    if isinstance(params, GaitParams):
        return params
    if not isinstance(params, dict):
        raise ParamsError("", f"a parameter set must be a mapping, got {type(params).__name__}")
    try:
        return GaitParams.model_validate(params)
    except ValidationError as e:
        raise params_error_from_validation(e) from e


def _first_true(mask: np.ndarray) -> int:
    return int(np.argmax(mask))


def analyze(params, profile: RobotProfile | None = None, options: AnalysisOptions | None = None) -> GaitResult:
    """Analyse one cycle of a gait.

    Raises :class:`ParamsError` for a bad or inconsistent parameter set (field named) and
    :class:`UnreachablePoseError` for a foot pose out of the leg's reach (leg, time, deficit).
    Everything else (limits, speed, torque, ZMP, collisions) is reported in the result.
    """
    params = coerce_params(params)
    profile = profile or default_profile()
    options = options or AnalysisOptions()
    model = robot_model(profile)
    _check_consistency(params, profile)

    period = params.period_s
    time, dt = cycle_times(params, options.sample_rate_hz)
    n = time.shape[0]
    # Derivatives are central differences over +/- k samples: k dt ~ derivative_step_s, so an
    # impact at touchdown is spread over that time whatever the sample rate.
    k = max(1, int(round(options.derivative_step_s / dt)))
    k = min(k, n // 2)
    # Samples -k .. n+k-1 of the cycle (k of padding each side).
    idx = np.arange(-k, n + k)
    feet = feet_trajectory(params, idx * dt)
    m = n + 2 * k
    pos_w = feet.position_in_walk
    yaw_w = feet.yaw_in_walk
    contact_w = feet.contact
    planar = np.concatenate([pos_w[..., :2], yaw_w[..., None]], axis=2)
    # World integration with the stance foot pinned (gait/world.py says the rule). The cycle is
    # extended by periodicity so a double support that straddles t = 0 or the end is handled
    # from its real start and end.
    walk = np.empty((m, 3))
    feet_world_all = np.empty((2, m, 4))
    stance_w = np.empty(m, dtype=np.int64)
    slip = np.empty(2)
    _kernels.walk_cycle(np.ascontiguousarray(planar), np.ascontiguousarray(contact_w).view(np.uint8),
                        np.ascontiguousarray(pos_w[..., 2]), n, k, walk, feet_world_all, stance_w, slip)
    inner = slice(k, k + n)
    one = slice(k - 1, k + n + 1)  # samples -1 .. n, for the helpers that want one of padding
    ds_slip, ds_slip_i = float(slip[0]), int(slip[1])

    # Pelvis in the world, W o (0, 0, hip_height) o Ry(torso_pitch), and each foot in its hip
    # frame 0 (compiled form of world.pelvis_and_foot_poses; the tests compare them).
    hip_y = model._hip_y
    pelvis = np.empty((m, 4, 4))
    poses = np.empty((2, m, 4, 4))
    _kernels.pelvis_and_foot_poses(np.ascontiguousarray(walk), np.ascontiguousarray(pos_w), np.ascontiguousarray(yaw_w),
                                   params.hip_height, params.torso_pitch, hip_y, pelvis, poses)
    t_w = idx * dt
    q, excess = solve_legs_ik(profile, poses, np.mod(t_w, period), LEGS)

    # Joint speeds / accelerations and pinocchio's q, v, a over samples 0..n-1.
    nv = model.model.nv
    qpin = np.empty((n, model.model.nq))
    vpin = np.empty((n, nv))
    apin = np.empty((n, nv))
    dq = np.empty((2, n, 6))
    ddq = np.empty((2, n, 6))
    _kernels.rnea_inputs(pelvis, np.ascontiguousarray(walk[:, 2]), params.torso_pitch, q, model.leg_q_index_c,
                         model.leg_v_index_c, k, dt, qpin, vpin, apin, dq, ddq)

    frames = model.leg_frames(q)  # (2, m, 8, 4, 4)
    bodies = model.body_positions(pelvis, frames)  # (m, B, 3)
    masses = model.body_masses
    body_acc = central_differences(bodies, k, dt)[1]
    com_all = model.center_of_mass(bodies)
    com = com_all[inner]
    com_acc = central_differences(com_all, k, dt)[1]
    zmp_l = zmp_lipm(com, com_acc)  # Eq. 4.5
    zmp_m = np.empty((n, 2))  # Eq. 4.3
    _kernels.zmp_multimass(bodies, body_acc, masses, GRAVITY, k, zmp_m)
    p_pel = pelvis[:, :3, 3]
    tau = model.inverse_dynamics(qpin, vpin, apin)
    force, moment_p = ground_wrench(tau[:, :6], pelvis[inner])
    moment_o = moment_p + cross(p_pel[inner], force)
    zmp_x = zmp_from_wrench(force, moment_o)  # Eq. 4.1

    # Soles in the world and the support polygon.
    feet_world = feet_world_all[:, inner]
    contact = contact_w[:, inner]
    corners_local = profile.sole_corners_in_foot()  # (4, 2)
    corners = np.empty((2, n, 4, 2))
    sole_center = np.empty((2, n, 2))
    _kernels.sole_corners(np.ascontiguousarray(feet_world), corners_local, corners, sole_center)
    margins = np.empty((3, n))
    hull = np.empty((n, 8, 2))
    contact_u8 = np.ascontiguousarray(contact).view(np.uint8)
    _kernels.support_margins(corners, contact_u8, np.stack([zmp_m, zmp_l, zmp_x]), margins, hull)
    margin_m, margin_l, margin_x = margins

    # Torques with the ground wrench at the feet.
    share = np.empty((2, n))  # the share rule of kinematics/dynamics.py
    _kernels.contact_shares(np.ascontiguousarray(zmp_x), sole_center, contact_u8, share)
    torques = np.empty((2, n, 6))
    _kernels.leg_torques(pelvis, hip_y, frames, np.ascontiguousarray(tau), model.leg_v_index_c,
                         np.ascontiguousarray(force), np.ascontiguousarray(moment_p), share, torques, k)

    avail = available_torque(profile, dq)
    current = joint_current(profile, torques)
    energy = energy_table(profile, current, torques, dq, options.energy_window_s)

    feet_walk = np.concatenate([pos_w[:, inner], yaw_w[:, inner, None]], axis=2)
    footprint_args = (feet_world_all[:, one], contact_w[:, one], corners_local, dt, period, n)

    warnings, summary = _judge(
        params, profile, options, time, contact, feet_walk, feet_world, walk[one], q[:, inner],
        dq, excess[:, inner], torques, avail, margin_m, margin_l, margin_x, com, corners,
        feet.raw_lift[:, one], dt, energy, ds_slip, ds_slip_i,
    )
    result = GaitResult(
        params=params, options=options, profile_name=profile.name, time_s=time, dt_s=dt, contact=contact,
        stance=stance_w[inner], feet_in_walk=feet_walk, feet_in_world=feet_world,
        walk_in_world=walk[inner], pelvis_in_world=pelvis[inner], foot_pose_in_hip=poses[:, inner],
        joint_angles=q[:, inner], joint_velocities=dq, joint_accelerations=ddq, joint_limit_excess=excess[:, inner],
        leg_frames_in_hip=frames[:, inner], body_positions=bodies[inner], body_accelerations=body_acc,
        body_masses=masses, com=com,
        com_acceleration=com_acc, zmp_lipm=zmp_l, zmp_multimass=zmp_m, zmp_exact=zmp_x, support_hull=hull,
        margin_lipm=margin_l, margin_multimass=margin_m, margin_exact=margin_x, ground_force=force,
        contact_share=share, joint_torques=torques, available_torque=avail, joint_current=current,
        energy=energy, summary=summary, warnings=tuple(warnings), _hip_y=tuple(hip_y), _footprint_args=footprint_args,
    )
    return result


def central_differences(x: np.ndarray, k: int, dt: float, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """First and second central differences over +/- k samples along ``axis`` [per s, per s^2];
    the result drops k samples at each end."""
    m = x.shape[axis]
    hi = [slice(None)] * x.ndim
    mid = [slice(None)] * x.ndim
    lo = [slice(None)] * x.ndim
    hi[axis], mid[axis], lo[axis] = slice(2 * k, None), slice(k, m - k), slice(None, m - 2 * k)
    xh, xm, xl = x[tuple(hi)], x[tuple(mid)], x[tuple(lo)]
    return (xh - xl) / (2 * k * dt), (xh - 2 * xm + xl) / (k * dt) ** 2


def _check_consistency(params: GaitParams, profile: RobotProfile) -> None:
    """Refuse combinations no analysis can make sense of, naming the field."""
    if params.hip_height >= profile.leg_length_m:
        raise ParamsError(
            "hip_height",
            f"{params.hip_height:.3f} m is not below the straight-leg length {profile.leg_length_m:.3f} m "
            f"(l3 + l4 + l6 of profile {profile.name}); the knees need some bend",
        )
    if params.hip_height <= profile.l6 + abs(profile.l3 - profile.l4):
        raise ParamsError("hip_height", f"{params.hip_height:.3f} m is lower than the folded leg can reach")


def _footprints(feet_world, contact_w, corners_local, dt, period, n) -> tuple[Footprint, ...]:
    """One footprint per contact interval that overlaps samples 0..n-1 of the window.

    feet_world: (2, n+2, 4) over samples -1..n; a footprint is where the foot stood at its
    first sample in the window; slip_m is how far it moved while down.
    """
    out = []
    m = contact_w.shape[1]
    padded = np.zeros((2, m + 2), dtype=np.int8)
    padded[:, 1:-1] = contact_w
    legs, edges = np.nonzero(np.diff(padded, axis=1))  # starts and ends alternate per leg
    runs = [(int(legs[k]), int(edges[k]), int(edges[k + 1])) for k in range(0, len(edges), 2)]
    last_start = {leg: s0 for leg, s0, e in runs if e == m}  # the contact still on at the window end
    first_end = {leg: e for leg, s0, e in runs if s0 == 0}  # the contact already on at the window start
    for leg, s0, e in runs:  # contact over window samples s0 .. e-1 (window sample i is cycle sample i - 1)
        if e <= 1 or s0 >= m - 1:
            continue
        s_in = max(s0, 1)
        t_on = (s0 - 1) * dt
        if s0 == 0 and last_start.get(leg, 0) > 0:
            # on at t = 0: by periodicity it began where the contact at the end of the cycle began
            t_on = (last_start[leg] - 1 - n) * dt
        t_off = (e - 1) * dt
        if e == m and first_end.get(leg, m) < m:  # still on at the end: it lifts where the first one did
            t_off = (first_end[leg] - 1 + n) * dt
        x, y, _, yaw = feet_world[leg, s_in].tolist()
        c_, sn = math.cos(yaw), math.sin(yaw)
        corners = corners_local @ np.array([[c_, sn], [-sn, c_]]) + (x, y)
        seg = feet_world[leg, s_in:min(e, m - 1), :2]
        slip = float(np.hypot(seg[:, 0] - x, seg[:, 1] - y).max()) if len(seg) else 0.0
        out.append(Footprint(leg=LEGS[leg], t_on_s=t_on, t_off_s=t_off, x=x, y=y, yaw=yaw,
                             corners=corners, slip_m=slip))
    out.sort(key=lambda f: f.t_on_s)
    return tuple(out)


def _judge(params, profile, options, time, contact, feet_walk, feet_world, walk_all, q, dq, excess, torques,
           avail, margin_m, margin_l, margin_x, com, corners, raw_lift, dt, energy, ds_slip, ds_slip_i):
    warnings: list[GaitWarning] = []
    reasons: list[str] = []
    n = time.shape[0]
    period = params.period_s

    worst_i = np.argmin(np.stack([margin_m, margin_l, margin_x]), axis=1).tolist()
    (mm, mm_t), (ml, ml_t), (mx, mx_t) = (
        (float(arr[i]), float(time[i])) for arr, i in zip((margin_m, margin_l, margin_x), worst_i))
    flight = ~(contact[0] | contact[1])
    stable = bool(mm >= options.zmp_margin_threshold_m and not flight.any())
    if flight.any():
        i = _first_true(flight)
        msg = f"no foot on the ground from t = {time[i]:.3f} s ({flight.mean() * 100:.0f} % of the cycle)"
        warnings.append(GaitWarning("no_support", "error", msg, float(time[i])))
        reasons.append(msg)
    if mm < options.zmp_margin_threshold_m:
        outside = margin_m < options.zmp_margin_threshold_m
        i0 = _first_true(outside)
        where = "outside" if mm < 0 else "too close to the edge of"
        msg = (f"multi-mass ZMP (Eq. 4.3) {where} the support polygon: margin {mm * 1000:.1f} mm at t = {mm_t:.3f} s "
               f"(first at t = {time[i0]:.3f} s, {outside.mean() * 100:.0f} % of the cycle)")
        warnings.append(GaitWarning("zmp_outside", "error", msg, mm_t, value=mm, limit=options.zmp_margin_threshold_m))
        reasons.append(msg)
    if ml < 0 and math.isfinite(ml):
        warnings.append(GaitWarning("zmp_lipm_outside", "warning",
                                    f"LIPM ZMP (Eq. 4.5) leaves the support polygon by {-ml * 1000:.1f} mm at t = {ml_t:.3f} s",
                                    ml_t, value=ml, limit=0.0))

    feasible = True
    n_t = time.shape[0]
    where = np.empty(4, dtype=np.int64)
    worst = np.empty(4)
    _kernels.joint_load_stats(np.ascontiguousarray(dq), torques, avail, profile.max_joint_speed_rad_s,
                              profile.max_joint_torque_nm, np.ascontiguousarray(excess), where, worst)

    def lij(k):  # (leg, sample, joint) of the worst entry k
        flat = int(where[k])
        return flat // (6 * n_t), (flat // 6) % n_t, flat % 6

    # joint limits
    max_excess = float(worst[3])
    if max_excess > 0:
        feasible = False
        leg, i, j = lij(3)
        lo, hi = profile.joint_min_rad[j], profile.joint_max_rad[j]
        val = float(q[leg, i, j])
        lim = hi if val > hi else lo
        msg = (f"{LEGS[leg]} {JOINTS[j]} reaches {math.degrees(val):.1f} deg at t = {time[i]:.3f} s, "
               f"beyond its limit {math.degrees(lim):.1f} deg")
        warnings.append(GaitWarning("joint_limit", "error", msg, float(time[i]), LEGS[leg], JOINTS[j], val, float(lim)))
        reasons.append(msg)
    # speed
    wmax = profile.max_joint_speed_rad_s
    leg, i, j = lij(0)
    speed = abs(float(dq[leg, i, j]))
    worst_speed = {"leg": LEGS[leg], "joint": JOINTS[j], "time_s": float(time[i]), "value_rad_s": speed,
                   "limit_rad_s": float(wmax[j]), "ratio": float(worst[0])}
    if worst[0] > 1:
        feasible = False
        msg = f"{LEGS[leg]} {JOINTS[j]} needs {speed:.2f} rad/s at t = {time[i]:.3f} s; its servos give {wmax[j]:.2f} rad/s"
        warnings.append(GaitWarning("joint_speed", "error", msg, float(time[i]), LEGS[leg], JOINTS[j], speed, float(wmax[j])))
        reasons.append(msg)
    # torque against the torque-speed line (at or past no-load speed any torque is over it)
    tmax = profile.max_joint_torque_nm
    leg, i, j = lij(1)
    value, available = abs(float(torques[leg, i, j])), float(avail[leg, i, j])
    worst_torque = {"leg": LEGS[leg], "joint": JOINTS[j], "time_s": float(time[i]), "value_nm": value,
                    "available_nm": available, "stall_nm": float(tmax[j]), "ratio": float(worst[1])}
    if worst[1] > 1:
        feasible = False
        msg = (f"{LEGS[leg]} {JOINTS[j]} needs {value:.1f} N m at t = {time[i]:.3f} s; its servos give "
               f"{available:.1f} N m at that speed (stall {tmax[j]:.1f} N m)")
        warnings.append(GaitWarning("joint_torque", "error", msg, float(time[i]), LEGS[leg], JOINTS[j], value, available))
        reasons.append(msg)
    if worst[2] > 0.2 and worst[1] <= 1:
        leg, i, j = lij(2)
        warnings.append(GaitWarning(
            "torque_above_recommended", "warning",
            f"{LEGS[leg]} {JOINTS[j]} peaks at {worst[2] * 100:.0f} % of stall torque at t = {time[i]:.3f} s; "
            "ROBOTIS recommends loads under 1/5 of stall for sustained motion", float(time[i]), LEGS[leg], JOINTS[j],
            abs(float(torques[leg, i, j])), float(0.2 * tmax[j])))

    # double-support conflict: the second foot sliding while both are down
    slip = ds_slip
    conflict = slip > options.slip_tolerance_m
    if conflict:
        t_slip = float(time[ds_slip_i])
        msg = (f"feet move {slip * 1000:.1f} mm relative to each other in double support (worst at t = {t_slip:.3f} s): "
               "the legs fight each other (section 4.3)")
        warnings.append(GaitWarning("double_support_conflict", "error", msg, t_slip, value=slip,
                                    limit=options.slip_tolerance_m))
        reasons.append(msg)
        feasible = False

    # foot geometry in one compiled pass: closest soles, collision (soles as boxes of the foot
    # height), lowest swing peak, hardest touchdown (slope of the unclipped lift at contact)
    fi = np.empty(6, dtype=np.int64)
    fv = np.empty(6)
    _kernels.feet_stats(corners, np.ascontiguousarray(feet_walk[..., 2]), profile.foot_height_m,
                        np.ascontiguousarray(contact).view(np.uint8), np.ascontiguousarray(raw_lift), dt, fi, fv)
    clearance = float(fv[2])
    if clearance < options.min_clearance_m:
        leg, i = int(fi[2]), int(fi[3])
        warnings.append(GaitWarning("low_clearance", "warning",
                                    f"the {LEGS[leg]} swing foot lifts only {clearance * 1000:.1f} mm (highest at t = {time[i]:.3f} s)",
                                    float(time[i]), LEGS[leg], value=clearance, limit=options.min_clearance_m))
    dmin = float(fv[0])
    collision = bool(fi[1] >= 0)
    if collision:
        i, depth = int(fi[1]), float(fv[1])
        msg = f"the soles overlap at t = {time[i]:.3f} s by {-depth * 1000:.1f} mm (push needed to separate them)"
        warnings.append(GaitWarning("foot_collision", "error", msg, float(time[i]), value=depth, limit=0.0))
        reasons.append(msg)
        feasible = False
    elif dmin < 0.01:
        i = int(fi[0])
        warnings.append(GaitWarning("feet_close", "warning",
                                    f"the soles pass within {dmin * 1000:.1f} mm of each other at t = {time[i]:.3f} s",
                                    float(time[i]), value=dmin, limit=0.01))
    max_td = float(fv[4])
    if max_td > 0.1:
        leg, i = int(fi[4]), int(fi[5])
        warnings.append(GaitWarning("hard_touchdown", "warning",
                                    f"the {LEGS[leg]} foot strikes the ground at {max_td:.2f} m/s at t = {time[i]:.3f} s "
                                    "(Fig. 4.11's harmonics soften this)", float(time[i]), LEGS[leg], value=max_td, limit=0.1))

    # progress per cycle from the walking frame
    w0, w1 = walk_all[1], walk_all[-1]  # samples 0 and n
    c0, s0 = math.cos(w0[2]), math.sin(w0[2])
    dxy = w1[:2] - w0[:2]
    fwd = c0 * dxy[0] + s0 * dxy[1]
    lat = -s0 * dxy[0] + c0 * dxy[1]
    both = contact[0] & contact[1]
    total_power = 2 * energy.total_power_w
    summary = Summary(
        stable=stable, feasible=feasible, ok=stable and feasible, reasons=tuple(reasons), period_s=period, samples=n,
        min_zmp_margin_m=mm, min_zmp_margin_time_s=mm_t, min_zmp_margin_lipm_m=ml, min_zmp_margin_lipm_time_s=ml_t,
        min_zmp_margin_exact_m=mx, min_zmp_margin_exact_time_s=mx_t,
        double_support_fraction=np.count_nonzero(both) / n, flight_fraction=np.count_nonzero(flight) / n,
        stride_length_m=float(math.hypot(*dxy)), forward_speed_m_s=float(fwd / period), lateral_speed_m_s=float(lat / period),
        turn_rate_rad_s=float((w1[2] - w0[2]) / period), com_height_m=float(com[:, 2].mean()),
        worst_joint_speed=worst_speed, worst_joint_torque=worst_torque, max_joint_limit_excess_rad=max_excess,
        double_support_conflict=conflict, max_double_support_slip_m=slip, min_swing_clearance_m=clearance,
        min_foot_distance_m=dmin, foot_collision=collision, max_touchdown_speed_m_s=max_td,
        total_power_w=total_power, energy_per_cycle_j=total_power * period,
    )
    return warnings, summary
