"""The one rule for whether a set may walk on the robot: the analytic checks and the physics
verdict together.

Two policies:

- ``physics`` (a physics model of the robot is available): a set is refused when the nominal
  physics robot falls with it (``hardware/physics_verdict.py``; whatever the disturbance set
  says), or when the analysis finds an error
  physics cannot excuse: out of reach, a joint limit, a servo's speed or torque, the legs
  fighting in double support, the feet colliding, a torque over the servo's line for longer
  than ``sustained_torque_s`` (the robot cannot do it, whatever the simulation says). The
  analytic ZMP errors and torque peaks (:data:`EXCUSABLE`: the multi-mass ZMP at or out of the
  support polygon's edge, an instant with no foot down, a torque peak) are excused by a set that walks
  robustly in physics: accepted, with the analysis's finding as a warning. A marginal set is
  accepted with a warning only when the analysis finds nothing; with an analytic ZMP error as
  well it is refused (neither judge vouches for it). A set the analysis finds nothing against
  needs only the nominal walk (stage 1): walking, it is accepted whatever the disturbances
  would say, so the push does not wait for them; the dashboard's verdict has them.
- ``analytic`` (no physics model): every analytic error refuses, as before physics existed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the rule needs only the verdict's value and reasons, not MuJoCo
    from .physics_verdict import Verdict as PhysicsVerdict

POLICIES = ("physics", "analytic")
#: the analytic error codes a robust physics walk excuses (gait/checks.py): the support check's
#: ZMP and flight errors, and a torque peak shorter than ``sustained_torque_s`` (the servo
#: saturates for a moment; physics has the same torque limit and shows whether it matters)
EXCUSABLE = frozenset({"zmp_outside", "no_support", "joint_torque_peak"})


@dataclass(frozen=True)
class Finding:
    """One analytic error: its check's code and message, and which motion it is of ("the set",
    "its stand pose", "its entry sway", "the transition")."""

    code: str
    message: str
    of: str = "the set"

    @property
    def text(self) -> str:
        return self.message if self.of == "the set" else f"{self.of}: {self.message}"


@dataclass(frozen=True)
class GateDecision:
    accepted: bool
    policy: str
    reasons: tuple[str, ...] = ()  # why it is refused
    warnings: tuple[str, ...] = ()  # accepted, but said
    physics: dict | None = field(default=None)

    def to_dict(self) -> dict:
        return {"accepted": self.accepted, "policy": self.policy, "reasons": list(self.reasons),
                "warnings": list(self.warnings), "physics": self.physics}


def findings_of(result, of: str = "the set") -> list[Finding]:
    """The analytic errors of a :class:`~gaitdeck.gait.analysis.GaitResult` as findings."""
    return [Finding(w.code, w.message, of) for w in result.warnings if w.severity == "error"]


def describe_policy(policy: str) -> str:
    """The policy in a sentence, for the bridge's status and the page."""
    if policy == "physics":
        return ("physics: refused if it falls in the bridge's physics model or has an analytic error physics "
                "cannot excuse (reach, joint limits, servo speed or torque, legs fighting, foot collision); "
                "an analytic ZMP error is excused when it walks robustly in physics")
    return "analytic: refused on any analytic error"


def decide(findings: list[Finding], policy: str, physics: "PhysicsVerdict | None" = None) -> GateDecision:
    """The gate (module doc). Under the physics policy ``physics`` is required: three-valued
    when there are excusable findings, at least stage 1's (``walked``) when there are none."""
    if policy not in POLICIES:
        raise ValueError(f"policy: {policy!r} is not one of {POLICIES}")
    if policy == "analytic":
        return GateDecision(not findings, policy, tuple(f.text for f in findings))
    hard = [f.text for f in findings if f.code not in EXCUSABLE]
    soft = [f.text for f in findings if f.code in EXCUSABLE]
    if physics is None or physics.walked is None or (soft and physics.value is None):
        raise ValueError("physics: the physics policy needs the nominal walk's outcome, and the three-valued "
                         "verdict (stage 2) where the analysis finds an excusable error")
    said = "; ".join(physics.reasons)
    judged = physics.to_dict()
    if physics.value == "falls" or not physics.walked:
        return GateDecision(False, policy, (f"falls in physics: {said}", *hard, *soft), physics=judged)
    if hard:
        return GateDecision(False, policy, tuple(hard), physics=judged)
    if physics.value is None:
        return GateDecision(True, policy, warnings=(f"walks in physics ({said}); its robustness was not judged at "
                                                    "the push (the dashboard's physics verdict has it)",),
                            physics=judged)
    if physics.value == "marginal":
        if soft:
            return GateDecision(False, policy, (f"marginal in physics ({said}) and the analysis finds:", *soft),
                                physics=judged)
        return GateDecision(True, policy, warnings=(f"marginal in physics: {said}",), physics=judged)
    warnings = tuple(f"the analysis finds {t}; accepted: it walks robustly in physics" for t in soft)
    return GateDecision(True, policy, warnings=warnings, physics=judged)


__all__ = ["POLICIES", "EXCUSABLE", "Finding", "GateDecision", "decide", "describe_policy", "findings_of"]
