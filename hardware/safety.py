"""Validation of a pushed parameter set before the robot may walk it.

The bridge re-validates every set with the same :func:`gaitdeck.gait.analysis.analyze` the
dashboard previews (IK over the whole cycle, joint angle / speed / torque limits, the ZMP
margin against the support polygon, double-support conflict, foot collision), whatever the
dashboard said: a set is accepted only if its summary is ``ok`` and its minimum multi-mass ZMP
margin (Eq. 4.3) is at least the bridge's threshold. Its stand pose is analysed too, and so is
its entry sway (:func:`gait.player.sway_params`: the sway alone, feet flat), which the robot
plays in full when it starts from stand before the steps blend in.

The transitions the engine will play are checked as well, from where it will really start
(:meth:`Engine.transition_origin`): while walking, the ramp from the blend at the cycle
boundary where the set would apply; the start from the stand pose the robot holds (or a stop
returns it to): the sway-in from that pose, then the steps blended in (the ramps of
``ramp_plan.RampPlan.start``, which the engine plays); a restart from the set's own stand
pose; and the stand-down from the set. Any of those ramps can be cut short: a stop stands the robot down at the next cycle boundary,
a lost heartbeat at the next half-cycle one, from the blend walked there (``Engine._boundaries``),
so the stand-down from every half-cycle boundary inside each ramp is checked too. Their goals
are generated at the loop rate, with the engine's phase sequence, and must stay within reach,
inside the joint limits and under the servos' speed. The ZMP of a blend itself is not analysed
(only the sets it blends are): a blend of two stable sets is not proven stable, so ramps are
kept slow (2 cycles by default); nor is that of a stand-down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..gait.analysis import AnalysisOptions, analyze, coerce_params
from ..gait.errors import ParamsError
from ..gait.params import GaitParams
from ..kinematics.errors import GaitdeckError, UnreachablePoseError
from ..kinematics.profile import JOINTS, LEGS, RobotProfile
from .push_gate import EXCUSABLE, POLICIES, Finding, decide, findings_of
from .staged_set import StagedSet, TransitionOrigin
from ..gait.player import CompiledGait, Mixture, hip_y_of, joint_goals, stand_params, sway_params
from .engine import EngineConfig
from .ramp_plan import Ramp, RampPlan


@dataclass(frozen=True)
class SafetyConfig:
    """What a set must meet to be walked (SI units). How the engine moves into it (its rate
    and ramp lengths) is the engine's own config, passed beside this one. ``gate``: the push
    gate's policy (``push_gate.POLICIES``: "analytic", or "physics" with a judge given to
    :func:`validate_push`); ``physics_walk_s``: the physics judge's walk after the ramps [s]."""

    min_zmp_margin_m: float = 0.005  # multi-mass ZMP at least 5 mm inside the support polygon
    #: transition speeds may use this fraction of the servos' no-load speed
    transition_speed_fraction: float = 0.9
    gate: str = "analytic"
    physics_walk_s: float = 10.0

    def __post_init__(self):
        if self.gate not in POLICIES:
            raise ValueError(f"gate: {self.gate!r} is not one of {', '.join(POLICIES)}")
        if not (math.isfinite(self.physics_walk_s) and 0 < self.physics_walk_s <= 60):
            raise ValueError(f"physics_walk_s: {self.physics_walk_s!r} must be in (0, 60] s")


@dataclass
class Verdict:
    """The answer to a push: accepted (with the staged set) or refused with reasons."""

    accepted: bool
    version: str
    reasons: list[str] = field(default_factory=list)
    errors: list[dict] = field(default_factory=list)  # field-located input errors
    summary: dict | None = None
    staged: StagedSet | None = None
    changes: list[dict] = field(default_factory=list)
    #: accepted, but said: what the gate excused and why (push_gate.GateDecision.warnings)
    warnings: list[str] = field(default_factory=list)
    #: the gate: {"policy", "physics": the physics verdict (or None)}
    gate: dict | None = None

    def to_dict(self) -> dict:
        return {"accepted": self.accepted, "version": self.version, "reasons": list(self.reasons),
                "errors": list(self.errors), "summary": self.summary, "changes": list(self.changes),
                "warnings": list(self.warnings), "gate": self.gate}


#: (params, plan GaitResult, stage2) -> physics_verdict.Verdict: stage 2 (the disturbance set) only
#: when ``stage2`` (the gate needs it only for excusable findings: push_gate's module doc)
PhysicsJudge = Callable[[GaitParams, object, bool], object]


