"""The judgement of an analysed cycle: each check reads the :class:`Cycle` and gives back its
located warnings and its fields of the :class:`Summary`.

A check is a function ``Cycle -> Verdict`` listed in :data:`CHECKS`; :func:`judge` runs them in
order. A new check is a function, its place in ``CHECKS`` and its fields in ``Summary``.
Warnings of severity "error" are the reasons the gait is not ok; a check says whether it
found the gait unstable (it falls) or infeasible (the robot cannot do it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..kinematics import _kernels
from ..kinematics.actuators import EnergyTable
from ..kinematics.profile import JOINTS, RobotProfile
from .analysis_options import AnalysisOptions
from .contact_events import ContactSchedule
from .params import GaitParams
from .trajectory import LEGS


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
    derivative_step_s: float  # the step of the speeds and accelerations really used [s]
    min_zmp_margin_m: float  # multi-mass ZMP (Eq. 4.3): the stability criterion
    min_zmp_margin_time_s: float
    min_zmp_margin_lipm_m: float
    min_zmp_margin_lipm_time_s: float
    min_zmp_margin_exact_m: float
    min_zmp_margin_exact_time_s: float
    double_support_fraction: float  # of the period, from the exact contact schedule
    flight_fraction: float
    support_exchange: str  # how the support passes between the feet: gait/contact_events.EXCHANGES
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
class Cycle:
    """What the checks read of one analysed cycle: n samples at t = i dt, SI units.

    Legs first where there is a leg axis, joints in ``JOINTS`` order. ``raw_lift`` covers
    samples -1..n (the unclipped lift, whose slope at touchdown is the strike speed);
    ``walk_start`` and ``walk_end`` are the walking frame (x, y, yaw) at samples 0 and n.
    """

    params: GaitParams
    profile: RobotProfile
    options: AnalysisOptions
    time_s: np.ndarray  # (n,)
    dt_s: float
    derivative_step_s: float  # the central differences' half-width used: a whole number of samples
    contact: np.ndarray  # (2, n) bool
    schedule: ContactSchedule  # the exact contact schedule (gait/contact_events.py)
    phase_end_s: np.ndarray  # (E,) both ends of every contact phase with a foot down [s]
    phase_end_margins: np.ndarray  # (3, E) multi-mass, LIPM, exact margins there, under the phase's contact [m]
    minimum_s: np.ndarray  # (R,) the margins' minima between samples [s]
    minimum_margins: np.ndarray  # (3, R) the three margins there [m]
    margin_multimass: np.ndarray  # (n,) [m], inside positive
    margin_lipm: np.ndarray
    margin_exact: np.ndarray
    joint_angles: np.ndarray  # (2, n, 6) [rad]
    joint_velocities: np.ndarray  # (2, n, 6) [rad/s]
    joint_limit_excess: np.ndarray  # (2, n, 6) [rad]
    joint_torques: np.ndarray  # (2, n, 6) [N m]
    available_torque: np.ndarray  # (2, n, 6) [N m]
    double_support_slip_m: float  # worst relative motion of the feet while both are down
    double_support_slip_index: int  # the sample where it is worst
    sole_corners: np.ndarray  # (2, n, 4, 2) in the world x-y plane
    lift_m: np.ndarray  # (2, n) feet above the ground
    raw_lift: np.ndarray  # (2, n + 2)
    walk_start: np.ndarray  # (3,)
    walk_end: np.ndarray  # (3,)
    com: np.ndarray  # (n, 3)
    energy: EnergyTable

    @property
    def samples(self) -> int:
        return self.time_s.shape[0]

    @cached_property
    def joint_load(self) -> tuple[np.ndarray, np.ndarray]:
        """One compiled pass over the joints: (where (4,) flat (leg, sample, joint) indices,
        worst (4,)) of the speed ratio, the torque ratio against the torque-speed line, the
        torque over stall, and the limit excess [rad]."""
        where = np.empty(4, dtype=np.int64)
        worst = np.empty(4)
        p = self.profile
        _kernels.joint_load_stats(np.ascontiguousarray(self.joint_velocities), self.joint_torques,
                                  self.available_torque, p.max_joint_speed_rad_s, p.max_joint_torque_nm,
                                  np.ascontiguousarray(self.joint_limit_excess), where, worst)
        return where, worst

    def joint_at(self, flat: int) -> tuple[int, int, int]:
        """(leg, sample, joint) of a flat index of a (2, n, 6) array."""
        n = self.samples
        return flat // (6 * n), (flat // 6) % n, flat % 6

    @cached_property
    def feet_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """One compiled pass over the soles: (where (6,), value (6,)) of the closest soles,
        the deepest overlap (soles as boxes of the foot height; sample -1 when none), the
        lowest swing peak (leg, sample) and the hardest touchdown (leg, sample)."""
        where = np.empty(6, dtype=np.int64)
        value = np.empty(6)
        _kernels.feet_stats(self.sole_corners, np.ascontiguousarray(self.lift_m), self.profile.foot_height_m,
                            np.ascontiguousarray(self.contact).view(np.uint8), np.ascontiguousarray(self.raw_lift),
                            self.dt_s, where, value)
        return where, value


@dataclass(frozen=True)
class Verdict:
    """What one check gives back."""

    warnings: tuple[GaitWarning, ...] = ()
    fields: dict = field(default_factory=dict)  # its fields of Summary
    stable: bool = True  # False: the gait falls
    feasible: bool = True  # False: the robot cannot do it


def _first_true(mask: np.ndarray) -> int:
    return int(np.argmax(mask))


def support(c: Cycle) -> Verdict:
    """Some foot on the ground, and the multi-mass ZMP (Eq. 4.3) inside the support polygon:
    over the samples, at both ends of every contact phase and at the minima between samples
    (exact instants, so the minimum does not depend on the sample rate)."""
    time, thr = c.time_s, c.options.zmp_margin_threshold_m
    margins = np.concatenate([np.stack([c.margin_multimass, c.margin_lipm, c.margin_exact]), c.phase_end_margins,
                              c.minimum_margins], axis=1)
    when = np.concatenate([time, c.phase_end_s, c.minimum_s])
    worst_i = np.argmin(margins, axis=1).tolist()
    (mm, mm_t), (ml, ml_t), (mx, mx_t) = ((float(arr[i]), float(when[i])) for arr, i in zip(margins, worst_i))
    sched = c.schedule
    flights = np.flatnonzero(~sched.down.any(axis=1))  # exact: a flight between two samples counts
    warnings = []
    if flights.size:
        t0, lasting = float(sched.start_s[flights[0]]), float(sched.duration_s[flights[0]])
        msg = (f"no foot on the ground from t = {t0:.3f} s for {lasting * 1000:.0f} ms "
               f"({sched.flight_fraction * 100:.0f} % of the cycle)")
        warnings.append(GaitWarning("no_support", "error", msg, t0))
    if mm < thr:
        outside = c.margin_multimass < thr
        where = "outside" if mm < 0 else "too close to the edge of"
        span = (f"first at t = {time[_first_true(outside)]:.3f} s, {outside.mean() * 100:.0f} % of the cycle"
                if outside.any() else "at a contact change, between two samples")
        msg = (f"multi-mass ZMP (Eq. 4.3) {where} the support polygon: margin {mm * 1000:.1f} mm at t = {mm_t:.3f} s "
               f"({span})")
        warnings.append(GaitWarning("zmp_outside", "error", msg, mm_t, value=mm, limit=thr))
    if ml < 0 and math.isfinite(ml):
        warnings.append(GaitWarning("zmp_lipm_outside", "warning",
                                    f"LIPM ZMP (Eq. 4.5) leaves the support polygon by {-ml * 1000:.1f} mm at t = {ml_t:.3f} s",
                                    ml_t, value=ml, limit=0.0))
    fields = {"min_zmp_margin_m": mm, "min_zmp_margin_time_s": mm_t, "min_zmp_margin_lipm_m": ml,
              "min_zmp_margin_lipm_time_s": ml_t, "min_zmp_margin_exact_m": mx, "min_zmp_margin_exact_time_s": mx_t}
    return Verdict(tuple(warnings), fields, stable=bool(mm >= thr and not flights.size))


def joint_limits(c: Cycle) -> Verdict:
    """Every joint inside its range (Table 2.1)."""
    where, worst = c.joint_load
    max_excess = float(worst[3])
    fields = {"max_joint_limit_excess_rad": max_excess}
    if not max_excess > 0:
        return Verdict(fields=fields)
    leg, i, j = c.joint_at(int(where[3]))
    p, t = c.profile, float(c.time_s[i])
    lo, hi = p.joint_min_rad[j], p.joint_max_rad[j]
    val = float(c.joint_angles[leg, i, j])
    lim = hi if val > hi else lo
    msg = (f"{LEGS[leg]} {JOINTS[j]} reaches {math.degrees(val):.1f} deg at t = {t:.3f} s, "
           f"beyond its limit {math.degrees(lim):.1f} deg")
    return Verdict((GaitWarning("joint_limit", "error", msg, t, LEGS[leg], JOINTS[j], val, float(lim)),), fields,
                   feasible=False)


def joint_speed(c: Cycle) -> Verdict:
    """Every joint slower than its servos' no-load speed."""
    where, worst = c.joint_load
    wmax = c.profile.max_joint_speed_rad_s
    leg, i, j = c.joint_at(int(where[0]))
    t = float(c.time_s[i])
    speed = abs(float(c.joint_velocities[leg, i, j]))
    fields = {"worst_joint_speed": {"leg": LEGS[leg], "joint": JOINTS[j], "time_s": t, "value_rad_s": speed,
                                    "limit_rad_s": float(wmax[j]), "ratio": float(worst[0])}}
    if not worst[0] > 1:
        return Verdict(fields=fields)
    msg = f"{LEGS[leg]} {JOINTS[j]} needs {speed:.2f} rad/s at t = {t:.3f} s; its servos give {wmax[j]:.2f} rad/s"
    return Verdict((GaitWarning("joint_speed", "error", msg, t, LEGS[leg], JOINTS[j], speed, float(wmax[j])),),
                   fields, feasible=False)


