"""``analyze(params, profile) -> GaitResult``: everything about one walking cycle.

The simulation of section 5.2-5.3: feet (Eq. 4.7 with harmonics) -> world integration with
the stance foot pinned -> foot poses in the hip frames -> closed-form IK (section 2.2) -> FK
of every link mass -> COM (Eq. 5.1) -> ZMP by the LIPM (Eq. 4.5), the concentrated masses
(Eq. 4.3) and inverse dynamics (Eq. 4.1) -> support margins -> joint torques (pinocchio RNEA,
ground wrench at the feet) -> current and energy (Table 7.1) -> the checks of :mod:`.checks`.

The cycle is sampled exactly periodically (n samples, dt = period / n) with k samples of
padding each side; speeds and accelerations are central differences over +/- k samples,
k dt ~ ``derivative_step_s``. Where such a difference would straddle a lift-off or a
touchdown (or the grid cannot give the step), and at both ends of every contact phase (the
exact instants of :mod:`.contact_events`), the stencil of :mod:`.stencil` gives them under
one contact law with the step itself: the margins do not depend on the sample rate. The
per-sample loops run compiled (``kinematics/_kernels.pyx``); the tests compare each with a
numpy form.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from pydantic import ValidationError

from ..kinematics import _kernels
from ..kinematics.actuators import EnergyTable, available_torque, energy_table, joint_current
from ..kinematics.dynamics import cross, ground_wrench, sole_box
from ..kinematics.leg_ik import solve_legs_ik
from ..kinematics.profile import JOINTS, RobotProfile, default_profile
from ..kinematics.robot_model import RobotModel, leg_frames_in_world
from ..kinematics.zmp import GRAVITY, zmp_from_wrench, zmp_lipm
from .analysis_options import AnalysisOptions
from .checks import Cycle, GaitWarning, Summary, judge
from .contact_events import ContactSchedule, contact_schedule
from .errors import ParamsError, params_error_from_validation
from .jsonable import to_jsonable
from .params import GaitParams
from .stencil import stencil_states
from .trajectory import LEGS, FeetTrajectory, cycle_times, feet_trajectory
from .world import Footprint, WalkPlan, footprints, planar_compose, walk_plan

__all__ = ["ARRAY_FIELDS", "AnalysisOptions", "GaitResult", "GaitWarning", "Summary", "analyze", "central_differences",
           "coerce_params", "robot_model"]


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
    contact_share: np.ndarray  # (2, n) of the ground force each foot carries
    contact_cop: np.ndarray  # (2, n, 2) [m] each foot's centre of pressure (world x-y), NaN off the ground
    phase_end_s: np.ndarray  # (E,) both ends of every contact phase with a foot down [s] (exact instants)
    phase_end_margins: np.ndarray  # (3, E) [m] multi-mass, LIPM, exact margins there, under the phase's contact
    minimum_s: np.ndarray  # (R,) the margins' minima between samples [s] (exact instants, a parabolic step)
    minimum_margins: np.ndarray  # (3, R) [m] multi-mass, LIPM, exact margins there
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
        return footprints(*self._footprint_args)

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
    "margin_multimass", "margin_exact", "ground_force", "contact_share", "contact_cop", "joint_torques", "available_torque",
    "joint_current", "phase_end_s", "phase_end_margins", "minimum_s", "minimum_margins",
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
    k = min(max(1, int(round(options.derivative_step_s / dt))), n // 2)
    idx = np.arange(-k, n + k)  # the window: samples -k .. n+k-1 of the cycle
    inner = slice(k, k + n)
    one = slice(k - 1, k + n + 1)  # samples -1 .. n, for the helpers that want one of padding
    feet = feet_trajectory(params, idx * dt)
    pos_w, yaw_w, contact_w = feet.position_in_walk, feet.yaw_in_walk, feet.contact
    schedule = contact_schedule(params)
    plan = walk_plan(params, schedule)
    walk, feet_world_all, stance_w, (ds_slip, ds_slip_i) = _walk_cycle(plan, feet, idx * dt, k, n)
    pelvis, poses = _pelvis_and_foot_poses(walk, feet, params, model._hip_y)
    q, excess = solve_legs_ik(profile, poses, np.mod(idx * dt, period), LEGS)
    qpin, vpin, apin, dq, ddq = _rnea_inputs(model, pelvis, walk[:, 2], params.torso_pitch, q, k, dt)

    frames = model.leg_frames(q)  # (2, m, 8, 4, 4)
    bodies = model.body_positions(pelvis, frames)  # (m, B, 3)
    masses = model.body_masses
    body_acc = central_differences(bodies, k, dt)[1]
    com_all = model.center_of_mass(bodies)
    com = com_all[inner]
    com_acc = central_differences(com_all, k, dt)[1]
    # Where the window's differences would straddle a contact change (or cannot take the step
    # at this sample rate), and at both ends of every contact phase: the stencil of
    # gait/stencil.py, which follows one contact law and the step itself.
    step = options.derivative_step_s if options.derivative_step_s > 0 else k * dt
    exact_grid = abs(k * dt - step) <= 0.01 * step
    fix = _stencil_samples(contact_w, stance_w[inner], k, exact_grid)
    fix_phase = plan.phase_of(time[fix])[0]
    ends_s, ends_phase = _phase_ends(schedule, plan)
    nf, ends_margins = fix.size, np.empty((3, 0))
    if nf + ends_s.size:
        phases = np.concatenate([fix_phase, ends_phase])
        st = stencil_states(profile, model, plan, np.concatenate([time[fix], ends_s]), phases, step)
        ends_down = plan.down[ends_phase].T
        vpin[fix], apin[fix], dq[:, fix], ddq[:, fix] = st.vpin[:nf], st.apin[:nf], st.dq[:, :nf], st.ddq[:, :nf]
        body_acc[fix], com_acc[fix] = st.body_acc[:nf], st.com_acc[:nf]
        if ends_s.size:
            ends_margins = _stencil_margins(st, profile, ends_down, slice(nf, None))
    zmp_l = zmp_lipm(com, com_acc)  # Eq. 4.5
    zmp_m = np.empty((n, 2))  # Eq. 4.3
    _kernels.zmp_multimass(bodies, body_acc, masses, GRAVITY, k, zmp_m)
    tau = model.inverse_dynamics(qpin, vpin, apin)
    force, moment_p = ground_wrench(tau[:, :6], pelvis[inner])
    wrench_o = np.concatenate([force, moment_p + cross(pelvis[inner, :3, 3], force)], axis=1)  # M about the origin
    zmp_x = zmp_from_wrench(wrench_o[:, :3], wrench_o[:, 3:])  # Eq. 4.1

    feet_world = feet_world_all[:, inner]
    contact = contact_w[:, inner]
    corners_local = profile.sole_corners_in_foot()  # (2, 4, 2)
    corners, sole_center, (margin_m, margin_l, margin_x), hull = _support(
        feet_world, corners_local, contact, np.stack([zmp_m, zmp_l, zmp_x]))
    share, cop = np.empty((2, n)), np.empty((2, n, 2))  # the split of kinematics/dynamics.py
    _kernels.contact_split(np.ascontiguousarray(zmp_x), np.ascontiguousarray(feet_world), sole_box(corners_local),
                           sole_center, np.ascontiguousarray(contact).view(np.uint8), share, cop)
    tau_legs = np.ascontiguousarray(tau[:, model.leg_v_index_c].transpose(1, 0, 2))  # (2, n, 6)
    torques = _kernels.leg_torques(pelvis, model._hip_y, frames, tau_legs, wrench_o, share, cop, k)  # each foot's part
    avail = available_torque(profile, dq)
    current = joint_current(profile, torques)
    energy = energy_table(profile, current, torques, dq, options.energy_window_s)

    feet_walk = np.concatenate([pos_w[:, inner], yaw_w[:, inner, None]], axis=2)
    ends_at = np.mod(ends_s, period)
    minima_s, minima_margins = _minima_between_samples(
        np.stack([margin_m, margin_l, margin_x]), time, plan,
        lambda t, ph: _exact_margins(profile, model, plan, t, ph, step))
    warnings, summary = judge(Cycle(
        params=params, profile=profile, options=options, time_s=time, dt_s=dt,
        derivative_step_s=k * dt if exact_grid else step, contact=contact, schedule=schedule,
        phase_end_s=ends_at, phase_end_margins=ends_margins, minimum_s=minima_s, minimum_margins=minima_margins,
        margin_multimass=margin_m, margin_lipm=margin_l, margin_exact=margin_x, joint_angles=q[:, inner],
        joint_velocities=dq, joint_limit_excess=excess[:, inner], joint_torques=torques, available_torque=avail,
        double_support_slip_m=ds_slip, double_support_slip_index=ds_slip_i, sole_corners=corners,
        lift_m=feet_walk[..., 2], raw_lift=feet.raw_lift[:, one], walk_start=walk[k], walk_end=walk[k + n],
        com=com, energy=energy,
    ))
    return GaitResult(
        params=params, options=options, profile_name=profile.name, time_s=time, dt_s=dt, contact=contact,
        stance=stance_w[inner], feet_in_walk=feet_walk, feet_in_world=feet_world,
        walk_in_world=walk[inner], pelvis_in_world=pelvis[inner], foot_pose_in_hip=poses[:, inner],
        joint_angles=q[:, inner], joint_velocities=dq, joint_accelerations=ddq, joint_limit_excess=excess[:, inner],
        leg_frames_in_hip=frames[:, inner], body_positions=bodies[inner], body_accelerations=body_acc,
        body_masses=masses, com=com,
        com_acceleration=com_acc, zmp_lipm=zmp_l, zmp_multimass=zmp_m, zmp_exact=zmp_x, support_hull=hull,
        margin_lipm=margin_l, margin_multimass=margin_m, margin_exact=margin_x, ground_force=force,
        contact_share=share, contact_cop=cop, phase_end_s=ends_at, phase_end_margins=ends_margins,
        minimum_s=minima_s, minimum_margins=minima_margins,
        joint_torques=torques, available_torque=avail, joint_current=current,
        energy=energy, summary=summary, warnings=warnings, _hip_y=tuple(model._hip_y),
        _footprint_args=(plan, time, feet_world, corners_local),
    )


def _walk_cycle(plan: WalkPlan, feet: FeetTrajectory, times_s: np.ndarray, k: int, n: int):
    """The walking frame over the window (the law of gait/world.py) and what follows from it:
    walk (m, 3), feet_world (2, m, 4), stance (m,), (worst double-support slip over samples
    0..n-1 [m], its sample)."""
    pos_w = feet.position_in_walk
    planar = np.concatenate([pos_w[..., :2], feet.yaw_in_walk[..., None]], axis=2)
    walk = plan.walk_at(times_s, feet_in_walk=planar)
    feet_xy_yaw = planar_compose(walk[None], planar)
    feet_world = np.concatenate([feet_xy_yaw[..., :2], pos_w[..., 2:3], feet_xy_yaw[..., 2:3]], axis=2)
    slip = plan.double_support_slip(times_s[k:k + n], planar[:, k:k + n])
    worst = int(np.argmax(slip))
    return walk, np.ascontiguousarray(feet_world), plan.stance_at(times_s), (float(slip[worst]), worst)


def _stencil_samples(contact_w: np.ndarray, stance: np.ndarray, k: int, exact_grid: bool) -> np.ndarray:
    """The samples (indices of 0..n-1) whose +/- k window difference straddles a contact change,
    or all when the grid cannot give the step (``exact_grid`` False); only with a foot down."""
    n = stance.shape[0]
    if not exact_grid:
        straddles = np.ones(n, dtype=bool)
    else:
        change = np.concatenate([[0], np.cumsum((contact_w[:, 1:] != contact_w[:, :-1]).any(axis=0))])
        straddles = change[2 * k:2 * k + n] - change[:n] > 0  # a change between window samples i .. i + 2k
    return np.flatnonzero(straddles & (stance >= 0))


def _phase_ends(schedule: ContactSchedule, plan: WalkPlan) -> tuple[np.ndarray, np.ndarray]:
    """Both ends of every contact piece with a foot down, each under the law of the phase it
    belongs to (the limit from inside the phase): times (E,) [s] and the plan's phase (E,)."""
    keep = schedule.down.any(axis=1)
    times = np.stack([schedule.start_s[keep], schedule.end_s[keep]], axis=1).ravel()
    phase = np.repeat(plan.phase_of((schedule.start_s[keep] + schedule.end_s[keep]) / 2)[0], 2)
    return times, phase


