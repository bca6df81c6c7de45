"""Robot-aware bounds of the stance parameters: what the legs can reach standing.

The schema's bounds are robot-agnostic outer limits; a profile's legs reach far less. For the
stance the gait oscillates around (feet flat, yaw 0, at ``x_offset`` and +/- ``stance_width``/2,
the pelvis at ``hip_height`` pitched by ``torso_pitch``), a value of one of :data:`STANCE_FIELDS`
is reachable, the other three held, when each ankle is inside the annulus the knee reaches
(Eq. 2.11-2.13), a closed-form IK branch (section 2.2) keeps every joint inside its limits, and
the soles do not overlap. :func:`stance_bounds` scans each field's schema range and refines the
edges by bisection to ``BOUND_TOL``, naming the check that sets each bound. The cycle's own
excursions (a long stride needs a lower hip) are the analysis's to find.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..kinematics.leg_ik import LIMIT_TOL_RAD, REACH_TOL_M, ankle_distance, reach_deficit, solve_leg_ik_candidates
from ..kinematics.profile import JOINTS, LEGS, RobotProfile
from .params import GaitParams
from .trajectory import feet_from_sums
from .world import pelvis_and_foot_poses

#: The fields bounded by the robot, with their unit.
STANCE_FIELDS: dict[str, str] = {"hip_height": "m", "stance_width": "m", "x_offset": "m", "torso_pitch": "rad"}
#: Scan points per field before bisection, and the precision of a refined edge [m or rad].
SCAN_POINTS = 129
BOUND_TOL = 1e-9


@dataclass(frozen=True)
class StanceCheck:
    """The three checks for M stance configurations.

    reach_deficit_m: (M,) worst of both legs, > 0 when an ankle is out of the knee's annulus;
    ankle_too_far: (M,) bool, that ankle is beyond the straight leg (not inside the folded one);
    limit_excess_rad: (M,) the least total joint-limit excess over the reachable IK branches
    of the worse leg (0: a branch is inside every limit; inf: unreachable);
    worst_joint: (M, 2) int (leg, joint) of the largest excess of that branch (-1 when none);
    soles_gap_m: (M,) lateral gap between the soles (< 0: they overlap).
    """

    reach_deficit_m: np.ndarray
    ankle_too_far: np.ndarray
    limit_excess_rad: np.ndarray
    worst_joint: np.ndarray
    soles_gap_m: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        return (self.reach_deficit_m <= REACH_TOL_M) & (self.limit_excess_rad == 0.0) & (self.soles_gap_m >= 0.0)

    def reason(self, i: int, profile: RobotProfile) -> str:
        """Why configuration ``i`` is not reachable, in words (empty when it is)."""
        if self.reach_deficit_m[i] > REACH_TOL_M:
            if self.ankle_too_far[i]:
                return f"the leg is straight (l3 + l4 + l6 = {profile.leg_length_m:.3f} m)"
            return "the leg is folded as far as the knee goes"
        if self.limit_excess_rad[i] > 0.0:
            leg, j = (int(v) for v in self.worst_joint[i])
            lo, hi = profile.joint_min_rad[j], profile.joint_max_rad[j]
            return (f"the {LEGS[leg]} {JOINTS[j].replace('_', ' ')} reaches its limit "
                    f"({math.degrees(lo):.0f} to {math.degrees(hi):.0f} deg)")
        if self.soles_gap_m[i] < 0.0:
            return f"the soles overlap (sole width {profile.sole_width_m:.3f} m)"
        return ""


def stance_poses(profile: RobotProfile, hip_height, stance_width, x_offset, torso_pitch) -> np.ndarray:
    """(2, M, 4, 4) each foot's pose in its hip frame 0 for M stances (arguments broadcast)."""
    h, w, x, p = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=float)) for v in
                                       (hip_height, stance_width, x_offset, torso_pitch)))
    m = h.shape[0]
    feet, yaw, _ = feet_from_sums(np.zeros((4, 2, m)), x, w, 0.0)  # the gait with every amplitude zero
    _, poses = pelvis_and_foot_poses(np.zeros((m, 3)), feet, yaw, h, p, profile.hip_y_m)
    return poses


def check_stance(profile: RobotProfile, hip_height, stance_width, x_offset, torso_pitch) -> StanceCheck:
    """The reach, joint-limit and sole checks of M stances (vectorised; arguments broadcast)."""
    poses = stance_poses(profile, hip_height, stance_width, x_offset, torso_pitch)
    m = poses.shape[1]
    cand, reachable = solve_leg_ik_candidates(profile, poses.reshape(2 * m, 4, 4))  # (2M, 8, 6)
    l05 = ankle_distance(profile, poses)  # (2, M)
    deficit = reach_deficit(profile, poses)
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    excess = np.maximum(0.0, np.maximum(lo - cand, cand - hi))
    excess[excess < LIMIT_TOL_RAD] = 0.0
    total = np.where(reachable, excess.sum(axis=2), np.inf)  # (2M, 8)
    best = np.argmin(total, axis=1)
    idx = np.arange(2 * m)
    best_total = total[idx, best].reshape(2, m)
    best_joint = np.argmax(excess[idx, best], axis=1).reshape(2, m)
    worse_leg = np.argmax(best_total, axis=0)  # (M,)
    cols = np.arange(m)
    limit = best_total[worse_leg, cols]
    joint = np.where(np.isfinite(limit) & (limit > 0), best_joint[worse_leg, cols], -1)
    w = np.broadcast_to(np.atleast_1d(np.asarray(stance_width, dtype=float)), (m,))
    worst = np.argmax(deficit, axis=0)
    far = l05[worst, np.arange(m)] > profile.l3 + profile.l4
    return StanceCheck(deficit.max(axis=0), far, limit, np.stack([np.where(joint >= 0, worse_leg, -1), joint], axis=1),
                       w - 2 * profile.sole_centre_of("right")[1] - profile.sole_width_m)  # mirrored soles, yaw 0