def longest_excess_s(c: Cycle) -> float:
    """The longest stretch [s] over which some joint's |torque| exceeds its torque-speed line
    (the cycle is periodic: a stretch may wrap from its end to its start)."""
    over = np.abs(c.joint_torques) > c.available_torque  # (2, n, 6)
    n = over.shape[1]
    longest = 0
    for series in over.transpose(0, 2, 1).reshape(-1, n):
        if not series.any():
            continue
        if series.all():
            return float(c.params.period_s)
        # rotate so the series starts just after a sample under the line: no run wraps
        start = int(np.argmin(series)) + 1
        s = np.roll(series, -start).astype(np.int8)
        edges = np.diff(np.concatenate([[0], s, [0]]))
        runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        longest = max(longest, int(runs.max()))
    return longest * c.params.period_s / n


def joint_torque(c: Cycle) -> Verdict:
    """Every joint torque under the servos' torque-speed line (at or past no-load speed any
    torque is over it); a warning above the recommended fraction of stall."""
    where, worst = c.joint_load
    tmax = c.profile.max_joint_torque_nm
    leg, i, j = c.joint_at(int(where[1]))
    t = float(c.time_s[i])
    value, available = abs(float(c.joint_torques[leg, i, j])), float(c.available_torque[leg, i, j])
    over_s = longest_excess_s(c) if worst[1] > 1 else 0.0
    fields = {"worst_joint_torque": {"leg": LEGS[leg], "joint": JOINTS[j], "time_s": t, "value_nm": value,
                                     "available_nm": available, "stall_nm": float(tmax[j]), "ratio": float(worst[1]),
                                     "longest_excess_s": over_s}}
    if worst[1] > 1:
        sustained = over_s > c.options.sustained_torque_s
        msg = (f"{LEGS[leg]} {JOINTS[j]} needs {value:.1f} N m at t = {t:.3f} s; its servos give "
               f"{available:.1f} N m at that speed (stall {tmax[j]:.1f} N m), "
               + (f"for {over_s * 1000:.0f} ms at a stretch" if sustained else
                  f"a peak of {over_s * 1000:.0f} ms at most (the servo saturates and lags)"))
        code = "joint_torque" if sustained else "joint_torque_peak"
        return Verdict((GaitWarning(code, "error", msg, t, LEGS[leg], JOINTS[j], value, available),),
                       fields, feasible=False)
    fraction = c.options.recommended_torque_fraction
    if not (worst[2] > fraction and worst[1] <= 1):
        return Verdict(fields=fields)
    leg, i, j = c.joint_at(int(where[2]))
    t = float(c.time_s[i])
    return Verdict((GaitWarning(
        "torque_above_recommended", "warning",
        f"{LEGS[leg]} {JOINTS[j]} peaks at {worst[2] * 100:.0f} % of stall torque at t = {t:.3f} s; "
        "ROBOTIS recommends loads under 1/5 of stall for sustained motion", t, LEGS[leg], JOINTS[j],
        abs(float(c.joint_torques[leg, i, j])), float(fraction * tmax[j])),), fields)


