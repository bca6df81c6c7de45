"""The physics verdict of a set: does the bridge's MuJoCo robot walk it, how well, and how
surely; and how the walk it does compares with the analysis's plan.

Stage 1 (:func:`simulate`): the nominal robot walks the set from stand through the entry the
engine plays (``hardware/played_goals.py``), then ``walk_s`` of the set alone. It walked or
fell (when, how); its distance and heading against the plan's speed and turn rate over the
same time; its measured centre of pressure and COM against the predicted ZMP and COM; its
peak torques and currents against the predicted ones.

Stage 2 (:func:`robustness`): the same rollout under the standard disturbance set
(:func:`standard_disturbances`): sole friction +/- 30 %, every mass +/- 10 %, a servo latency
of one and two ticks, the robot joining the gait mid-way (the model variations), and lateral
and sagittal pushes at four phases. The verdict has three values (:func:`verdict`):

- ``walks_robustly``: it walks, and still walks under every model variation;
- ``marginal``: the outcome flips with a model variation or the start;
- ``falls``: it falls, and falls under every model variation too.

The pushes do not decide the verdict; they give "survives k of n" over the whole set.

Comparing with the plan. The analysis's world frame and the physics robot's differ by where
the robot has drifted to, so each walked cycle is compared after the rigid 2-D motion (a
rotation and a translation, Kabsch's least squares) that best lays the plan's stance feet on
the measured ones over that cycle. The residual is what the plan predicts wrongly, not drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..gait.analysis import GaitResult
from ..gait.compliance import compliant_zmp
from ..gait.params import GaitParams
from .backends.mujoco_model import servo_joint_model
from .engine import EngineConfig
from .physics_rollout import NOMINAL, Join, PhysicsRobot, Trace, Variant
from .played_goals import PlayedGoals, played_goals
from .ramp_plan import RampPlan
from .staged_set import StagedSet

VERDICTS = ("walks_robustly", "marginal", "falls")


@dataclass(frozen=True)
class SimulationOptions:
    """walk_s: simulated time of the set alone after its ramps [s] (the issue's 10 s).
    engine: the ramps, tick rate and speed clamp (the bridge's ``EngineConfig``).
    push_n_s: the standard pushes' impulse [N s] (3 N s on CHARLI-2's 12.1 kg: 0.25 m/s).
    compare_cycles: the last walked cycles compared with the plan."""

    walk_s: float = 10.0
    engine: EngineConfig = field(default_factory=EngineConfig)
    push_n_s: float = 3.0
    compare_cycles: int = 3

    def __post_init__(self):
        for key, ok in (("walk_s", math.isfinite(self.walk_s) and 0 < self.walk_s <= 120),
                        ("push_n_s", math.isfinite(self.push_n_s) and 0 <= self.push_n_s <= 50),
                        ("compare_cycles", 1 <= self.compare_cycles <= 20)):
            if not ok:
                raise ValueError(f"{key}: {getattr(self, key)!r} is out of range")


@dataclass(frozen=True, eq=False)
class PlanComparison:
    """The measured walk against the plan over the compared cycles, in the plan's frame.

    cop_rms_m: RMS distance of the measured COP from each predicted ZMP ({"multimass",
    "lipm", "exact"}: Eqs. 4.3, 4.5, 4.1), over the samples with a foot loaded. com_rms_m: of
    the measured COM from the predicted one (x, y). cop_path_m (K, 2) and com_path_m (K, 3):
    the measured paths of the last cycle, in the plan's world frame, to draw beside the plan.
    fit_rms_m: how well the stance feet were laid on the plan (the alignment's own residual).
    """

    cop_rms_m: dict  # by ZMP: multimass, lipm, exact and, with the stiffness, multimass_compliant
    com_rms_m: float
    fit_rms_m: float
    cop_path_m: np.ndarray
    com_path_m: np.ndarray
    #: the multi-mass ZMP's RMS split by the plan's support: {"single", "double"} [m]; the
    #: double support is where the two part most (the load passes between the soles)
    cop_rms_by_support_m: dict = field(default_factory=dict)

    @property
    def closest_zmp(self) -> str:
        return min(self.cop_rms_m, key=self.cop_rms_m.get)

    def to_dict(self, paths: bool = True) -> dict:
        out = {"cop_rms_m": self.cop_rms_m, "closest_zmp": self.closest_zmp, "com_rms_m": self.com_rms_m,
               "fit_rms_m": self.fit_rms_m, "cop_rms_by_support_m": self.cop_rms_by_support_m}
        if paths:
            out["cop_path_m"] = self.cop_path_m
            out["com_path_m"] = self.com_path_m
        return out


@dataclass(frozen=True, eq=False)
class PhysicsResult:
    """Stage 1: the nominal rollout and what it says (see the module doc)."""

    walked: bool
    fell_at_s: float | None  # from the start command [s]
    fall_kind: str | None
    fell_in: str | None  # "entry", "ramp" or "walk": which part of the start it fell in
    simulated_s: float  # how far it got [s]
    walk_started_s: float  # when the set alone began (its ramps over) [s]
    distance_m: float  # pelvis travel along the starting heading over the walk [m]
    lateral_m: float  # pelvis travel to the left of it [m]
    planned_distance_m: float
    planned_lateral_m: float
    heading_drift_rad: float  # measured turn less the planned turn over the walk [rad]
    peak_torque_nm: np.ndarray  # (2, 6) measured over the walk
    predicted_peak_torque_nm: np.ndarray | None  # (2, 6) the analysis's, over a cycle
    peak_current_a: np.ndarray  # (2, 6) measured
    predicted_peak_current_a: np.ndarray | None
    comparison: PlanComparison | None
    trace: Trace = field(repr=False)

    def to_dict(self, paths: bool = True) -> dict:
        from ..gait.jsonable import to_jsonable

        d = {k: getattr(self, k) for k in (
            "walked", "fell_at_s", "fall_kind", "fell_in", "simulated_s", "walk_started_s", "distance_m", "lateral_m",
            "planned_distance_m", "planned_lateral_m", "heading_drift_rad", "peak_torque_nm",
            "predicted_peak_torque_nm", "peak_current_a", "predicted_peak_current_a")}
        d["comparison"] = None if self.comparison is None else self.comparison.to_dict(paths)
        return to_jsonable(d)


@dataclass(frozen=True)
class Outcome:
    """One disturbance's rollout: walked, or fell (when, how)."""

    name: str
    kind: str  # "model" (decides the verdict) or "push" (counts in k of n)
    walked: bool
    fell_at_s: float | None
    fall_kind: str | None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Robustness:
    """Stage 2: the standard disturbance set's outcomes; ``survived`` of ``total``."""

    outcomes: tuple[Outcome, ...]

    @property
    def survived(self) -> int:
        return sum(o.walked for o in self.outcomes)

    @property
    def total(self) -> int:
        return len(self.outcomes)

    def broken_by(self) -> list[str]:
        return [o.name for o in self.outcomes if not o.walked]

    def to_dict(self) -> dict:
        return {"survived": self.survived, "total": self.total, "broken_by": self.broken_by(),
                "outcomes": [o.to_dict() for o in self.outcomes]}


@dataclass(frozen=True)
class Verdict:
    """The physics verdict: one of :data:`VERDICTS` (None while stage 2 has not run), what
    decides it, and whether the nominal robot walked (stage 1; None: not known)."""

    value: str | None
    reasons: tuple[str, ...]
    walked: bool | None = None

    def to_dict(self) -> dict:
        return {"value": self.value, "reasons": list(self.reasons), "walked": self.walked}


def staged_of(params: GaitParams, version: str = "physics") -> StagedSet:
    return StagedSet.of(params, version)


def ramp_time_s(played: PlayedGoals) -> float:
    return played.steady_from / played.rate_hz


def play(robot: PhysicsRobot, params: GaitParams, options: SimulationOptions, entry: bool = True) -> PlayedGoals:
    """The engine's goals for ``params``: its ramps, then ``walk_s`` of the set alone."""
    config = options.engine if entry else replace(options.engine, entry_cycles=0.0)
    return played_goals(robot.profile, staged_of(params), RampPlan.of(config), config.rate_hz, options.walk_s,
                        config.speed_limit_fraction, after_ramps=True)


def simulate(robot: PhysicsRobot, params: GaitParams, plan: GaitResult | None = None,
             options: SimulationOptions | None = None, cancelled=None) -> PhysicsResult:
    """Stage 1 (module doc). ``plan``: the analysis of the same set (for the comparisons)."""
    options = options or SimulationOptions()
    played = play(robot, params, options)
    trace = robot.rollout(played, (NOMINAL,), cancelled)[0]
    return result_of(robot, played, trace, plan, options)


def result_of(robot: PhysicsRobot, played: PlayedGoals, trace: Trace, plan: GaitResult | None,
              options: SimulationOptions) -> PhysicsResult:
    """What a nominal :class:`Trace` says, against the plan."""
    t0 = ramp_time_s(played)
    walk = trace.time_s >= t0 - 1e-9
    fell_in = None
    if not trace.walked:
        entry_end = _entry_end_s(played)
        fell_in = "entry" if trace.fallen_at_s < entry_end else "ramp" if trace.fallen_at_s < t0 else "walk"
    start = int(np.argmax(walk)) if walk.any() else None
    if start is not None and walk.sum() > 1:
        p0, p1 = trace.pelvis_m[start, :2], trace.pelvis_m[-1, :2]
        yaw = _yaw(trace.torso_quat_wxyz[[start, -1]])
        heading = yaw[0]
        d = p1 - p0
        distance = float(d[0] * math.cos(heading) + d[1] * math.sin(heading))
        lateral = float(-d[0] * math.sin(heading) + d[1] * math.cos(heading))
        turned = float(np.unwrap(_yaw(trace.torso_quat_wxyz[start:]))[-1] - yaw[0])
        span = float(trace.time_s[-1] - trace.time_s[start])
        peak = np.abs(trace.torque_peak_nm[walk]).max(axis=0)
        current = _current(robot.profile, np.abs(trace.torque_nm[walk]).max(axis=0))
    else:
        distance = lateral = turned = span = float("nan")
        peak = np.abs(trace.torque_peak_nm).max(axis=0) if trace.time_s.size else np.full((2, 6), np.nan)
        current = _current(robot.profile, peak)
    if plan is not None:
        s = plan.summary
        planned_distance, planned_lateral = s.forward_speed_m_s * span, s.lateral_speed_m_s * span
        drift = turned - s.turn_rate_rad_s * span
        predicted_torque = np.abs(plan.joint_torques).max(axis=1)
        predicted_current = np.abs(plan.joint_current).max(axis=1)
        stiffness = servo_joint_model(robot.profile, robot.settings.model).kp_nm_per_rad
        comparison = compare_with_plan(played, trace, plan, options.compare_cycles, robot.profile,
                                       stiffness) if trace.walked else None
    else:
        planned_distance = planned_lateral = drift = float("nan")
        predicted_torque = predicted_current = None
        comparison = None
    return PhysicsResult(
        walked=trace.walked, fell_at_s=trace.fallen_at_s, fall_kind=trace.fall_kind, fell_in=fell_in,
        simulated_s=float(trace.time_s[-1]) if trace.time_s.size else 0.0, walk_started_s=float(t0),
        distance_m=distance, lateral_m=lateral, planned_distance_m=float(planned_distance),
        planned_lateral_m=float(planned_lateral), heading_drift_rad=float(drift), peak_torque_nm=peak,
        predicted_peak_torque_nm=predicted_torque, peak_current_a=current, predicted_peak_current_a=predicted_current,
        comparison=comparison, trace=trace)


def _entry_end_s(played: PlayedGoals) -> float:
    """When the entry sway is fully in (the stand weight reaches 0) [s]."""
    gone = np.nonzero(played.weights[:, 0] <= 0.0)[0]
    return float(gone[0] / played.rate_hz) if gone.size else 0.0


def _current(profile, torque_nm: np.ndarray) -> np.ndarray:
    """``kinematics.actuators.joint_current`` of a (2, 6) torque: standby + |tau| / (r k_t), n servos."""
    from ..kinematics.actuators import joint_current

    return joint_current(profile, torque_nm)


def _yaw(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def compare_with_plan(played: PlayedGoals, trace: Trace, plan: GaitResult, cycles: int, profile=None,
                      stiffness_nm_per_rad: np.ndarray | None = None,
                      cop_cutoff_hz: float | None = None) -> PlanComparison | None:
    """The last ``cycles`` whole cycles walked against the plan (module doc), or None if the
    walk was shorter than one cycle. With the joints' ``stiffness_nm_per_rad`` (and the
    ``profile``) the compliant multi-mass ZMP (``gait/compliance.py``) is compared too. With
    ``cop_cutoff_hz`` the difference of the measured COP from each ZMP over the compared cycles
    is low-passed there first (:func:`lowpass_path`), which filters both paths alike: how much
    of it is slower than that."""
    steady = np.arange(played.steady_from, trace.time_s.shape[0] + 1)  # tick indices of the set alone
    if steady.size < 2:
        return None
    phase = played.phase_cycles[steady]
    rows = steady - 1  # trace row k holds the end of tick k + 1
    whole = np.floor(phase)
    last = whole.max() - 1  # the last complete cycle
    chosen = (whole > last - cycles) & (whole <= last)
    if not chosen.any():
        return None
    period = plan.summary.period_s
    t_plan = (phase % 1.0) * period
    zmps = {name: getattr(plan, f"zmp_{name}") for name in ("multimass", "lipm", "exact")}
    if stiffness_nm_per_rad is not None:
        zmps["multimass_compliant"] = compliant_zmp(plan, profile, stiffness_nm_per_rad)
    predicted = {name: _periodic(plan.time_s, z, period, t_plan) for name, z in zmps.items()}
    feet_plan = np.stack([_periodic(plan.time_s, plan.feet_in_world[leg, :, :2], period, t_plan) for leg in (0, 1)], 1)
    contact_plan = np.stack([_periodic(plan.time_s, plan.contact[leg].astype(float)[:, None], period, t_plan)[:, 0]
                             for leg in (0, 1)], 1) > 0.5
    com_plan = _periodic(plan.time_s, plan.com, period, t_plan)
    cop_err = {name: [] for name in predicted}
    com_err, fit_err, cop_path, com_path, single, times = [], [], None, None, [], []
    for c in np.unique(whole[chosen]):
        sel = np.nonzero(whole == c)[0]
        r = rows[sel]
        stance = contact_plan[sel]
        src = feet_plan[sel][stance]
        dst = trace.foot_m[r][:, :, :2][stance]
        rot, shift = _rigid_2d(src, dst)
        fit_err.append(dst - (src @ rot.T + shift))
        cop = trace.cop_m[r]
        for name, z in predicted.items():
            cop_err[name].append(cop - (z[sel] @ rot.T + shift))  # NaN where no foot is loaded
        single.append(stance.sum(axis=1) == 1)
        times.append(trace.time_s[r])
        com_xy = com_plan[sel][:, :2] @ rot.T + shift
        com_err.append(trace.com_m[r][:, :2] - com_xy)
        # the measured paths in the plan's frame: the inverse motion
        cop_path = (cop - shift) @ rot
        com_path = np.column_stack([(trace.com_m[r][:, :2] - shift) @ rot, trace.com_m[r][:, 2]])
    cop_err = {name: np.concatenate(e) for name, e in cop_err.items()}
    loaded = np.isfinite(cop_err["multimass"][:, 0])
    if cop_cutoff_hz is not None:  # filtering the difference filters both paths alike; whole cycles: it wraps
        cop_err = {name: lowpass_path(np.concatenate(times), e, cop_cutoff_hz) for name, e in cop_err.items()}
    rms = {name: _rms(e[loaded]) for name, e in cop_err.items()}
    mm, one = cop_err["multimass"][loaded], np.concatenate(single)[loaded]
    by_support = {"single": _rms(mm[one]), "double": _rms(mm[~one])}
    return PlanComparison(rms, _rms(np.concatenate(com_err)), _rms(np.concatenate(fit_err)), cop_path, com_path,
                          by_support)


def lowpass_path(time_s: np.ndarray, path: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """(K, D) ``path`` sampled at the evenly spaced ``time_s`` with every frequency above
    ``cutoff_hz`` removed (an ideal FFT filter). NaN rows (no foot loaded) are bridged
    linearly first; each column's straight line from its first to its last sample is taken
    out before the transform and put back after (a walk moves on: its ends do not wrap)."""
    t = np.asarray(time_s, dtype=float)
    out = np.empty(path.shape, dtype=float)
    k = np.arange(t.shape[0])
    f = np.fft.rfftfreq(t.shape[0], float(np.median(np.diff(t)))) if t.shape[0] > 1 else np.zeros(1)
    for j in range(path.shape[1]):
        ok = np.isfinite(path[:, j])
        x = np.interp(k, k[ok], path[ok, j]) if ok.any() else np.zeros(t.shape[0])
        line = x[0] + (x[-1] - x[0]) * (k / max(k[-1], 1))
        spectrum = np.fft.rfft(x - line)
        spectrum[f > cutoff_hz] = 0.0
        out[:, j] = np.fft.irfft(spectrum, n=t.shape[0]) + line
    return out


def _rms(d: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1)))) if d.size else float("nan")


def _periodic(t: np.ndarray, values: np.ndarray, period: float, at: np.ndarray) -> np.ndarray:
    """(K, D) linear interpolation of a cycle's samples (n,) x (n, D), wrapping at ``period``."""
    tt = np.concatenate([t, [t[0] + period]])
    vv = np.concatenate([values, values[:1]])
    return np.column_stack([np.interp(at, tt, vv[:, j]) for j in range(vv.shape[1])])


def _rigid_2d(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (2, 2) and shift (2,) minimising |R src + s - dst|^2 (Kabsch, no reflection)."""
    if src.shape[0] < 2:
        return np.eye(2), (dst.mean(axis=0) - src.mean(axis=0)) if src.size else np.zeros(2)
    a, b = src.mean(axis=0), dst.mean(axis=0)
    h = (src - a).T @ (dst - b)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, d]) @ u.T
    return rot, b - rot @ a


def standard_disturbances(params: GaitParams, played: PlayedGoals, push_n_s: float) -> tuple[Variant, ...]:
    """The model variations (friction, mass, latency) and four pushes: forward at phase 0,
    to the left at 0.25, backward at 0.5 and to the right at 0.75 of the second cycle of the
    walk (world axes: the robot starts facing +x)."""
    variants = [Variant("friction -30 %", friction_scale=0.7), Variant("friction +30 %", friction_scale=1.3),
                Variant("mass -10 %", mass_scale=0.9), Variant("mass +10 %", mass_scale=1.1),
                Variant("latency 1 tick", latency_ticks=1), Variant("latency 2 ticks", latency_ticks=2)]
    period = 1.0 / params.frequency
    t_walk = ramp_time_s(played) + period
    for frac, name, j in ((0.0, "push forward", (1, 0)), (0.25, "push left", (0, 1)),
                          (0.5, "push backward", (-1, 0)), (0.75, "push right", (0, -1))):
        variants.append(Variant(f"{name} at phase {frac:g}", push_n_s=(push_n_s * j[0], push_n_s * j[1], 0.0),
                                push_at_s=t_walk + frac * period))
    return tuple(variants)


def robustness(robot: PhysicsRobot, params: GaitParams, plan: GaitResult, options: SimulationOptions | None = None,
               cancelled=None) -> Robustness:
    """Stage 2 (module doc): every disturbance of the standard set from stand, and the
    nominal robot joining the gait mid-way (:func:`join_mid_gait`)."""
    options = options or SimulationOptions()
    played = play(robot, params, options)
    variants = standard_disturbances(params, played, options.push_n_s)
    traces = robot.rollout(played, variants, cancelled)
    outcomes = [Outcome(t.variant.name, "push" if any(t.variant.push_n_s) else "model", t.walked, t.fallen_at_s,
                        t.fall_kind) for t in traces]
    joined = robot.rollout(played, (NOMINAL,), cancelled, join_mid_gait(robot, played, plan))[0]
    outcomes.append(Outcome("joining mid-gait", "model", joined.walked, joined.fallen_at_s, joined.fall_kind))
    return Robustness(tuple(outcomes))


def join_mid_gait(robot: PhysicsRobot, played: PlayedGoals, plan: GaitResult) -> Join:
    """The robot already walking at the first tick of the set alone: joints at their
    goals and rates, the pelvis in the plan's attitude and at its velocity (Eq. 2.9's world of
    the analysis, at the same phase), feet on the floor. The start the entry would not have."""
    tick = min(played.steady_from, played.goal_rad.shape[0] - 2)  # the first tick of the set alone
    t = (played.phase_cycles[tick] % 1.0) * plan.summary.period_s
    pelvis = plan.pelvis_in_world
    i = int(round(t / plan.dt_s)) % pelvis.shape[0]
    j = (i + 1) % pelvis.shape[0]
    h = -1 if i == 0 else i - 1
    velocity = (pelvis[j, :3, 3] - pelvis[h, :3, 3]) / (2 * plan.dt_s)
    if i == 0 or j == 0:  # across the cycle's wrap the plan's world has moved on by a stride
        velocity = np.array([plan.summary.forward_speed_m_s, plan.summary.lateral_speed_m_s, 0.0])
    state = robot.state_in_motion(played, tick, pelvis[i, :3, :3], velocity, plan.summary.turn_rate_rad_s)
    return Join(tick, state)


def verdict(result: PhysicsResult, robust: Robustness | None = None) -> Verdict:
    """The three-valued verdict (module doc) and its reasons; value None before stage 2."""
    if result.walked:
        first = f"walks {result.simulated_s - result.walk_started_s:.1f} s after its ramps"
    else:
        first = f"falls at {result.fell_at_s:.2f} s ({result.fall_kind}, during the {result.fell_in})"
    if robust is None:
        return Verdict(None, (first, "robustness not yet run"), result.walked)
    model = [o for o in robust.outcomes if o.kind == "model"]
    flipped = [o.name for o in model if o.walked != result.walked]
    count = f"survives {robust.survived} of {robust.total} disturbances"
    if flipped:
        how = "falls" if result.walked else "walks"
        return Verdict("marginal", (first, f"but {how} with {', '.join(flipped)}", count), result.walked)
    if result.walked:
        return Verdict("walks_robustly", (first, "and under every model variation", count), True)
    return Verdict("falls", (first, "and under every model variation", count), False)


@dataclass(frozen=True, eq=False)
class Judgement:
    """A set judged both ways: the analysis (``plan``), stage 1, stage 2 (None when not run),
    the physics verdict and the bridge gate's decision under the physics policy (None before
    stage 2: the gate needs the three-valued verdict)."""

    plan: GaitResult
    result: PhysicsResult
    robust: Robustness | None
    verdict: Verdict
    gate: object | None  # push_gate.GateDecision

    def to_dict(self, paths: bool = True) -> dict:
        from ..gait.jsonable import to_jsonable

        s = self.plan.summary
        return to_jsonable({
            "analytic": {"ok": s.ok, "stable": s.stable, "feasible": s.feasible, "reasons": list(s.reasons),
                         "support_exchange": s.support_exchange},
            "result": self.result.to_dict(paths),
            "robustness": None if self.robust is None else self.robust.to_dict(),
            "verdict": self.verdict.to_dict(),
            "gate": None if self.gate is None else self.gate.to_dict(),
            "agree": agreement(s.ok, self.verdict),
        })


def agreement(analytic_ok: bool, physics: Verdict) -> str | None:
    """"agree", "disagree" or None (physics not yet three-valued): an analytically ok set
    agrees with "walks_robustly", a not-ok one with "falls"; "marginal" agrees with neither."""
    if physics.value is None:
        return None
    return "agree" if (analytic_ok and physics.value == "walks_robustly") or \
        (not analytic_ok and physics.value == "falls") else "disagree"


def judge(robot: PhysicsRobot, params: GaitParams, plan: GaitResult, options: SimulationOptions | None = None,
          stage2: bool = True, cancelled=None) -> Judgement:
    """Stage 1, then (``stage2``) stage 2, the verdict and the gate: what ``analyze --physics``,
    POST /api/simulate and the dashboard's physics worker all report."""
    from .push_gate import decide, findings_of

    options = options or SimulationOptions()
    result = simulate(robot, params, plan, options, cancelled)
    if not stage2:
        return Judgement(plan, result, None, verdict(result), None)
    robust = robustness(robot, params, plan, options, cancelled)
    judged = verdict(result, robust)
    return Judgement(plan, result, robust, judged, decide(findings_of(plan), "physics", judged))


__all__ = ["VERDICTS", "Judgement", "judge", "agreement", "SimulationOptions", "PhysicsResult", "PlanComparison", "Robustness", "Outcome", "Verdict",
           "simulate", "robustness", "verdict", "standard_disturbances", "compare_with_plan", "play", "join_mid_gait",
           "lowpass_path"]