@dataclass(frozen=True)
class FieldBound:
    """The reachable range of one stance field with the other three at their values."""

    field: str
    unit: str
    minimum: float
    maximum: float
    min_reason: str  # what sets the lower bound ("schema" when it is the schema's)
    max_reason: str
    schema_minimum: float
    schema_maximum: float

    def contains(self, value: float) -> bool:
        return self.minimum <= value <= self.maximum

    def describe(self, value: float) -> str:
        """Why ``value`` is outside (empty when inside), naming the field, the bound and its cause."""
        if value > self.maximum:
            side, bound, why = "above", self.maximum, self.max_reason
        elif value < self.minimum:
            side, bound, why = "below", self.minimum, self.min_reason
        else:
            return ""
        return f"{self.field}: {value:g} {self.unit} is {side} the robot's {bound:.3f} {self.unit}: {why}"

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@functools.lru_cache(maxsize=None)
def _schema_range(name: str) -> tuple[float, float]:
    prop = GaitParams.model_json_schema()["properties"][name]
    return float(prop["minimum"]), float(prop["maximum"])


def _check_along(profile: RobotProfile, values: dict[str, float], fields: list[str], x: np.ndarray) -> StanceCheck:
    """Checks of stances where field ``fields[k]`` takes ``x[k]`` and the others their values."""
    args = {k: np.full(x.shape, v) for k, v in values.items()}
    for name in STANCE_FIELDS:
        mask = np.array([f == name for f in fields])
        args[name] = np.where(mask, x, args[name])
    return check_stance(profile, **args)


def stance_bounds(params: GaitParams, profile: RobotProfile, fields=None) -> dict[str, FieldBound]:
    """The reachable range of each of :data:`STANCE_FIELDS` (or of ``fields``) for ``params``'
    stance (each with the other three held), inside the schema's bounds.

    All fields are scanned in one vectorised check, then the edges of each field's reachable
    run holding its current value (or the run nearest it) are bisected together.
    """
    values = {k: float(getattr(params, k)) for k in STANCE_FIELDS}
    names = [k for k in STANCE_FIELDS if fields is None or k in fields]
    ranges = {k: _schema_range(k) for k in names}
    grids = {k: np.linspace(*ranges[k], SCAN_POINTS) for k in names}
    ok_all = _check_along(profile, values, [k for k in names for _ in range(SCAN_POINTS)],
                          np.concatenate([grids[k] for k in names])).feasible.reshape(len(names), SCAN_POINTS)
    out: dict[str, FieldBound] = {}
    edge_field, inside, outside = [], [], []
    for f, name in enumerate(names):
        ok, grid = ok_all[f], grids[name]
        if not ok.any():  # no reachable stance with the others as they are: an empty bound
            cur = values[name]
            why = _check_along(profile, values, [name], np.array([cur])).reason(0, profile) or "no reachable stance"
            out[name] = FieldBound(name, STANCE_FIELDS[name], cur, cur, why, why, *ranges[name])
            continue
        cur = min(max(values[name], grid[0]), grid[-1])
        runs = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        starts, ends = runs[0::2], runs[1::2] - 1
        r = int(np.argmin(np.maximum(0.0, np.maximum(grid[starts] - cur, cur - grid[ends]))))
        i0, i1 = int(starts[r]), int(ends[r])
        edge_field += [name, name]
        inside += [grid[i0], grid[i1]]
        outside += [grid[i0 - 1] if i0 > 0 else np.nan, grid[i1 + 1] if i1 < SCAN_POINTS - 1 else np.nan]
    inside, outside = np.array(inside), np.array(outside)
    open_edge = ~np.isnan(outside)
    while open_edge.any() and np.max(np.abs(outside - inside)[open_edge]) > BOUND_TOL:
        mid = np.where(open_edge, (inside + outside) / 2, inside)
        good = _check_along(profile, values, edge_field, mid).feasible
        inside = np.where(good, mid, inside)
        outside = np.where(good | ~open_edge, outside, mid)
    if edge_field:
        past = _check_along(profile, values, edge_field, np.where(open_edge, outside, inside))
    for k in range(0, len(edge_field), 2):
        name = edge_field[k]
        why = [past.reason(e, profile) or "unreachable" if open_edge[e] else "schema" for e in (k, k + 1)]
        out[name] = FieldBound(name, STANCE_FIELDS[name], float(inside[k]), float(inside[k + 1]), why[0], why[1],
                               *ranges[name])
    return {k: out[k] for k in names}