def double_support(c: Cycle) -> Verdict:
    """The second foot does not slide while both are down (the legs fighting, section 4.3)."""
    slip, tol = c.double_support_slip_m, c.options.slip_tolerance_m
    conflict = slip > tol
    fields = {"double_support_conflict": conflict, "max_double_support_slip_m": slip}
    if not conflict:
        return Verdict(fields=fields)
    t = float(c.time_s[c.double_support_slip_index])
    msg = (f"feet move {slip * 1000:.1f} mm relative to each other in double support (worst at t = {t:.3f} s): "
           "the legs fight each other (section 4.3)")
    return Verdict((GaitWarning("double_support_conflict", "error", msg, t, value=slip, limit=tol),), fields,
                   feasible=False)


def swing_clearance(c: Cycle) -> Verdict:
    """Every swing foot lifts at least ``min_clearance_m`` at its highest."""
    where, value = c.feet_geometry
    clearance, limit = float(value[2]), c.options.min_clearance_m
    fields = {"min_swing_clearance_m": clearance}
    if not clearance < limit:
        return Verdict(fields=fields)
    leg, i = int(where[2]), int(where[3])
    t = float(c.time_s[i])
    return Verdict((GaitWarning("low_clearance", "warning",
                                f"the {LEGS[leg]} swing foot lifts only {clearance * 1000:.1f} mm (highest at t = {t:.3f} s)",
                                t, LEGS[leg], value=clearance, limit=limit),), fields)