def _exact_margins(profile: RobotProfile, model: RobotModel, plan: WalkPlan, times_s: np.ndarray,
                   phase: np.ndarray, step_s: float) -> np.ndarray:
    """(3, Q) multi-mass, LIPM and exact margins [m] at ``times_s`` under each ``phase``'s law."""
    st = stencil_states(profile, model, plan, times_s, phase, step_s)
    return _stencil_margins(st, profile, plan.down[phase].T, slice(None))


def _stencil_margins(st, profile: RobotProfile, down: np.ndarray, part: slice) -> np.ndarray:
    """(3, Q) the three margins [m] of the stencil states ``st`` in ``part``, ``down`` (2, Q)."""
    return _support(st.feet_world[:, part], profile.sole_corners_in_foot(), down,
                    np.stack([st.zmp_multimass[part], st.zmp_lipm[part], st.zmp_exact[part]]))[2]


#: local minima of each margin refined between samples, the lowest first; a minimum whose
#: parabola through its samples promises less than MINIMUM_GAIN_M below its sample is left
#: at the sample (at 100 Hz most are: the refinement costs a stencil evaluation)
MINIMA_PER_MARGIN, MINIMUM_GAIN_M = 2, 1e-4


def _minima_between_samples(margins: np.ndarray, time: np.ndarray, plan: WalkPlan, evaluate):
    """The margins' lowest local minima on the grid, moved to where they really are between the
    samples by one parabolic step, evaluated exactly there (``evaluate`` (times, phases) ->
    (3, Q), the stencil). Only a minimum whose two neighbours lie in its own contact phase is
    refined (one at a phase end is evaluated there already). Returns the instants (R,) [s] and
    all three margins there (3, R); a refined point that is worse than its sample is harmless:
    the summary takes the least of all."""
    n = time.shape[0]
    phase = plan.phase_of(time)[0]
    prev, nxt = np.roll(np.arange(n), 1), np.roll(np.arange(n), -1)
    same = (phase[prev] == phase) & (phase[nxt] == phase) & plan.down[phase].any(axis=1)
    picked, which = [], []
    for r, row in enumerate(margins):
        local = np.flatnonzero(same & (row <= row[prev]) & (row < row[nxt]) & np.isfinite(row))
        lowest = local[np.argsort(row[local])][:MINIMA_PER_MARGIN].tolist()
        picked += lowest
        which += [r] * len(lowest)
    centre, which = np.array(picked, dtype=np.int64), np.array(which, dtype=np.int64)
    f = np.stack([margins[which, prev[centre]], margins[which, centre], margins[which, nxt[centre]]], axis=1)
    curvature = f[:, 0] - 2 * f[:, 1] + f[:, 2]  # > 0 at a strict minimum
    gain = (f[:, 2] - f[:, 0]) ** 2 / (8 * np.where(curvature > 0, curvature, np.inf))
    keep = gain > MINIMUM_GAIN_M
    if not keep.any():
        return np.empty(0), np.empty((3, 0))
    centre, f = centre[keep], f[keep]
    dt = time[1] - time[0]
    pts_t = np.stack([time[centre] - dt, time[centre], time[centre] + dt], axis=1)  # (R, 3)
    t_new = np.clip(parabola_vertex(pts_t, f), pts_t[:, 0], pts_t[:, 2])
    return np.mod(t_new, plan.period_s), evaluate(t_new, phase[centre])


