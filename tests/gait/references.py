"""numpy references the gait tests compare the product with: the world integration sample by
sample (stance foot pinned, section 4.3), whose limit is the time law of gait/world.py, and the per-axis sums of
sinusoids written with the phase shift m pi instead of the sign rule of ``trajectory.term_table``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitdeck.gait.params import GaitParams


def axis_terms(params: GaitParams, axis: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, m, phi, left_shift) arrays of an axis's terms; left_shift is the left foot's
    extra phase [rad]: m pi for an anti-phase term (half a cycle later), 0 in phase."""
    spec = params.axis(axis)
    terms = spec.terms
    mult = np.array([t.multiple for t in terms], dtype=float)
    anti = np.array([(t.legs or spec.legs) == "anti_phase" for t in terms], dtype=bool)
    return (
        np.array([t.amplitude for t in terms], dtype=float),
        mult,
        np.array([t.phase for t in terms], dtype=float),
        np.where(anti, np.pi * mult, 0.0),
    )


def axis_sum(params: GaitParams, axis: str, times_s: np.ndarray) -> np.ndarray:
    """(2, N) s_a(t) for the right and the left foot (before offsets and clipping)."""
    amp, mult, phase, left_shift = axis_terms(params, axis)
    out = np.zeros((2, times_s.shape[0]))
    if amp.size == 0:
        return out
    omega = 2 * np.pi * params.frequency * mult  # (K,)
    arg = omega[None, :] * times_s[:, None] + phase[None, :]  # (N, K)
    sin_arg = np.sin(arg)
    out[0] = sin_arg @ amp
    # half a cycle later for anti-phase terms: a term of multiple m shifts its phase by m pi,
    # i.e. sin(arg + m pi) = (-1)^m sin(arg)
    out[1] = sin_arg @ (amp * np.cos(left_shift)) if left_shift.any() else out[0]
    return out


def se2_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a o b for (..., 3) planar poses (x, y, yaw)."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty(np.broadcast(a, b).shape)
    out[..., 0] = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    out[..., 1] = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    out[..., 2] = a[..., 2] + b[..., 2]
    return out


