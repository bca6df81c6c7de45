"""The contact schedule of one cycle, exact: the instants where each foot lifts off and touches
down, solved from the z sums themselves rather than read off the samples.

A foot is down while its unclipped lift (the z sum of Eq. 4.7 plus ``z_ground_offset``) is
within ``CONTACT_TOLERANCE_M`` of the ground. In the cycle's phase theta = 2 pi f t the lift
less the tolerance is a real trigonometric polynomial

    g(theta) = c + sum_m (a_m sin(m theta) + b_m cos(m theta)),

and with z = e^(i theta), z^M g is a polynomial of degree 2M in z: its roots on the unit
circle are every instant where the foot's contact can change, none missed however short
(the reduction of a trigonometric polynomial to an algebraic one). Each root is polished by
Newton's method on g. The cycle is then cut at every root of both feet; each piece's contact is read at its
middle, so a root where g only touches zero, or a spurious one, changes nothing. Pieces
shorter than ``EVENT_TOLERANCE_S`` are merged into their neighbours: a lift-off and a
touchdown within it are one exchange (a gait whose feet swap at the same instant in exact
arithmetic, not a flight or a double support of a few nanoseconds).

Everything here depends on the parameters only, not on the analysis's sample rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import GaitParams
from .trajectory import CONTACT_TOLERANCE_M, LEGS, term_table

__all__ = ["EVENT_TOLERANCE_S", "ContactSchedule", "contact_schedule", "lift_polynomial"]

#: Two contact changes closer than this are one instant [s]: the contact tolerance alone
#: makes a double support of 2 tol / (lift speed), ~24 ns at 0.08 m/s, where exact
#: arithmetic has a swap at one instant; 10 us is a thousandth of a servo tick.
EVENT_TOLERANCE_S = 1e-5
#: Roots of z^M g this far from the unit circle are not real instants (|ln |z||; real roots sit
#: within ~1e-12 of it, a double root within ~1e-8).
_UNIT_CIRCLE_TOLERANCE = 1e-5

#: support_exchange, from benign to worst: each exchange of the stance foot passes through
#: both feet down / happens at one instant with no foot on both / passes through no foot down
EXCHANGES = ("none", "double_support", "instant", "flight")


def lift_polynomial(params: GaitParams, leg: int, terms=None) -> tuple[float, np.ndarray, np.ndarray]:
    """The lift of ``leg`` (0 right, 1 left) less the contact tolerance, as c + sum over
    m = 1..M of a_m sin(m theta) + b_m cos(m theta), theta = 2 pi f t: (c [m], a (M,) [m],
    b (M,) [m]). sin(m theta + phi) = cos(phi) sin(m theta) + sin(phi) cos(m theta).
    ``terms``: :func:`~gaitdeck.gait.trajectory.term_table` of ``params``, when already made."""
    mult, phase, weights = terms if terms is not None else term_table(params)
    w = weights[:, 4 + leg]  # the z column of the leg (x_R, x_L, y_R, y_L, z_R, z_L, ...)
    on = w != 0
    m = mult[on].astype(int)
    top = int(m.max()) if m.size else 0
    a = np.bincount(m - 1, w[on] * np.cos(phase[on]), minlength=top)
    b = np.bincount(m - 1, w[on] * np.sin(phase[on]), minlength=top)
    return params.z_ground_offset - CONTACT_TOLERANCE_M, a, b


def _g(theta: np.ndarray, c: float, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """g and dg/dtheta at ``theta`` (any shape)."""
    m = np.arange(1, a.shape[0] + 1)
    arg = np.asarray(theta)[..., None] * m
    s, co = np.sin(arg), np.cos(arg)
    return c + s @ a + co @ b, co @ (a * m) - s @ (b * m)


def _roots(c: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Every theta in [0, 2 pi) where g may cross zero, polished (sorted; may hold touches)."""
    # harmonics too small to move the lift by a rounding error are not part of the polynomial:
    # a leading coefficient of 1e-300 would overflow the companion matrix into NaN
    scale = max(abs(c), float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0)))
    top = a.shape[0]
    while top and math.hypot(a[top - 1], b[top - 1]) <= 1e-13 * scale:
        top -= 1
    a, b = a[:top], b[:top]
    if top == 0:
        return np.empty(0)
    # z^M g(z) = sum_j p_j z^j: p_{M+m} = (b_m - i a_m) / 2, p_{M-m} = (b_m + i a_m) / 2, p_M = c
    p = np.zeros(2 * top + 1, dtype=complex)
    p[top] = c
    p[top + 1:] = (b - 1j * a) / 2
    p[:top] = ((b + 1j * a) / 2)[::-1]
    companion = np.eye(2 * top, k=-1, dtype=complex)  # its eigenvalues are the roots (what np.roots does)
    companion[0] = -p[-2::-1] / p[-1]
    z = np.linalg.eigvals(companion)
    z = z[np.abs(np.log(np.abs(z) + 1e-300)) < _UNIT_CIRCLE_TOLERANCE]
    theta = np.mod(np.angle(z), 2 * np.pi)
    for _ in range(2):  # Newton on g itself; a step that runs away (a double root) is not taken
        g, dg = _g(theta, c, a, b)
        step = g / np.where(np.abs(dg) > 1e-12, dg, np.inf)
        theta = theta - np.where(np.abs(step) < 1e-3, step, 0.0)
    return np.sort(np.mod(theta, 2 * np.pi))