def feet_distance(c: Cycle) -> Verdict:
    """The soles never overlap (an error) and pass at least ``min_foot_distance_m`` apart."""
    where, value = c.feet_geometry
    dmin, limit = float(value[0]), c.options.min_foot_distance_m
    collision = bool(where[1] >= 0)
    fields = {"min_foot_distance_m": dmin, "foot_collision": collision}
    if collision:
        i, depth = int(where[1]), float(value[1])
        t = float(c.time_s[i])
        msg = f"the soles overlap at t = {t:.3f} s by {-depth * 1000:.1f} mm (push needed to separate them)"
        return Verdict((GaitWarning("foot_collision", "error", msg, t, value=depth, limit=0.0),), fields,
                       feasible=False)
    if not dmin < limit:
        return Verdict(fields=fields)
    t = float(c.time_s[int(where[0])])
    return Verdict((GaitWarning("feet_close", "warning",
                                f"the soles pass within {dmin * 1000:.1f} mm of each other at t = {t:.3f} s",
                                t, value=dmin, limit=limit),), fields)


def touchdown(c: Cycle) -> Verdict:
    """Feet land no faster than ``max_touchdown_speed_m_s`` (the slope of the unclipped lift)."""
    where, value = c.feet_geometry
    speed, limit = float(value[4]), c.options.max_touchdown_speed_m_s
    fields = {"max_touchdown_speed_m_s": speed}
    if not speed > limit:
        return Verdict(fields=fields)
    leg, i = int(where[4]), int(where[5])
    t = float(c.time_s[i])
    return Verdict((GaitWarning("hard_touchdown", "warning",
                                f"the {LEGS[leg]} foot strikes the ground at {speed:.2f} m/s at t = {t:.3f} s "
                                "(Fig. 4.11's harmonics soften this)", t, LEGS[leg], value=speed, limit=limit),), fields)


