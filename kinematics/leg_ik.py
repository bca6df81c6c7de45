"""Closed-form leg inverse kinematics (section 2.2, Eq. 2.10-2.35), vectorised over samples.

The chain of Table 2.1 is hip yaw (z), hip roll (x), hip pitch (y), knee (y), ankle pitch (y),
ankle roll (x): a spherical hip, a knee and a two-axis ankle. The solution follows the
text's order: knee from the law of cosines (Eq. 2.13), ankle roll from the hip seen from the
foot (Eq. 2.14-2.17), hip roll and yaw from the remaining rotation (Eq. 2.21-2.22), hip pitch
from the planar two-link problem (Eq. 2.26-2.30) and ankle pitch from the pitch sum
(Eq. 2.33-2.35). The text's formulas are re-derived rather than copied (it has typos: the
comment "hip roll" on Eq. 2.30 is the hip pitch), and every candidate is checked by FK in
the tests.

The pose has up to eight solutions (knee +/-, ankle roll +/- pi, hip Euler flip). The one
returned is inside the joint limits and nearest the previous sample (the reference README
notes the bare closed form can land on a branch with hip yaw shifted by pi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .errors import UnreachablePoseError
from .profile import RobotProfile

#: Tolerance on the reach test [m]: poses this close to full extension are clipped, not refused.
REACH_TOL_M = 1e-9
#: Tolerance on joint limits [rad]. Near a straight knee the angle split between hip pitch,
#: knee and ankle pitch is ill-conditioned (the foot moves with the square of the knee angle),
#: so round-off of ~1e-8 rad is normal there; 1e-6 rad is far below a servo step (0.06 deg).
LIMIT_TOL_RAD = 1e-6


_ROLL_BRANCH = np.array([0.0, np.pi])
_FLIP = np.array([1.0, -1.0])
_KNEE_SIGN = np.array([1.0, -1.0])


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap to [-pi, pi] (cheaper than a modulo; inputs here are within a few turns)."""
    return angle - (2 * np.pi) * np.round(angle / (2 * np.pi))


def ankle_distance(profile: RobotProfile, poses: np.ndarray) -> np.ndarray:
    """(...,) distance from the hip origin to the ankle [m] of (..., 4, 4) foot poses in the hip
    frame 0 (Eq. 2.11-2.12)."""
    ankle = poses[..., :3, 3] + profile.l6 * poses[..., :3, 2]  # Eq. 2.11
    return np.linalg.norm(ankle, axis=-1)  # Eq. 2.12


def reach_deficit(profile: RobotProfile, poses: np.ndarray) -> np.ndarray:
    """(...,) how far each ankle is outside the annulus the knee can reach [m] (<= 0: reachable)."""
    l05 = ankle_distance(profile, poses)
    return np.maximum(l05 - (profile.l3 + profile.l4), abs(profile.l3 - profile.l4) - l05)


def _principal_suffices(profile: RobotProfile, roll0: np.ndarray) -> bool:
    """True when no branch but the principal one (roll0, |theta2| <= pi/2, knee >= 0) can be
    inside the joint limits, so the other seven need not be computed.

    The ankle-roll flip (roll0 + pi) can only be in limits if roll0 is not (the roll range is
    narrower than pi); the hip Euler flip needs |hip roll| >= pi/2 to be allowed; the negative
    knee needs a negative lower knee limit.
    """
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    if hi[5] - lo[5] >= np.pi or lo[1] <= -np.pi / 2 or hi[1] >= np.pi / 2 or lo[3] < 0:
        return False
    return bool(np.all((roll0 >= lo[5] - LIMIT_TOL_RAD) & (roll0 <= hi[5] + LIMIT_TOL_RAD)))


def _prepare(profile: RobotProfile, poses: np.ndarray):
    l3, l4, l6 = profile.l3, profile.l4, profile.l6
    R = poses[:, :3, :3]
    ankle = poses[:, :3, 3] + l6 * R[:, :, 2]  # Eq. 2.11: ankle origin in frame 0
    l05 = np.sqrt(np.einsum("ni,ni->n", ankle, ankle))  # Eq. 2.12
    deficit = np.maximum(l05 - (l3 + l4), abs(l3 - l4) - l05)
    c4 = (l05 * l05 - l3**2 - l4**2) / (2 * l3 * l4)  # Eq. 2.13
    knee = np.arccos(np.clip(c4, -1.0, 1.0))
    # Eq. 2.14-2.17: the hip seen from the ankle, in foot axes, must lie in the pitch plane
    # after the ankle roll: roll = atan2(w_y, w_z).
    w = -np.einsum("nji,nj->ni", R, ankle)
    roll0 = np.arctan2(w[:, 1], w[:, 2])
    return R, ankle, deficit, knee, roll0