@dataclass(frozen=True)
class ContactSchedule:
    """The contact over one cycle as pieces of constant contact.

    start_s: (P,) piece starts [s], the first at 0; end_s: (P,) ends, the last at the period;
    down: (P, 2) bool, each foot (0 right, 1 left) on the ground in the piece.
    """

    period_s: float
    start_s: np.ndarray
    end_s: np.ndarray
    down: np.ndarray

    @property
    def duration_s(self) -> np.ndarray:
        return self.end_s - self.start_s

    @property
    def double_support_fraction(self) -> float:
        return float(self.duration_s[self.down.all(axis=1)].sum() / self.period_s)

    @property
    def flight_fraction(self) -> float:
        return float(self.duration_s[~self.down.any(axis=1)].sum() / self.period_s)

    def events(self) -> list[tuple[float, str, str]]:
        """(time [s], leg, "lift_off" | "touchdown") of every change, in time order (a change at
        t = 0 is the one from the end of the previous cycle)."""
        out = []
        for i in range(len(self.start_s)):
            before, after = self.down[i - 1], self.down[i]
            for leg in (0, 1):
                if before[leg] != after[leg]:
                    out.append((float(self.start_s[i]), LEGS[leg], "touchdown" if after[leg] else "lift_off"))
        return out

    def exchanges(self) -> list[tuple[float, str]]:
        """Each hand-over of the support from one foot to the other: (time [s] the new foot
        carries alone, how: "double_support" | "instant" | "flight"), over the cycle taken as
        periodic. Pieces with both feet down or none between two single supports say how."""
        single = [i for i in range(len(self.start_s)) if self.down[i].sum() == 1]
        out = []
        for j, i in enumerate(single):
            prev = single[j - 1]
            if int(np.argmax(self.down[prev])) == int(np.argmax(self.down[i])):
                continue  # the same foot again (after a flight or a double support): no hand-over
            between = [(prev + 1 + q) % len(self.start_s) for q in range((i - prev - 1) % len(self.start_s))]
            if any(not self.down[q].any() for q in between):
                how = "flight"
            elif between:
                how = "double_support"
            else:
                how = "instant"
            out.append((float(self.start_s[i]), how))
        return out

    @property
    def support_exchange(self) -> str:
        """The worst hand-over of the cycle (:data:`EXCHANGES`); "none" when the support never
        passes from one foot to the other (standing, or a foot that never lifts)."""
        kinds = [how for _, how in self.exchanges()]
        return max(kinds, key=EXCHANGES.index) if kinds else "none"


def contact_schedule(params: GaitParams) -> ContactSchedule:
    """The exact contact schedule of one cycle (see the module docstring)."""
    period = params.period_s
    terms = term_table(params)
    polys = [lift_polynomial(params, leg, terms) for leg in (0, 1)]
    cuts = np.sort(np.concatenate([_roots(*poly) for poly in polys] + [np.array([0.0, 2 * np.pi])]))
    tol = 2 * np.pi * EVENT_TOLERANCE_S / period
    keep = np.concatenate([[True], np.diff(cuts) > tol])
    cuts = cuts[keep]
    if cuts[-1] < 2 * np.pi:  # the last cut merged into its neighbour: the cycle ends at 2 pi
        cuts[-1] = 2 * np.pi
    mid = (cuts[:-1] + cuts[1:]) / 2
    down = np.stack([_g(mid, *poly)[0] <= 0 for poly in polys], axis=1)
    same = np.concatenate([[False], np.all(down[1:] == down[:-1], axis=1)])
    starts = cuts[:-1][~same] * (period / (2 * np.pi))
    ends = np.concatenate([starts[1:], [period]])  # the period itself: one piece is exactly the whole cycle
    return ContactSchedule(period, starts, ends, down[~same])