def progress(c: Cycle) -> Verdict:
    """Contact timing, and the progress per cycle of the walking frame."""
    period = c.params.period_s
    w0, w1 = c.walk_start, c.walk_end
    c0, s0 = math.cos(w0[2]), math.sin(w0[2])
    dxy = w1[:2] - w0[:2]
    fwd = c0 * dxy[0] + s0 * dxy[1]
    lat = -s0 * dxy[0] + c0 * dxy[1]
    return Verdict(fields={
        "double_support_fraction": c.schedule.double_support_fraction, "flight_fraction": c.schedule.flight_fraction,
        "stride_length_m": float(math.hypot(*dxy)), "forward_speed_m_s": float(fwd / period),
        "lateral_speed_m_s": float(lat / period), "turn_rate_rad_s": float((w1[2] - w0[2]) / period),
        "com_height_m": float(c.com[:, 2].mean()),
    })


def support_exchange(c: Cycle) -> Verdict:
    """How the support passes from one foot to the other (exact, :mod:`.contact_events`). With
    no double support the planned ZMP must jump the gap between the soles at the hand-over:
    the robot can only follow by rocking over the sole edges, so the ZMP margin does not judge
    such a gait (a flight is the support check's error)."""
    how = c.schedule.support_exchange
    fields = {"support_exchange": how}
    if how != "instant":
        return Verdict(fields=fields)
    t = next(t for t, kind in c.schedule.exchanges() if kind == "instant")
    msg = (f"no double support: the support passes from one foot to the other at t = {t:.3f} s with no instant on "
           "both, so the planned ZMP jumps the gap between the soles and the robot must rock over their edges; the "
           "ZMP margin is not the judge of such a gait")
    return Verdict((GaitWarning("no_double_support", "warning", msg, t),), fields)


def energy(c: Cycle) -> Verdict:
    """Power of both legs (Table 7.1 is per leg) and the energy of one cycle."""
    total_power = 2 * c.energy.total_power_w
    return Verdict(fields={"total_power_w": total_power, "energy_per_cycle_j": total_power * c.params.period_s})


#: The checks in the order their warnings are listed.
CHECKS = (support, support_exchange, joint_limits, joint_speed, joint_torque, double_support, swing_clearance,
          feet_distance, touchdown, progress, energy)


def judge(cycle: Cycle, checks=CHECKS) -> tuple[tuple[GaitWarning, ...], Summary]:
    """Run the checks: every warning in order, and the summary with the fields they give."""
    warnings: list[GaitWarning] = []
    fields: dict = {}
    stable = feasible = True
    for check in checks:
        verdict = check(cycle)
        warnings.extend(verdict.warnings)
        fields.update(verdict.fields)
        stable = stable and verdict.stable
        feasible = feasible and verdict.feasible
    reasons = tuple(w.message for w in warnings if w.severity == "error")
    summary = Summary(stable=stable, feasible=feasible, ok=stable and feasible, reasons=reasons,
                      period_s=cycle.params.period_s, samples=cycle.samples,
                      derivative_step_s=cycle.derivative_step_s, **fields)
    return tuple(warnings), summary