def _branches(profile, R, ankle, knee, roll, flip, knee_sign) -> np.ndarray:
    """Joint angles for broadcast branch axes: roll (N, A), flip (B,), knee_sign (C,).

    Returns (N, A*B*C, 6), unwrapped.
    """
    l3, l4 = profile.l3, profile.l4
    n, na = roll.shape
    c6, s6 = np.cos(roll), np.sin(roll)
    # M = R Rx(-theta6) = Rz(theta1) Rx(theta2) Ry(theta_pitch)   (Eq. 2.18-2.20, 2.31-2.33)
    m01 = R[:, 0, 1, None] * c6 - R[:, 0, 2, None] * s6
    m11 = R[:, 1, 1, None] * c6 - R[:, 1, 2, None] * s6
    m21 = R[:, 2, 1, None] * c6 - R[:, 2, 2, None] * s6
    m22 = R[:, 2, 1, None] * s6 + R[:, 2, 2, None] * c6
    asin2 = np.arcsin(np.clip(m21, -1.0, 1.0))[..., None]
    # Eq. 2.21 and its Euler flip (pi - theta2, where cos(theta2) changes sign: flip = -1)
    hip_roll = np.where(flip > 0, asin2, np.pi - asin2)  # (N, A, B)
    hip_yaw = np.arctan2(-m01[..., None] * flip, m11[..., None] * flip)  # Eq. 2.22
    pitch_sum = np.arctan2(-R[:, 2, 0, None, None] * flip, m22[..., None] * flip)  # Eq. 2.34
    # Ankle in the frame after yaw and roll: b = Rx(theta2)^T Rz(theta1)^T ankle (Eq. 2.23-2.26)
    c1, s1 = np.cos(hip_yaw), np.sin(hip_yaw)
    ax, ay, az = (ankle[:, i, None, None] for i in range(3))
    b_x = c1 * ax + s1 * ay
    b_z = np.cos(hip_roll) * az - np.sin(hip_roll) * (c1 * ay - s1 * ax)
    th4 = knee[:, None, None, None] * knee_sign  # (N, 1, 1, C)
    # Eq. 2.27-2.30: planar two-link, b = Ry(theta3) [(0,0,-l3) + Ry(theta4)(0,0,-l4)]
    th3 = np.arctan2(-b_x, -b_z)[..., None] - np.arctan2(l4 * np.sin(th4), l3 + l4 * np.cos(th4))
    th5 = pitch_sum[..., None] - th3 - th4  # Eq. 2.35
    out = np.empty(th3.shape + (6,))
    out[..., 0] = hip_yaw[..., None]
    out[..., 1] = hip_roll[..., None]
    out[..., 2] = th3
    out[..., 3] = th4
    out[..., 4] = th5
    out[..., 5] = roll[:, :, None, None]
    return out.reshape(n, -1, 6)


_ALL_ROLL = np.array([0.0, np.pi])
_ALL_FLIP = np.array([1.0, -1.0])
_ALL_KNEE = np.array([1.0, -1.0])
_ONE = np.array([1.0])