def validate_push(params, version: str, profile: RobotProfile, current: TransitionOrigin | Mixture | None = None,
                  config: SafetyConfig | None = None, previous: GaitParams | None = None,
                  engine: EngineConfig | None = None, judge: PhysicsJudge | None = None) -> Verdict:
    """Validate ``params`` (a GaitParams or a document) for the robot; never raises for bad input.

    ``current``: where its ramp will start, :meth:`Engine.transition_origin` (see
    :func:`check_transition` for the older forms). An accepted set carries that origin, so
    the engine can refuse it if its motion changed before the set arrived. ``engine``: the
    config of the engine that will play it (its rate and ramps; the defaults if None).
    ``judge``: the physics verdict of a set, required by the physics gate (``config.gate``):
    the analytic findings then go through :func:`push_gate.decide` with it."""
    config = config or SafetyConfig()
    engine = engine or EngineConfig()
    if config.gate == "physics" and judge is None:
        raise ValueError("judge: the physics gate needs a physics judge")
    try:
        p = coerce_params(params)
    except ParamsError as e:
        return Verdict(False, version, [f"{e.field or 'params'}: {e.reason}"], errors=e.to_dict().get("errors") or [e.to_dict()])
    options = AnalysisOptions(zmp_margin_threshold_m=config.min_zmp_margin_m)
    changes = describe_changes(previous, p) if previous is not None else []
    try:
        result = analyze(p, profile, options)
        stand_result = analyze(stand_params(p), profile, options)
    except ParamsError as e:
        return Verdict(False, version, [f"{e.field or 'params'}: {e.reason}"], errors=[e.to_dict()], changes=changes)
    except UnreachablePoseError as e:
        return Verdict(False, version, [f"unreachable: {e}"], changes=changes)
    summary = result.summary.to_dict()
    findings = findings_of(result) + findings_of(stand_result, "its stand pose")
    sway_torque = None
    if engine.entry_cycles > 0:  # the engine plays the sway alone when it starts from stand
        try:
            sway_result = analyze(sway_params(p), profile, options)
        except UnreachablePoseError as e:
            findings.append(Finding("unreachable", f"unreachable: {e}", "its entry sway"))
        else:
            findings += findings_of(sway_result, "its entry sway")
            sway_torque = sway_result.joint_torques
    origin = current if isinstance(current, TransitionOrigin) else None
    staged = StagedSet.of(p, version, result.joint_torques, stand_result.joint_torques, sway_torque, origin)
    gate = {"policy": config.gate, "physics": None}
    if config.gate == "analytic" or any(f.code not in EXCUSABLE for f in findings):
        decision = decide(findings, "analytic")  # a hard finding refuses whatever physics says
    else:
        try:
            physics = judge(p, result, bool(findings))
        except GaitdeckError as e:  # its ramps leave the reach (the engine would fault), a model error
            return Verdict(False, version, [f"physics cannot walk it: {e}"], summary=summary, changes=changes,
                           gate=gate)
        decision = decide(findings, "physics", physics)
        gate["physics"] = decision.physics
    if decision.accepted:
        transition = check_transition(profile, current, staged, config, engine)
        if transition:
            return Verdict(False, version, transition, summary=summary, changes=changes, gate=gate)
        return Verdict(True, version, [], summary=summary, staged=staged, changes=changes,
                       warnings=list(decision.warnings), gate=gate)
    return Verdict(False, version, list(decision.reasons), summary=summary, changes=changes, gate=gate)


