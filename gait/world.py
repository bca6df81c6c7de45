"""Where the feet stood (footprints), the walking frame's world pose at any instant, and the
pelvis and foot poses of a walking-frame path.

The walking frame W follows one law per phase of the exact contact schedule
(:mod:`gait.contact_events`), written in time rather than in samples so that it is the same
at every sample rate and between samples (what the stencil of :mod:`gait.stencil` needs):

- single support: the stance foot's world pose F is held, W(t) = F o foot(t)^-1 (section 4.3);
- double support: both feet are pinned where they touched down, and the pelvis hands over from
  the constraint of the foot that carried before to that of the foot that carries after by a
  smoothstep in time, S(u) = u^2 (3 - 2 u), u = (t - t_on) / (t_off - t_on); a relative motion
  of the feet while both are down (the fight of section 4.3) is shared over the double support
  and measured as a double-support conflict, never hidden;
- flight: W keeps the pose and velocity it had at lift-off.

A foot is pinned at its exact touchdown instant, W(t_on) o foot(t_on), so W is continuous at
every contact change. The pins of one cycle are found once, from a single support (or any
phase with a foot down), and the next cycle is the same motion moved by the cycle's
displacement D: W(t + T) = D o W(t). The numbers are reported with W the identity at t = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contact_events import ContactSchedule
from .params import GaitParams
from .trajectory import LEGS, feet_trajectory

__all__ = ["Footprint", "WalkPlan", "footprints", "pelvis_and_foot_poses", "walk_plan", "planar_compose",
           "planar_inverse"]


def planar_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a o b for planar poses (..., 3) = (x, y, yaw) [m, rad] (broadcast)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out[..., 0] = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    out[..., 1] = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    out[..., 2] = a[..., 2] + b[..., 2]
    return out


def planar_inverse(a: np.ndarray) -> np.ndarray:
    """a^-1 for planar poses (..., 3)."""
    a = np.asarray(a, dtype=float)
    out = np.empty(a.shape)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    out[..., 0] = -(c * a[..., 0] + s * a[..., 1])
    out[..., 1] = s * a[..., 0] - c * a[..., 1]
    out[..., 2] = -a[..., 2]
    return out


def _smoothstep(u: np.ndarray) -> np.ndarray:
    """u^2 (3 - 2 u), not clipped: outside [0, 1] it continues the double support's law smoothly
    (a stencil point beyond a phase end follows the law of the phase its centre is in)."""
    return u * u * (3.0 - 2.0 * u)


def _planar_feet(params: GaitParams, times_s: np.ndarray) -> np.ndarray:
    """(2, Q, 3) each foot's (x, y, yaw) in W at ``times_s``."""
    ft = feet_trajectory(params, np.asarray(times_s, dtype=float))
    return np.concatenate([ft.position_in_walk[..., :2], ft.yaw_in_walk[..., None]], axis=2)