def solve_leg_ik_candidates(profile: RobotProfile, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All eight closed-form solutions for (N, 4, 4) foot poses in the hip frame 0.

    Returns ``(candidates, reachable)``: (N, 8, 6) joint angles [rad] wrapped to [-pi, pi]
    and an (N, 8) mask, False where the pose is out of reach (those angles are meaningless).
    Branch k = 4 * roll_flip + 2 * euler_flip + knee_negative.
    """
    poses = np.asarray(poses, dtype=float)
    R, ankle, deficit, knee, roll0 = _prepare(profile, poses)
    cand = _branches(profile, R, ankle, knee, roll0[:, None] + _ALL_ROLL, _ALL_FLIP, _ALL_KNEE)
    return _wrap(cand), np.repeat((deficit <= REACH_TOL_M)[:, None], 8, axis=1)


@dataclass(frozen=True)
class IKSolution:
    """Joint angles chosen per sample, and how far each is beyond its limit.

    q: (N, 6) [rad], Table 2.1 convention. limit_excess_rad: (N, 6), 0 inside the limits,
    otherwise the distance to the nearest limit (the sample is infeasible but reported,
    never silently clipped).
    """

    q: np.ndarray
    limit_excess_rad: np.ndarray

    @property
    def within_limits(self) -> bool:
        return not bool(np.any(self.limit_excess_rad > 0))


def solve_leg_ik(
    profile: RobotProfile,
    poses: np.ndarray,
    *,
    leg: str = "right",
    times_s: np.ndarray | None = None,
    seed: np.ndarray | None = None,
) -> IKSolution:
    """Joint angles for (N, 4, 4) foot poses in that leg's hip frame 0.

    Picks, per sample, the solution inside the joint limits nearest the previous sample
    (the first sample is compared with ``seed``, default all zeros). If no solution is inside
    the limits, the one least outside is returned with its excess. An out-of-reach pose
    raises :class:`UnreachablePoseError` naming the leg, the time and the deficit.
    """
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses must have shape (N, 4, 4), got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        bad = int(np.argmax(~np.all(np.isfinite(poses), axis=(1, 2))))
        raise UnreachablePoseError(leg, None if times_s is None else float(times_s[bad]), float("nan"),
                                   "the pose is not finite")
    if profile.ik_solver == "numerical":
        from .leg_ik_numerical import solve_leg

        return solve_leg(profile, poses, leg, times_s, seed)
    # Compiled principal branch (the loop form of _branches with no flips; tests compare them).
    poses_c = np.ascontiguousarray(poses)
    q = np.empty((poses.shape[0], 6))
    deficit = np.empty(poses.shape[0])
    _kernels.leg_ik_principal(profile.l3, profile.l4, profile.l6, poses_c, q, deficit)
    if np.any(deficit > REACH_TOL_M):
        worst = int(np.argmax(deficit))
        t = None if times_s is None else float(times_s[worst])
        ankle_w = poses[worst, :3, 3] + profile.l6 * poses[worst, :3, 2]
        far = np.linalg.norm(ankle_w) > profile.l3 + profile.l4
        raise UnreachablePoseError(leg, t, float(deficit[worst]),
                                   "ankle too far from the hip" if far else "ankle too close to the hip")
    if _principal_suffices(profile, q[:, 5]):
        lo, hi = profile.joint_min_rad, profile.joint_max_rad
        excess = np.maximum(0.0, np.maximum(lo - q, q - hi))
        excess[excess < LIMIT_TOL_RAD] = 0.0
        if not excess.any():  # inside the limits: no other branch can be (see _principal_suffices)
            return IKSolution(q=q, limit_excess_rad=excess)
        # outside: another branch may be less outside, so compare them all
    R, ankle, _, knee, roll0 = _prepare(profile, poses)
    cand = _wrap(_branches(profile, R, ankle, knee, roll0[:, None] + _ALL_ROLL, _ALL_FLIP, _ALL_KNEE))

    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    excess = np.maximum(0.0, np.maximum(lo - cand, cand - hi))  # (N, 8, 6)
    excess[excess < LIMIT_TOL_RAD] = 0.0
    total_excess = excess.sum(axis=2)
    valid = total_excess == 0.0
    n_valid = valid.sum(axis=1)

    # A sample is ambiguous only if its valid solutions really differ.
    choice = np.where(n_valid > 0, np.argmax(valid, axis=1), np.argmin(total_excess, axis=1))
    multi = np.flatnonzero(n_valid > 1)
    if multi.size:
        big = np.where(valid[multi, :, None], cand[multi], np.nan)
        spread = (np.nanmax(big, axis=1) - np.nanmin(big, axis=1)).max(axis=1)
        ambiguous = multi[spread > 1e-9]
    else:
        ambiguous = multi
    if ambiguous.size:
        prev_q = np.zeros(6) if seed is None else np.asarray(seed, dtype=float)
        last = -1
        for i in ambiguous:  # sequential only where branches compete (rare: e.g. a straight knee)
            if i > 0 and last != i - 1:
                prev_q = cand[i - 1, choice[i - 1]]
            elif i == 0 and seed is None:
                prev_q = np.zeros(6)
            d = np.abs(_wrap(cand[i] - prev_q)).sum(axis=1)
            d[~valid[i]] = np.inf
            choice[i] = int(np.argmin(d))
            prev_q = cand[i, choice[i]]
            last = i
    idx = np.arange(poses.shape[0])
    return IKSolution(q=cand[idx, choice], limit_excess_rad=excess[idx, choice])


def solve_legs_ik(profile: RobotProfile, poses: np.ndarray, times_s: np.ndarray,
                  legs: tuple[str, str] = ("right", "left")) -> tuple[np.ndarray, np.ndarray]:
    """Both legs at once: (2, N, 4, 4) poses -> q (2, N, 6) [rad], limit excess (2, N, 6) [rad].

    One compiled pass for the principal branch of both legs; a leg whose samples need
    another branch goes through :func:`solve_leg_ik`. Errors name the leg as there.
    """
    n = poses.shape[1]
    if profile.ik_solver == "numerical":  # each leg through Newton's method (leg_ik_numerical.py)
        sols = [solve_leg_ik(profile, poses[leg], leg=legs[leg], times_s=times_s) for leg in range(2)]
        return np.stack([s.q for s in sols]), np.stack([s.limit_excess_rad for s in sols])
    flat = np.ascontiguousarray(poses.reshape(2 * n, 4, 4))
    q = np.empty((2 * n, 6))
    deficit = np.empty(2 * n)
    _kernels.leg_ik_principal(profile.l3, profile.l4, profile.l6, flat, q, deficit)
    q = q.reshape(2, n, 6)
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    excess = np.maximum(0.0, np.maximum(lo - q, q - hi))
    excess[excess < LIMIT_TOL_RAD] = 0.0
    # All reachable and inside the limits (the ankle roll too): with a profile whose limits
    # admit no other branch (see _principal_suffices) this is the answer.
    if not (deficit > REACH_TOL_M).any() and np.isfinite(deficit).all() and not excess.any() \
            and _principal_suffices(profile, q[0, :1, 5]):
        return q, excess
    bad = ~np.isfinite(deficit) | (deficit > REACH_TOL_M)
    for leg in range(2):
        if bad[leg * n:(leg + 1) * n].any() or excess[leg].any() or not _principal_suffices(profile, q[leg, :, 5]):
            sol = solve_leg_ik(profile, poses[leg], leg=legs[leg], times_s=times_s)
            q[leg], excess[leg] = sol.q, sol.limit_excess_rad
    return q, excess