def check_transition(profile: RobotProfile, current: TransitionOrigin | Mixture | None, staged: StagedSet,
                     config: SafetyConfig, engine: EngineConfig | None = None) -> list[str]:
    """Reasons the motion into ``staged`` or its stand-down would be unsafe, each naming the
    transition that fails.

    ``current`` is where the engine will start it: a :class:`TransitionOrigin`
    (:meth:`Engine.transition_origin`: the ramp from its walking blend at its boundary phase,
    the start from its stand pose, and a restart from the set's own stand pose are checked).
    Older forms: None, the robot stands in the set's own stand pose (the bridge's initial set);
    a Mixture, the robot walks that blend and the ramp starts from it at phase 0 (no start from
    stand is checked).

    Every ramp into the set (the sway-in, the sway -> steps ramp, the ramp from the walked
    blend) may be cut short: a stop stands the robot down at the next cycle boundary and a
    lost heartbeat at the next half-cycle boundary, from the blend walked there
    (``Engine._boundaries``), into the set's stand pose over ``stand_ramp_cycles``. Each of
    those stand-downs is checked too, from every half-cycle boundary the ramp crosses, and
    named after it ("the stand-down after a stop 1 cycle into ..."). The ramps are those
    ``engine`` plays (:meth:`RampPlan.of`), their ticks at its rate.
    """
    engine = engine or EngineConfig()
    plan = RampPlan.of(engine)
    checks: list[tuple[str, Ramp, bool]] = []  # (name, the ramp, may a stop cut it short)
    if isinstance(current, Mixture):
        checks.append(("the ramp into this set", plan.apply(current, staged.gait, 0.0), True))
        starts = []
    else:
        starts = [("its own stand pose", staged.stand)]  # after it walked and stopped, a start is from there
        if current is not None:
            if current.walking is not None:
                versions = "+".join(p.version for p in current.walking.parts)
                checks.append((f"the ramp into this set from {versions} at phase {current.phase:g}",
                               plan.apply(current.walking, staged.gait, current.phase), True))
            if current.stand.params != staged.stand.params:
                held = "held" if current.walking is None else "a stop returns to"
                starts.insert(0, (f"the stand pose {held} ({current.stand.version})", current.stand))
    # the start from stand, as the engine plays it (RampPlan.start): from the pose held, the
    # sway alone (feet flat), then the steps; or the gait straight in
    steps = None
    for where, stand in starts:
        ramp = plan.start(stand, staged.sway, staged.gait)
        name = f"the sway-in from {where}" if ramp.then is not None else f"the ramp from {where} into this set"
        checks.append((name, ramp, True))
        steps = ramp.then
    if steps is not None:  # the same whatever the stand pose it came from
        checks.append(("the ramp from its entry sway into its steps", steps, True))
    for at in (0.0, 0.5):  # stand-down from the end of a cycle or of a step (the set fully in)
        checks.append((f"the stand-down from phase {at:g}", plan.stand_down(Mixture.single(staged.gait), staged.stand,
                                                                            at), False))
    # whoever stands the robot down mid-ramp, it goes to the stand pose of the set ramped in
    # (Engine.stand_of_current: the entry and apply ramps make it the walk set)
    return _check_ramps(profile, checks, config, engine, staged.stand)


@dataclass
class _Motion:
    """Goals to generate and judge: ``weights`` (N, P) over ``parts`` at ``phases`` (N,).
    The first ``lead`` samples are the last tick of the ramp a stand-down cuts short (judged
    with its ramp; here only the step from it)."""

    name: str
    parts: tuple
    weights: np.ndarray
    phases: np.ndarray
    lead: int = 0
    boundary: float | None = None  # a stand-down: the phase it starts at

    @classmethod
    def of(cls, name: str, ramp: Ramp, rate_hz: float) -> "_Motion":
        ticks = ramp.ticks(rate_hz)
        return cls(name, ticks.parts, ticks.weights, ticks.phases)


def _check_ramps(profile: RobotProfile, checks: list[tuple[str, Ramp, bool]], config: SafetyConfig,
                 engine: EngineConfig, stand: CompiledGait) -> list[str]:
    """Reasons for the ramps (name, ramp, stoppable) that fail, and for the stand-downs into
    ``stand`` that cut a stoppable one short."""
    plan = RampPlan.of(engine)
    motions = []
    for name, ramp, stoppable in checks:
        motion = _Motion.of(name, ramp, engine.rate_hz)
        motions.append(motion)
        if stoppable:
            motions += _stand_downs(motion, ramp, plan, stand, engine.rate_hz)
    return _judge(profile, motions, config.transition_speed_fraction, engine.dt_s)


def _stand_downs(motion: _Motion, ramp: Ramp, plan: RampPlan, stand: CompiledGait, rate_hz: float) -> list[_Motion]:
    """The stand-downs that may cut ``ramp`` (its ticks in ``motion``) short, as
    Engine._boundaries starts them: at each half-cycle boundary b that a tick of the ramp
    crosses (old < b <= new; a cycle boundary for a stop, any for a lost heartbeat; not the
    boundary the ramp starts on, where a stop stands the robot down from the motion before
    it), from the ramp's blend at b into ``stand`` (:meth:`RampPlan.stand_down`), anchored at
    b and played from that tick's phase ``new`` on. Each starts with the ramp's tick before b
    (``lead``), so the step from the ramp into it is judged too."""
    phases = motion.phases
    out = []
    for h in range(math.floor(2 * phases[0]) + 1, math.floor(2 * phases[-1]) + 1):
        b = h / 2
        k = int(np.searchsorted(phases, b, side="left"))  # the tick crossing b: phases[k - 1] < b <= phases[k]
        down = plan.stand_down(ramp.mix_at(b), stand, b).ticks(rate_hz, first_phase=float(phases[k]))
        parts = motion.parts + tuple(p for p in down.parts if p not in motion.parts)
        weights = np.zeros((1 + len(down.phases), len(parts)))
        weights[0, :len(motion.parts)] = motion.weights[k - 1]
        for j, p in enumerate(down.parts):
            weights[1:, parts.index(p)] = down.weights[:, j]
        into = b - ramp.start_phase
        why = "a stop" if h % 2 == 0 else "a lost heartbeat"
        out.append(_Motion(f"the stand-down after {why} {into:g} cycle{'' if into == 1 else 's'} into {motion.name}",
                           parts, weights, np.concatenate([[phases[k - 1]], down.phases]), lead=1, boundary=b))
    return out