def parabola_vertex(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(R,) the abscissa of the vertex of the parabola through three points (R, 3) each
    (the middle one when they are collinear)."""
    (t0, t1, t2), (f0, f1, f2) = t.T, f.T
    num = (t1 - t0) ** 2 * (f1 - f2) - (t1 - t2) ** 2 * (f1 - f0)
    den = (t1 - t0) * (f1 - f2) - (t1 - t2) * (f1 - f0)
    ok = np.abs(den) > 1e-300
    return np.where(ok, t1 - 0.5 * num / np.where(ok, den, 1.0), t1)


def _pelvis_and_foot_poses(walk: np.ndarray, feet: FeetTrajectory, params: GaitParams, hip_y: np.ndarray):
    """Pelvis in the world, W o (0, 0, hip_height) o Ry(torso_pitch), (m, 4, 4), and each foot
    in its hip frame 0, (2, m, 4, 4) (compiled :func:`gait.world.pelvis_and_foot_poses`)."""
    m = walk.shape[0]
    pelvis = np.empty((m, 4, 4))
    poses = np.empty((2, m, 4, 4))
    _kernels.pelvis_and_foot_poses(np.ascontiguousarray(walk), np.ascontiguousarray(feet.position_in_walk),
                                   np.ascontiguousarray(feet.yaw_in_walk), params.hip_height, params.torso_pitch,
                                   hip_y, pelvis, poses)
    return pelvis, poses


def _rnea_inputs(model: RobotModel, pelvis: np.ndarray, yaw: np.ndarray, torso_pitch: float, q: np.ndarray, k: int,
                 dt: float):
    """Pinocchio's (q, v, a) and the joint speeds and accelerations (2, n, 6) over samples
    0..n-1 of a window padded by k samples."""
    if (model.model.nq, model.model.nv) != (19, 18):
        raise RuntimeError(f"the compiled RNEA inputs assume a free flyer and 12 leg joints (nq 19, nv 18), "
                           f"not nq {model.model.nq}, nv {model.model.nv}")
    return _kernels.rnea_inputs(pelvis, np.ascontiguousarray(yaw), torso_pitch, q, model.leg_q_index_c,
                                model.leg_v_index_c, k, dt)


def _support(feet_world: np.ndarray, corners_local: np.ndarray, contact: np.ndarray, zmps: np.ndarray):
    """Soles in the world and the support polygon (``corners_local`` (2, 4, 2): each leg's sole
    in its foot frame): corners (2, n, 4, 2), sole centres (2, n, 2),
    the signed margins (3, n) [m] of the (3, n, 2) ZMPs, and the hull (n, 8, 2)."""
    n = feet_world.shape[1]
    corners = np.empty((2, n, 4, 2))
    sole_center = np.empty((2, n, 2))
    _kernels.sole_corners(np.ascontiguousarray(feet_world), corners_local, corners, sole_center)
    margins = np.empty((3, n))
    hull = np.empty((n, 8, 2))
    _kernels.support_margins(corners, np.ascontiguousarray(contact).view(np.uint8), zmps, margins, hull)
    return corners, sole_center, margins, hull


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
