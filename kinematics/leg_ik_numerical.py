"""Numerical leg IK for a D-H leg the closed form does not solve (``dh.solver: numerical``).

The same interface, errors and branch policy as the closed form (``leg_ik.solve_leg_ik``):

* the start: the closed form of the nearest Table 2.1 leg (the profile's l3, l4, l6: the
  hip-knee, knee-ankle and ankle-sole distances), which picks the branch inside the limits
  nearest the previous sample, as the closed form does; a pose that leg cannot reach is
  first moved within its reach, the knee a little bent (:func:`within_reach`); where the
  answer is outside the joint limits, Newton again from each of that leg's eight branches,
  keeping the one inside the limits nearest the first answer (an offset leg has more
  solutions than the closed form has);
* then Newton's method on the six pose equations, every sample at once (vectorised): the
  error is the foot's position and rotation vector against the target, the step
  dq = (J^T J + lambda^2 I)^-1 J^T e with the geometric Jacobian of the D-H frames (columns
  z_{i-1} x (p - o_{i-1}) and z_{i-1}), a sample leaving the iteration once its error is
  below :data:`TOLERANCE`;
* a pose the iteration cannot reach raises :class:`UnreachablePoseError` naming the leg,
  the time and the deficit (the position error left).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .errors import UnreachablePoseError
from .leg_fk import leg_frames_in_hip

TOLERANCE = 1e-12  # [m and rad]: converged
MAX_ITERATIONS = 40
#: the damping of the least-squares step [m]: a straight knee makes J singular; 1e-5 keeps the
#: step finite there and costs nothing at the solution (the error, not the step, decides)
DAMPING = 1e-5
#: a pose whose error stays above this after the iterations is out of reach [m]
REACH_TOL_M = 1e-9


def table_profile(profile):
    """The Table 2.1 leg nearest the profile's (its l3, l4, l6): the closed form's start."""
    from .urdf_legs import TABLE_2_1_FOOT, table_rows

    rows = table_rows(profile.l3, profile.l4, profile.l6)
    return replace(profile, dh_theta_offset_rad=rows[:, 0].copy(), dh_alpha_rad=rows[:, 1].copy(),
                   dh_a_m=rows[:, 2].copy(), dh_d_m=rows[:, 3].copy(), foot_rotation=TABLE_2_1_FOOT.copy(),
                   ik_solver="closed_form", left_dh=None, left_foot_rotation=None)


def as_table_targets(profile, approx, poses: np.ndarray, leg: str) -> np.ndarray:
    """The foot poses the nearest Table 2.1 leg should reach for the leg to reach ``poses``:
    its foot frame is fixed to the leg's foot where the two coincide at the zero pose."""
    from .leg_fk import foot_pose_in_hip

    zero = np.zeros((1, 6))
    x = np.linalg.inv(foot_pose_in_hip(profile, zero, leg)[0]) @ foot_pose_in_hip(approx, zero)[0]
    return poses @ x


def within_reach(approx, poses: np.ndarray, slack: float = 0.995) -> np.ndarray:
    """The poses with each ankle moved along its line from the hip into the Table 2.1 leg's
    reach (a knee bent a little, not straight: a straight knee is Newton's singular start)."""
    out = np.array(poses, dtype=float)
    ankle = out[:, :3, 3] + approx.l6 * out[:, :3, 2]
    dist = np.linalg.norm(ankle, axis=1)
    far, near = slack * (approx.l3 + approx.l4), abs(approx.l3 - approx.l4) / slack + 1e-9
    scale = np.where(dist > far, far / np.maximum(dist, 1e-300), np.where(dist < near, near / np.maximum(dist, 1e-300),
                                                                          1.0))
    out[:, :3, 3] = ankle * scale[:, None] - approx.l6 * out[:, :3, 2]
    return out


def _rotation_vector(r: np.ndarray) -> np.ndarray:
    """(N, 3) log of (N, 3, 3) rotations (angle x axis), accurate near 0 and up to pi."""
    cos = np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(cos)
    v = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)
    s = np.sin(angle)
    small = s < 1e-9
    scale = np.where(small, 0.5 + angle * angle / 12, angle / (2 * np.where(small, 1.0, s)))
    return v * scale[:, None]


def _error(profile, q: np.ndarray, target: np.ndarray, leg: str):
    frames = leg_frames_in_hip(profile, q, leg)  # (N, 8, 4, 4)
    foot = frames[:, 7]
    e = np.empty((q.shape[0], 6))
    e[:, :3] = target[:, :3, 3] - foot[:, :3, 3]
    e[:, 3:] = _rotation_vector(target[:, :3, :3] @ np.swapaxes(foot[:, :3, :3], 1, 2))
    return e, frames


def _jacobian(frames: np.ndarray) -> np.ndarray:
    """(N, 6, 6) the foot's geometric Jacobian in frame 0 (joint i turns about z_{i-1})."""
    z = frames[:, :6, :3, 2]
    o = frames[:, :6, :3, 3]
    p = frames[:, 7, :3, 3]
    jac = np.empty((frames.shape[0], 6, 6))
    jac[:, :3, :] = np.swapaxes(np.cross(z, p[:, None, :] - o), 1, 2)
    jac[:, 3:, :] = np.swapaxes(z, 1, 2)
    return jac