def _judge(profile: RobotProfile, motions: list[_Motion], speed_fraction: float, dt: float) -> list[str]:
    """Reach, joint limits and servo speed of each motion.

    One joint_goals call per motion: concatenating them all into one call was slower (it
    builds the hip-frame poses once per distinct hip height and pitch, with a mask over all
    the samples, and a ramp between two heights has a distinct one at every tick)."""
    hip_y = hip_y_of(profile)
    vmax = profile.max_joint_speed_rad_s * speed_fraction
    reasons = []
    for m in motions:
        try:
            q, excess = joint_goals(profile, hip_y, m.parts, m.weights, m.phases)
        except UnreachablePoseError as e:
            reasons.append(f"{m.name} leaves the leg's reach: {e}")
            continue
        excess = excess[:, m.lead:]
        if excess.max() > 0:
            leg, i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
            reasons.append(f"{m.name} takes the {LEGS[leg]} {JOINTS[j]} {math.degrees(excess.max()):.1f} deg "
                           f"past its limit at {i * dt:.2f} s")
        speed = np.abs(np.diff(q, axis=1)) / dt
        ratio = speed / vmax
        if ratio.max() > 1.0:
            leg, i, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            reasons.append(f"{m.name} needs {speed[leg, i, j]:.2f} rad/s at the {LEGS[leg]} {JOINTS[j]} "
                           f"({i * dt:.2f} s in); its servos give {vmax[j]:.2f} rad/s")
    return reasons


def ramp_goals(profile: RobotProfile, start: Mixture, target: CompiledGait, cycles: float, rate_hz: float,
               start_phase: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """Joint goals (2, N, 6) of a ramp as the engine plays it at ``rate_hz`` (:meth:`Ramp.ticks`),
    their limit excess, and dt [s]."""
    ticks = RampPlan(ramp_cycles=cycles).apply(start, target, start_phase).ticks(rate_hz)
    q, excess = joint_goals(profile, hip_y_of(profile), ticks.parts, ticks.weights, ticks.phases)
    return q, excess, 1.0 / rate_hz


def stand_down_goals(profile: RobotProfile, start: Mixture, target: CompiledGait, cycles: float, rate_hz: float,
                     stand: CompiledGait, stand_cycles: float,
                     start_phase: float = 0.0) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """The stand-downs into ``stand`` over ``stand_cycles`` that may cut the ramp of
    :func:`ramp_goals` short (a stop at a cycle boundary, a lost heartbeat at any half-cycle
    boundary, see :func:`check_transition`): for each boundary phase b the ramp crosses, (b,
    joint goals (2, 1 + M, 6), limit excess). The goals start with the ramp's last tick before
    b, then the M ticks of the stand-down, as the engine plays them."""
    plan = RampPlan(ramp_cycles=cycles, stand_ramp_cycles=stand_cycles)
    ramp = plan.apply(start, target, start_phase)
    hip_y = hip_y_of(profile)
    out = []
    for m in _stand_downs(_Motion.of("", ramp, rate_hz), ramp, plan, stand, rate_hz):
        q, excess = joint_goals(profile, hip_y, m.parts, m.weights, m.phases)
        out.append((m.boundary, q, excess))
    return out


def describe_changes(old: GaitParams, new: GaitParams) -> list[dict]:
    """What a push changes, field by field (for the pre-flight summary)."""
    a, b = _flatten(old.model_dump(mode="json")), _flatten(new.model_dump(mode="json"))
    out = []
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            out.append({"field": key, "from": a.get(key), "to": b.get(key)})
    return out


def _flatten(doc, prefix=""):
    out = {}
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.update(_flatten(v, f"{prefix}{k}."))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.update(_flatten(v, f"{prefix}{i}."))
        if not doc:
            out[prefix[:-1]] = []
    else:
        out[prefix[:-1]] = doc
    return out


__all__ = ["SafetyConfig", "Verdict", "validate_push", "check_transition", "ramp_goals", "stand_down_goals",
           "describe_changes"]