@dataclass(frozen=True)
class WalkPlan:
    """The walking frame's law over one cycle, phase by phase (see the module docstring).

    Phases are the schedule's pieces with the two halves of a phase cut at t = 0 joined:
    start_s, end_s (L,) [s] cover [start_s[0], start_s[0] + T) (start_s[0] <= 0); down (L, 2);
    carrier (L,) the foot W is pinned to at the phase's start (the foot alone down; in double
    support the one that carried before; -1 in flight) and heir (L,) the one at its end (in
    double support the one that carries after); pins (L, 2, 3) each down foot's world pose
    (NaN where up); lift_pose, lift_velocity (L, 3) W and dW/dt at a flight's start;
    displacement (3,) D, W(t + T) = D o W(t); all in the frame where W(0) is the identity.
    """

    params: GaitParams
    period_s: float
    start_s: np.ndarray
    end_s: np.ndarray
    down: np.ndarray
    carrier: np.ndarray
    heir: np.ndarray
    pins: np.ndarray
    lift_pose: np.ndarray
    lift_velocity: np.ndarray
    displacement: np.ndarray

    def phase_of(self, times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(phase index (Q,), whole cycles j (Q,)): t - j T lies in that phase of the cycle."""
        t = np.asarray(times_s, dtype=float)
        cycles = np.floor((t - self.start_s[0]) / self.period_s)
        local = t - cycles * self.period_s
        phase = np.clip(np.searchsorted(self.start_s, local, side="right") - 1, 0, len(self.start_s) - 1)
        return phase, cycles.astype(np.int64)

    def walk_at(self, times_s: np.ndarray, phase: np.ndarray | None = None,
                feet_in_walk: np.ndarray | None = None) -> np.ndarray:
        """W (Q, 3) [m, rad] at ``times_s`` (Q,), each under the law of its own phase, or of
        ``phase`` (Q,) when given (a stencil point follows its centre's phase: the law is then
        continued beyond the phase's ends). feet_in_walk: (2, Q, 3) the feet's (x, y, yaw) in W at
        those times, when already evaluated."""
        t = np.asarray(times_s, dtype=float)
        own, cycles = self.phase_of(t)
        if phase is None:
            phase = own
        else:  # the cycle the phase belongs to, for a point just beyond its ends
            cycles = np.round((t - self.start_s[phase] - (self.end_s[phase] - self.start_s[phase]) / 2)
                              / self.period_s).astype(np.int64)
        local = t - cycles * self.period_s
        feet = _planar_feet(self.params, local) if feet_in_walk is None else feet_in_walk
        walk = _law(self, phase, local, feet)
        return _repeat(self.displacement, cycles, walk)

    def stance_at(self, times_s: np.ndarray) -> np.ndarray:
        """(Q,) the foot W is pinned to: the foot alone down; in double support the one that
        carried before (the older); -1 in flight."""
        return self.carrier[self.phase_of(times_s)[0]]

    def double_support_slip(self, times_s: np.ndarray, feet_in_walk: np.ndarray) -> np.ndarray:
        """(Q,) how far the feet have moved relative to each other since the double support
        they are in began [m] (0 outside double support); feet_in_walk (2, Q, 3) at ``times_s``."""
        phase, _ = self.phase_of(times_s)
        both = self.down[phase].all(axis=1)
        out = np.zeros(phase.shape[0])
        if both.any():
            began = _planar_feet(self.params, self.start_s[phase[both]])
            rel = feet_in_walk[0, both, :2] - feet_in_walk[1, both, :2]
            out[both] = np.hypot(*(rel - (began[0, :, :2] - began[1, :, :2])).T)
        return out


def _constraint(pin: np.ndarray, foot: np.ndarray) -> np.ndarray:
    """The W that holds a foot at its pin: F o foot^-1."""
    return planar_compose(pin, planar_inverse(foot))


def _law(plan: WalkPlan, phase: np.ndarray, t: np.ndarray, feet: np.ndarray) -> np.ndarray:
    """W (Q, 3) under each phase's law at cycle-local times t (Q,), feet (2, Q, 3) in W."""
    q = t.shape[0]
    walk = np.zeros((q, 3))
    carrier, heir = plan.carrier[phase], plan.heir[phase]
    rows = np.arange(q)
    on = carrier >= 0
    if on.any():
        c, h = carrier[on], heir[on]
        w_from = _constraint(plan.pins[phase[on], c], feet[c, rows[on]])
        w_to = _constraint(plan.pins[phase[on], h], feet[h, rows[on]])
        span = plan.end_s[phase[on]] - plan.start_s[phase[on]]
        weight = np.where(c == h, 0.0, _smoothstep((t[on] - plan.start_s[phase[on]]) / span))
        step = w_to - w_from
        step[:, 2] = (step[:, 2] + np.pi) % (2 * np.pi) - np.pi  # the short way round
        walk[on] = w_from + weight[:, None] * step
    off = ~on
    if off.any():
        walk[off] = plan.lift_pose[phase[off]] + plan.lift_velocity[phase[off]] * (t[off] - plan.start_s[phase[off]])[:, None]
    return walk


def _compose_one(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a o b for two planar poses (3,) (scalar arithmetic: the plan's per-phase steps)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def _law_one(plan: WalkPlan, phase: int, t: float, feet: np.ndarray) -> np.ndarray:
    """W (3,) under one phase's law at one cycle-local time t, feet (2, 3) in W (what
    :func:`_law` does for many)."""
    carrier, heir = int(plan.carrier[phase]), int(plan.heir[phase])
    if carrier < 0:
        return plan.lift_pose[phase] + plan.lift_velocity[phase] * (t - plan.start_s[phase])

    def held(leg):  # F o foot^-1
        f = feet[leg]
        c, s = math.cos(f[2]), math.sin(f[2])
        return _compose_one(plan.pins[phase, leg], np.array([-(c * f[0] + s * f[1]), s * f[0] - c * f[1], -f[2]]))

    w_from = held(carrier)
    if carrier == heir:
        return w_from
    w_to = held(heir)
    step = w_to - w_from
    step[2] = (step[2] + math.pi) % (2 * math.pi) - math.pi
    u = (t - plan.start_s[phase]) / (plan.end_s[phase] - plan.start_s[phase])
    return w_from + _smoothstep(u) * step


def _repeat(displacement: np.ndarray, cycles: np.ndarray, walk: np.ndarray) -> np.ndarray:
    """D^j o W for each row (j may be negative)."""
    out = walk.copy()
    for j in np.unique(cycles):
        if j == 0:
            continue
        d = np.zeros(3)
        step = displacement if j > 0 else planar_inverse(displacement)
        for _ in range(abs(int(j))):
            d = planar_compose(d, step)
        rows = cycles == j
        out[rows] = planar_compose(d, walk[rows])
    return out


def walk_plan(params: GaitParams, schedule: ContactSchedule) -> WalkPlan:
    """The walking frame's law for one cycle of ``params`` (its exact ``schedule``)."""
    period = schedule.period_s
    start, end, down = schedule.start_s.copy(), schedule.end_s.copy(), schedule.down.copy()
    if len(start) > 1 and np.array_equal(down[0], down[-1]):  # one phase cut at t = 0: join its halves
        start = np.concatenate([[start[-1] - period], start[1:-1]])
        end = np.concatenate([[end[0]], end[1:-1]])
        down = np.concatenate([down[:1], down[1:-1]])
    count = len(start)
    carrier = np.full(count, -1, dtype=np.int64)
    heir = np.full(count, -1, dtype=np.int64)
    for i in range(count):
        if not down[i].any():
            continue
        if down[i].all():
            before, after = down[i - 1], down[(i + 1) % count]
            carrier[i] = int(np.argmax(before)) if before.sum() == 1 else 0
            heir[i] = int(np.argmax(after)) if after.sum() == 1 else carrier[i]
        else:
            carrier[i] = heir[i] = int(np.argmax(down[i]))
    pins = np.full((count, 2, 3), np.nan)
    lift_pose, lift_velocity = np.zeros((count, 3)), np.zeros((count, 3))
    plan = WalkPlan(params, period, start, end, down, carrier, heir, pins, lift_pose, lift_velocity, np.zeros(3))
    with_foot = [i for i in range(count) if down[i].any()]
    if not with_foot:  # never a foot down: W stays where it is
        return plan
    single = [i for i in with_foot if down[i].sum() == 1]
    first = single[0] if single else with_foot[0]
    # integrate one cycle from the first phase's start, W = identity there, then the first phase again
    h = 1e-6  # a flight's velocity: the central difference of the law before it, at its lift-off
    feet_at = _planar_feet(params, np.concatenate([start[first:first + 1], end, end - h, end + h, [0.0]]))
    feet_end, feet_before, feet_after = (feet_at[:, 1 + j * count:1 + (j + 1) * count] for j in range(3))
    for leg in np.flatnonzero(down[first]):
        pins[first, leg] = feet_at[leg, 0]  # identity o foot
    again = np.full((2, 3), np.nan)
    for step in range(1, count + 1):  # phases first+1 .. count-1, 0 .. first-1 (a cycle on), first again
        prev, i = (first + step - 1) % count, (first + step) % count
        w_b = _law_one(plan, prev, end[prev], feet_end[:, prev])  # on the previous phase's clock
        target = again if step == count else pins[i]
        for leg in np.flatnonzero(down[i]):
            target[leg] = pins[prev, leg] if down[prev, leg] else _compose_one(w_b, feet_end[leg, prev])
        if not down[i].any():  # a flight (never the first phase): the pose and velocity at lift-off
            w_lo = _law_one(plan, prev, end[prev] - h, feet_before[:, prev])
            w_hi = _law_one(plan, prev, end[prev] + h, feet_after[:, prev])
            lift_pose[i], lift_velocity[i] = w_b, (w_hi - w_lo) / (2 * h)
    displacement = _repeat_shift(pins[first], again, down[first])
    # pins of the phases before ``first`` were found one cycle late: bring them back by D^-1
    back = planar_inverse(displacement)
    for i in range(first):
        for leg in np.flatnonzero(down[i]):
            pins[i, leg] = planar_compose(back, pins[i, leg])
        if not down[i].any():
            lift_pose[i] = planar_compose(back, lift_pose[i])
            lift_velocity[i] = _rotate(back[2], lift_velocity[i])
    plan = WalkPlan(params, period, start, end, down, carrier, heir, pins, lift_pose, lift_velocity, displacement)
    # re-origin: W(0) is the identity (t = 0 lies in the cycle the phases cover: start_s[0] <= 0)
    w0 = _law_one(plan, int(np.searchsorted(start, 0.0, side="right") - 1), 0.0, feet_at[:, -1])
    inv = planar_inverse(w0)
    pins = np.where(np.isnan(pins), np.nan, planar_compose(inv, np.nan_to_num(pins)))
    lift_pose = np.where(down.any(axis=1)[:, None], 0.0, planar_compose(inv, lift_pose))
    lift_velocity = np.where(down.any(axis=1)[:, None], 0.0, _rotate(inv[2], lift_velocity))
    # D is a motion of W in its own cycle: conjugated by the re-origin, W0^-1 D W0
    displacement = planar_compose(planar_compose(inv, displacement), w0)
    return WalkPlan(params, period, start, end, down, carrier, heir, pins, lift_pose, lift_velocity, displacement)


def _rotate(yaw: float, velocity: np.ndarray) -> np.ndarray:
    """A planar velocity (..., 3) seen from a frame turned by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    v = np.asarray(velocity, dtype=float)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def _repeat_shift(pins_then: np.ndarray, pins_again: np.ndarray, down: np.ndarray) -> np.ndarray:
    """D with pin_again = D o pin_then for the first phase's (first) down foot."""
    leg = int(np.flatnonzero(down)[0])
    return planar_compose(pins_again[leg], planar_inverse(pins_then[leg]))


@dataclass(frozen=True)
class Footprint:
    """One contact of one foot: where it stood and when [m, rad, s]."""

    leg: str
    t_on_s: float
    t_off_s: float
    x: float
    y: float
    yaw: float
    corners: np.ndarray  # (4, 2) sole rectangle in the world x-y plane
    slip_m: float  # how far the foot slid while down (double-support conflict), 0 when pinned

    def to_dict(self) -> dict:
        return {
            "leg": self.leg, "t_on_s": self.t_on_s, "t_off_s": self.t_off_s, "x": self.x, "y": self.y,
            "yaw": self.yaw, "corners": self.corners.tolist(), "slip_m": self.slip_m,
        }


def footprints(plan: WalkPlan, time_s: np.ndarray, feet_world: np.ndarray,
               corners_local: np.ndarray) -> tuple[Footprint, ...]:
    """One footprint per contact of a foot that overlaps the cycle [0, T): where the foot is
    pinned (its world pose at its exact touchdown) from its touchdown to its lift-off (exact
    instants; a contact across t = 0 or T is the same contact a cycle away). slip_m: how far
    the foot moves from there over the samples ``time_s`` (n,) of the contact, feet_world
    (2, n, 4) (a sliding double support); corners_local (2, 4, 2): each leg's sole corners."""
    period, count = plan.period_s, len(plan.start_s)
    out = []
    for leg in (0, 1):
        d = plan.down[:, leg]
        if d.all():  # never lifts: one contact over the whole cycle, where it stands at t = 0
            runs = [(0, count - 1, 0.0, period)]
        else:
            runs = []
            for i0 in np.flatnonzero(d & ~np.roll(d, 1)):
                last = i0
                while d[(last + 1) % count]:
                    last += 1
                runs.append((int(i0), last, float(plan.start_s[i0]),
                             float(plan.end_s[last % count] + period * (last // count))))
        for i0, _, t_on, t_off in runs:
            for j in (-1, 0, 1):
                on, off = t_on + j * period, t_off + j * period
                if not (on < period and off > 0.0):
                    continue
                pin = _repeat(plan.displacement, np.array([j]), plan.pins[i0, leg][None])[0]
                x, y, yaw = (float(v) for v in pin)
                c_, sn = math.cos(yaw), math.sin(yaw)
                corners = corners_local[leg] @ np.array([[c_, sn], [-sn, c_]]) + (x, y)
                inside = (time_s >= on) & (time_s < off)
                seg = feet_world[leg, inside, :2]
                slip = float(np.hypot(seg[:, 0] - x, seg[:, 1] - y).max()) if len(seg) else 0.0
                out.append(Footprint(leg=LEGS[leg], t_on_s=on, t_off_s=off, x=x, y=y, yaw=yaw,
                                     corners=corners, slip_m=slip))
    out.sort(key=lambda f: (f.t_on_s, f.leg))
    return tuple(out)


def pelvis_and_foot_poses(walk: np.ndarray, feet_in_walk: np.ndarray, feet_yaw: np.ndarray,
                          hip_height: float | np.ndarray, torso_pitch: float | np.ndarray,
                          hip_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis pose in the world and each foot's pose in its hip frame 0 (numpy reference).

    walk: (M, 3) walking frame (x, y, yaw); feet_in_walk: (2, M, 3) [m] (z = lift);
    feet_yaw: (2, M) [rad]; hip_height [m] and torso_pitch [rad]: one value or (M,), one a
    sample (a ramp between sets); hip_y: (2,) hip origin y in the pelvis frame [m].
    Returns pelvis (M, 4, 4) = W o T(0, 0, H) o Ry(pitch) and poses (2, M, 4, 4) with
    R = Ry(-pitch) Rz(yaw_foot), p = Ry(-pitch) (foot - hip) expressed in W.
    """
    height, pitch = np.asarray(hip_height, dtype=float), np.asarray(torso_pitch, dtype=float)
    c, s = np.cos(pitch), np.sin(pitch)
    ry = np.zeros(pitch.shape + (3, 3))  # (3, 3) or (M, 3, 3)
    ry[..., 0, 0], ry[..., 0, 2], ry[..., 1, 1], ry[..., 2, 0], ry[..., 2, 2] = c, s, 1.0, -s, c

    def rot_z(yaw):
        out = np.zeros(yaw.shape + (3, 3))
        out[..., 0, 0] = np.cos(yaw)
        out[..., 0, 1] = -np.sin(yaw)
        out[..., 1, 0] = np.sin(yaw)
        out[..., 1, 1] = np.cos(yaw)
        out[..., 2, 2] = 1.0
        return out

    m = walk.shape[0]
    pelvis = np.zeros((m, 4, 4))
    pelvis[:, :3, :3] = rot_z(walk[:, 2]) @ ry
    pelvis[:, :2, 3] = walk[:, :2]
    pelvis[:, 2, 3] = height
    pelvis[:, 3, 3] = 1.0
    poses = np.zeros((2, m, 4, 4))
    poses[..., :3, :3] = np.swapaxes(ry, -1, -2) @ rot_z(feet_yaw)
    hips = np.zeros((2, m, 3))
    hips[..., 1] = np.asarray(hip_y, dtype=float)[:, None]
    hips[..., 2] = height
    # row-vector form of Ry(-pitch) @ (foot - hip), each sample with its own Ry
    poses[..., :3, 3] = ((feet_in_walk - hips)[..., None, :] @ ry)[..., 0, :]
    poses[..., 3, 3] = 1.0
    return pelvis, poses