def solve(profile, poses: np.ndarray, q0: np.ndarray, leg: str = "right") -> tuple[np.ndarray, np.ndarray, int]:
    """(q (N, 6), error left (N,) [m + rad], iterations) for ``leg`` from the start ``q0``."""
    q = np.array(q0, dtype=float)
    active = np.arange(q.shape[0])
    left = np.zeros(q.shape[0])
    it = 0
    for it in range(1, MAX_ITERATIONS + 1):
        e, frames = _error(profile, q[active], poses[active], leg)
        norm = np.abs(e).max(axis=1)
        left[active] = norm
        done = norm < TOLERANCE
        if done.all():
            break
        keep = ~done
        active, e, frames = active[keep], e[keep], frames[keep]
        jac = _jacobian(frames)
        jt = np.swapaxes(jac, 1, 2)
        step = np.linalg.solve(jt @ jac + DAMPING**2 * np.eye(6), (jt @ e[:, :, None]))[:, :, 0]
        biggest = np.abs(step).max(axis=1, keepdims=True)
        q[active] += step * np.minimum(1.0, 0.5 / np.maximum(biggest, 1e-300))  # at most 0.5 rad a step
    else:
        e, _ = _error(profile, q[active], poses[active], leg)
        left[active] = np.abs(e).max(axis=1)
    return q, left, it


def _in_limits_from_other_starts(profile, approx, poses, reachable, q, left, leg):
    """Where Newton's answer is outside the joint limits, Newton again from each of the nearest
    Table 2.1 leg's eight closed-form branches, the middle of the joint ranges and zero: an
    offset leg has more solutions than the closed form's, and the start may lead to one
    outside the limits while another is inside. The converged one inside the limits nearest
    the first answer replaces it."""
    from .leg_ik import LIMIT_TOL_RAD, solve_leg_ik_candidates

    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    wrapped = np.mod(q + np.pi, 2 * np.pi) - np.pi
    outside = np.flatnonzero((np.maximum(lo - wrapped, wrapped - hi) > LIMIT_TOL_RAD).any(axis=1))
    if not outside.size:
        return q
    cand, _ = solve_leg_ik_candidates(approx, reachable[outside])  # (K, 8, 6)
    k = outside.size
    extra = np.broadcast_to(np.stack([(lo + hi) / 2, np.zeros(6)]), (k, 2, 6))  # the range's middle, zero
    cand = np.concatenate([cand, extra], axis=1)
    m = cand.shape[1]
    tried, tried_left, _ = solve(profile, np.repeat(poses[outside], m, axis=0), cand.reshape(m * k, 6), leg)
    tried = (np.mod(tried + np.pi, 2 * np.pi) - np.pi).reshape(k, m, 6)
    ok = (tried_left.reshape(k, m) <= REACH_TOL_M) & ~(np.maximum(lo - tried, tried - hi) > LIMIT_TOL_RAD).any(axis=2)
    dist = np.where(ok, np.abs(tried - wrapped[outside, None]).sum(axis=2), np.inf)
    best = np.argmin(dist, axis=1)
    found = np.isfinite(dist[np.arange(k), best])
    out = q.copy()
    out[outside[found]] = tried[np.arange(k)[found], best[found]]
    return out


def solve_leg(profile, poses: np.ndarray, leg: str, times_s: np.ndarray | None, seed: np.ndarray | None):
    """``leg_ik.solve_leg_ik`` for a numerical profile: an ``IKSolution``."""
    from .leg_ik import LIMIT_TOL_RAD, IKSolution, solve_leg_ik

    approx = table_profile(profile)
    reachable = within_reach(approx, as_table_targets(profile, approx, poses, leg))
    start = solve_leg_ik(approx, reachable, leg=leg, times_s=times_s, seed=seed).q
    q, left, _ = solve(profile, poses, start, leg)
    q = _in_limits_from_other_starts(profile, approx, poses, reachable, q, left, leg)
    bad = left > REACH_TOL_M
    if bad.any():
        worst = int(np.argmax(left))
        e, _ = _error(profile, q[worst:worst + 1], poses[worst:worst + 1], leg)
        t = None if times_s is None else float(times_s[worst])
        raise UnreachablePoseError(leg, t, float(np.linalg.norm(e[0, :3])),
                                   f"the numerical IK stops {np.linalg.norm(e[0, :3]) * 1000:.1f} mm and "
                                   f"{np.degrees(np.linalg.norm(e[0, 3:])):.2f} deg from the pose")
    wrapped = np.mod(q + np.pi, 2 * np.pi) - np.pi
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    excess = np.maximum(0.0, np.maximum(lo - wrapped, wrapped - hi))
    excess[excess < LIMIT_TOL_RAD] = 0.0
    return IKSolution(q=wrapped, limit_excess_rad=excess)


__all__ = ["solve", "solve_leg", "table_profile", "TOLERANCE", "MAX_ITERATIONS"]