def se2_inverse(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out = np.empty(a.shape)
    out[..., 0] = -c * a[..., 0] - s * a[..., 1]
    out[..., 1] = s * a[..., 0] - c * a[..., 1]
    out[..., 2] = -a[..., 2]
    return out


def stance_schedule(contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which foot is pinned at each sample, and the index of each foot's last touchdown.

    contact: (2, M) bool. Returns ``stance`` (M,) int: 0 right, 1 left, -1 none; and
    ``touchdown`` (2, M) int, the sample where the current contact began (-1 before any).
    In double support the foot that touched down first is the stance foot (ties: right).
    """
    m = contact.shape[1]
    idx = np.arange(m)
    prev = np.concatenate([np.zeros((2, 1), dtype=bool), contact[:, :-1]], axis=1)
    onset = np.where(contact & ~prev, idx, -1)
    touchdown = np.maximum.accumulate(onset, axis=1)
    both = contact[0] & contact[1]
    stance = np.where(contact[0], 0, np.where(contact[1], 1, -1))
    stance = np.where(both, np.where(touchdown[0] <= touchdown[1], 0, 1), stance)
    return stance, touchdown


@dataclass(frozen=True)
class WorldPath:
    """Integrated world motion over the samples of a window.

    walk_in_world: (M, 3) planar pose (x, y, yaw) of the walking frame [m, rad];
    feet_in_world: (2, M, 4) x, y, z, yaw of each foot [m, rad]; stance: (M,) 0 / 1 / -1;
    contact_start: (2, M) index of the sample where the current contact of each foot began
    (within the window; -1 where not in contact).
    """

    walk_in_world: np.ndarray
    feet_in_world: np.ndarray
    stance: np.ndarray
    contact_start: np.ndarray


def _smoothstep(x: np.ndarray) -> np.ndarray:
    return x * x * (3.0 - 2.0 * x)


def _blend(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Planar poses a -> b by weight w (N,) (yaw difference taken on the short way)."""
    d = b - a
    d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return a + w[:, None] * d


def integrate_world(feet_planar: np.ndarray, lift: np.ndarray, contact: np.ndarray, stance: np.ndarray,
                    origin_index: int, first_index: int = 0) -> WorldPath:
    """Pin stance feet and integrate the walking frame W.

    feet_planar: (2, M, 3) foot poses (x, y, yaw) in W; lift: (2, M) [m]; contact: (2, M);
    stance: (M,) from :func:`stance_schedule` (computed with enough history that double
    support at the window start is resolved).

    Single support: W = F o foot^-1 with the stance foot's world pose F fixed. Double
    support: the pelvis hands over from the old foot's constraint to the new one's with a
    smoothstep weight over the double-support time, so a mismatch between the feet (a
    conflict) is shared over that time instead of becoming a velocity jump at one sample;
    the mismatch itself is reported by :func:`double_support_slip`. Flight keeps the last
    velocity. Integration starts at ``first_index`` (a single-support sample before the
    window of interest); the result is expressed so that W is the identity at ``origin_index``.
    """
    m = stance.shape[0]
    walk = np.zeros((m, 3))
    code = contact[0].astype(np.int8) + 2 * contact[1].astype(np.int8)
    cut = np.flatnonzero(np.diff(code[first_index:])) + 1 + first_index
    starts = np.concatenate([[first_index], cut])
    ends = np.concatenate([cut, [m]])
    current = np.zeros(3)  # W at the start of the run
    pinned = [None, None]  # world pose of each foot while it is down
    for s, e in zip(starts, ends):
        c = code[s]
        stop = min(e + 1, m)  # one sample more seeds the next run
        if c == 0:  # flight: keep the last velocity
            vel = walk[s - 1] - walk[s - 2] if s - first_index >= 2 else np.zeros(3)
            seg = current + vel * np.arange(0, stop - s)[:, None]
            pinned = [None, None]
        elif c in (1, 2):
            leg = c - 1
            if pinned[leg] is None:
                pinned[leg] = se2_compose(current, feet_planar[leg, s])
            pinned[1 - leg] = None
            seg = se2_compose(pinned[leg], se2_inverse(feet_planar[leg, s:stop]))
        else:  # double support: hand over from the older foot to the newer one
            old = int(stance[s])
            new = 1 - old
            if pinned[old] is None:
                pinned[old] = se2_compose(current, feet_planar[old, s])
            if pinned[new] is None:
                pinned[new] = se2_compose(current, feet_planar[new, s])
            w_old = se2_compose(pinned[old], se2_inverse(feet_planar[old, s:stop]))
            w_new = se2_compose(pinned[new], se2_inverse(feet_planar[new, s:stop]))
            frac = np.clip((np.arange(s, stop) - s + 1) / (e - s + 1), 0.0, 1.0)
            seg = _blend(w_old, w_new, _smoothstep(frac))
            pinned[old] = None  # it lifts at the end of the run
        walk[s:e] = seg[: e - s]
        current = seg[-1] if stop > e else seg[-1]
    walk[:first_index] = walk[first_index]
    walk = se2_compose(se2_inverse(walk[origin_index]), walk)

    feet = np.empty((2, m, 4))
    feet_xy_yaw = se2_compose(walk[None], feet_planar)
    feet[..., 0:2] = feet_xy_yaw[..., 0:2]
    feet[..., 2] = lift
    feet[..., 3] = feet_xy_yaw[..., 2]
    idx = np.arange(m)
    prev = np.concatenate([np.zeros((2, 1), dtype=bool), contact[:, :-1]], axis=1)
    start = np.maximum.accumulate(np.where(contact & ~prev, idx, -1), axis=1)
    start = np.where(contact, start, -1)
    return WorldPath(walk, feet, stance, start)


def double_support_slip(feet_planar: np.ndarray, contact: np.ndarray) -> tuple[float, int]:
    """Largest motion of the feet relative to each other while both are down [m].

    feet_planar: (2, M, 3) in the walking frame; contact: (2, M). The relative position of
    the two soles must stay fixed in double support (section 4.3). Returns (slip, sample
    index where it is largest; -1 if there is no double support).
    """
    d = double_support_slip_track(feet_planar, contact)
    if not d.any():
        return 0.0, -1
    i = int(np.argmax(d))
    return float(d[i]), i


def double_support_slip_track(feet_planar: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """(M,) per sample: how far the feet have moved relative to each other since the current
    double support began [m] (0 outside double support)."""
    both = contact[0] & contact[1]
    rel = feet_planar[0, :, :2] - feet_planar[1, :, :2]
    idx = np.arange(both.shape[0])
    prev = np.concatenate([[False], both[:-1]])
    start = np.maximum.accumulate(np.where(both & ~prev, idx, 0))
    return np.where(both, np.hypot(*(rel - rel[start]).T), 0.0)
