"""Validation of a pushed parameter set before the robot may walk it.

The bridge re-validates every set with the same :func:`gaitdeck.gait.analysis.analyze` the
dashboard previews (IK over the whole cycle, joint angle / speed / torque limits, the ZMP
margin against the support polygon, double-support conflict, foot collision), whatever the
dashboard said: a set is accepted only if its summary is ``ok`` and its minimum multi-mass ZMP
margin (Eq. 4.3) is at least the bridge's threshold. Its stand pose is analysed too, and so is
its entry sway (:func:`gait_player.sway_params`: the sway alone, feet flat), which the robot
plays in full when it starts from stand before the steps blend in.

The transitions the engine will play are checked as well, from where it will really start
(:meth:`Engine.transition_origin`): while walking, the ramp from the blend at the cycle
boundary where the set would apply; the start from the stand pose the robot holds (or a stop
returns it to): the sway-in from that pose, then the steps blended in (exactly the engine's
``_cmd_start``); a restart from the set's own stand pose; and the stand-down from the set.
Their goals are generated at the loop rate and must stay within reach, inside the joint limits
and under the servos' speed. The ZMP of a blend itself is not analysed (only the sets it
blends are): a blend of two stable sets is not proven stable, so ramps are kept slow (2 cycles
by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..gait.analysis import AnalysisOptions, analyze, coerce_params
from ..gait.errors import ParamsError
from ..gait.params import GaitParams
from ..kinematics.errors import UnreachablePoseError
from ..kinematics.profile import JOINTS, LEGS, RobotProfile
from .engine import StagedSet, TransitionOrigin
from .gait_player import CompiledGait, Mixture, hip_y_of, joint_goals, smoothstep, stand_params, sway_params


@dataclass(frozen=True)
class SafetyConfig:
    """What a set must meet to be walked (SI units)."""

    min_zmp_margin_m: float = 0.005  # multi-mass ZMP at least 5 mm inside the support polygon
    ramp_cycles: float = 2.0
    stand_ramp_cycles: float = 0.5
    entry_cycles: float = 2.0
    rate_hz: float = 100.0
    #: transition speeds may use this fraction of the servos' no-load speed
    transition_speed_fraction: float = 0.9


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

    def to_dict(self) -> dict:
        return {"accepted": self.accepted, "version": self.version, "reasons": list(self.reasons),
                "errors": list(self.errors), "summary": self.summary, "changes": list(self.changes)}


def validate_push(params, version: str, profile: RobotProfile, current: TransitionOrigin | Mixture | None = None,
                  config: SafetyConfig | None = None, previous: GaitParams | None = None) -> Verdict:
    """Validate ``params`` (a GaitParams or a document) for the robot; never raises for bad input.

    ``current``: where its ramp will start, :meth:`Engine.transition_origin` (see
    :func:`check_transition` for the older forms). An accepted set carries that origin, so
    the engine can refuse it if its motion changed before the set arrived."""
    config = config or SafetyConfig()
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
    reasons = list(result.summary.reasons)
    if not stand_result.summary.ok:
        reasons += [f"its stand pose: {r}" for r in stand_result.summary.reasons]
    sway_torque = None
    if config.entry_cycles > 0:  # the engine plays the sway alone when it starts from stand
        try:
            sway_result = analyze(sway_params(p), profile, options)
        except UnreachablePoseError as e:
            reasons.append(f"its entry sway: unreachable: {e}")
        else:
            reasons += [f"its entry sway: {r}" for r in sway_result.summary.reasons]
            sway_torque = sway_result.joint_torques
    origin = current if isinstance(current, TransitionOrigin) else None
    staged = StagedSet.of(p, version, result.joint_torques, stand_result.joint_torques, sway_torque, origin)
    if not reasons:
        reasons += check_transition(profile, current, staged, config)
    if reasons:
        return Verdict(False, version, reasons, summary=summary, changes=changes)
    return Verdict(True, version, [], summary=summary, staged=staged, changes=changes)


def check_transition(profile: RobotProfile, current: TransitionOrigin | Mixture | None, staged: StagedSet,
                     config: SafetyConfig) -> list[str]:
    """Reasons the motion into ``staged`` or its stand-down would be unsafe, each naming the
    transition that fails.

    ``current`` is where the engine will start it: a :class:`TransitionOrigin`
    (:meth:`Engine.transition_origin`: the ramp from its walking blend at its boundary phase,
    the start from its stand pose, and a restart from the set's own stand pose are checked).
    Older forms: None, the robot stands in the set's own stand pose (the bridge's initial set);
    a Mixture, the robot walks that blend and the ramp starts from it at phase 0 (no start from
    stand is checked).
    """
    checks = []
    if isinstance(current, Mixture):
        checks.append(("the ramp into this set", current, staged.gait, config.ramp_cycles, 0.0))
        starts = []
    else:
        starts = [("its own stand pose", staged.stand)]  # after it walked and stopped, a start is from there
        if current is not None:
            if current.walking is not None:
                versions = "+".join(p.version for p in current.walking.parts)
                checks.append((f"the ramp into this set from {versions} at phase {current.phase:g}",
                               current.walking, staged.gait, config.ramp_cycles, current.phase))
            if current.stand.params != staged.stand.params:
                held = "held" if current.walking is None else "a stop returns to"
                starts.insert(0, (f"the stand pose {held} ({current.stand.version})", current.stand))
    # the start from stand, as Engine._cmd_start plays it: from the pose held, the sway alone
    # (feet flat) over entry_cycles, then the steps over ramp_cycles; or the gait straight in
    for where, stand in starts:
        if config.entry_cycles > 0:
            checks.append((f"the sway-in from {where}", Mixture.single(stand), staged.sway, config.entry_cycles, 0.0))
        else:
            checks.append((f"the ramp from {where} into this set", Mixture.single(stand), staged.gait,
                           config.ramp_cycles, 0.0))
    if starts and config.entry_cycles > 0:  # the same whatever the stand pose it came from
        checks.append(("the ramp from its entry sway into its steps", Mixture.single(staged.sway), staged.gait,
                       config.ramp_cycles, config.entry_cycles))
    for at in (0.0, 0.5):  # stand-down from the end of a cycle or of a step
        checks.append((f"the stand-down from phase {at:g}", Mixture.single(staged.gait), staged.stand,
                       config.stand_ramp_cycles, at))
    return _check_ramps(profile, checks, config)


def _check_ramps(profile: RobotProfile, checks: list, config: SafetyConfig) -> list[str]:
    """Reasons for the ramps (name, start mixture, target, cycles, start phase) that fail."""
    reasons = []
    vmax = profile.max_joint_speed_rad_s * config.transition_speed_fraction
    for name, frm, to, cycles, at in checks:
        try:
            q, excess, dt = ramp_goals(profile, frm, to, cycles, config.rate_hz, at)
        except UnreachablePoseError as e:
            reasons.append(f"{name} leaves the leg's reach: {e}")
            continue
        if excess.max() > 0:
            leg, i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
            reasons.append(f"{name} takes the {LEGS[leg]} {JOINTS[j]} {math.degrees(excess.max()):.1f} deg "
                           f"past its limit at {i * dt:.2f} s")
        speed = np.abs(np.diff(q, axis=1)) / dt
        ratio = speed / vmax
        if ratio.max() > 1.0:
            leg, i, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            reasons.append(f"{name} needs {speed[leg, i, j]:.2f} rad/s at the {LEGS[leg]} {JOINTS[j]} "
                           f"({i * dt:.2f} s in); its servos give {vmax[j]:.2f} rad/s")
    return reasons


def ramp_goals(profile: RobotProfile, start: Mixture, target: CompiledGait, cycles: float, rate_hz: float,
               start_phase: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """Joint goals (2, N, 6) of a ramp as the engine plays it at ``rate_hz``, their limit
    excess, and dt [s]. The phase runs at the blended frequency, as in the engine."""
    dt = 1.0 / rate_hz
    parts = start.parts + ((target,) if target not in start.parts else ())
    f = np.array([p.scalars[0] for p in parts])
    w0 = np.array([dict(zip(start.parts, start.weights)).get(p, 0.0) for p in parts])
    wt = np.array([1.0 if p is target else 0.0 for p in parts])
    phases, weights = [], []
    phase = start_phase
    while True:  # a few hundred scalar steps: the exact phase sequence of the engine
        a = float(smoothstep((phase - start_phase) / cycles)) if cycles > 0 else 1.0
        w = (1 - a) * w0 + a * wt
        phases.append(phase)
        weights.append(w)
        if a >= 1.0:
            break
        phase += float(w @ f) * dt
    q, excess = joint_goals(profile, hip_y_of(profile), parts, np.array(weights), np.array(phases))
    return q, excess, dt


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


__all__ = ["SafetyConfig", "Verdict", "validate_push", "check_transition", "ramp_goals", "describe_changes"]
