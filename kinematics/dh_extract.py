"""Standard D-H parameters (Eq. 2.1) of a serial chain given by its joint axes as lines.

Given, at the chain's zero pose and in frame 0's coordinates, each revolute joint's axis as a
line (a point and a unit direction, joint i's direction being frame i-1's z) and the pose of
an end frame, :func:`dh_rows` places frames 1..6 by the usual rule (frame i on the common
normal of axes i and i+1, its x along that normal, the sign nearer the previous x; on
parallel axes the normal through the previous origin) and returns (theta_offset, alpha, a,
d) per row, the last row placing frame 6 at the end frame's origin, and the constant rotation
from frame 6 to the end frame (Eq. 2.8's role). The chain's FK is then Eq. 2.9 with these rows.
"""

from __future__ import annotations

import math

import numpy as np

PARALLEL_TOL = 1e-9  # |z_a x z_b| below this: parallel axes
MEET_TOL_M = 1e-9  # lines closer than this meet


def _angle_about(axis: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """The angle turning unit a into unit b about unit ``axis`` (a, b perpendicular to it)."""
    return math.atan2(float(np.cross(a, b) @ axis), float(a @ b))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def dh_rows(points: np.ndarray, axes: np.ndarray, x0: np.ndarray, end: np.ndarray):
    """((6, 4) rows theta_offset [rad], alpha [rad], a [m], d [m]; (3, 3) end rotation in
    frame 6). ``points`` (6, 3) and ``axes`` (6, 3): the joints' lines in frame 0 at the zero
    pose, frame 0's origin on the first line and its z the first axis; ``x0``: frame 0's x;
    ``end`` (4, 4): the end frame in frame 0 at the zero pose."""
    origin = np.asarray(points[0], dtype=float)
    z_prev, x_prev = _unit(np.asarray(axes[0], dtype=float)), _unit(np.asarray(x0, dtype=float))
    rows = []
    for i in range(1, 7):
        if i < 6:
            p, z = np.asarray(points[i], dtype=float), _unit(np.asarray(axes[i], dtype=float))
            n = np.cross(z_prev, z)
            if np.linalg.norm(n) < PARALLEL_TOL:  # parallel: the normal through the previous origin
                w = p - origin
                perp = w - (w @ z_prev) * z_prev
                x = _unit(perp) if np.linalg.norm(perp) > MEET_TOL_M else x_prev
                o = p + ((origin - p) @ z) * z  # on axis i+1, level with the previous origin (d = 0)
            else:
                # closest points of the lines (origin + s z_prev) and (p + t z)
                w = origin - p
                b = z_prev @ z
                t = ((z @ w) - b * (z_prev @ w)) / (1 - b * b)  # axis i+1's point nearest axis i
                c = p + t * z
                # the common normal is along n whether the lines meet or not (a = its signed
                # length); of its two signs the one nearer the last x, so that mirrored legs,
                # and lines that nearly meet, get the same rows
                x = _unit(n)
                if x @ x_prev < -1e-12:
                    x = -x
                o = c
        else:  # the end: frame 6 at its origin, z free (no next joint): x from axis 6 to it
            o = np.asarray(end[:3, 3], dtype=float)
            w = o - origin
            perp = w - (w @ z_prev) * z_prev
            x = _unit(perp) if np.linalg.norm(perp) > MEET_TOL_M else x_prev
            z = np.cross(x, np.cross(z_prev, x))  # alpha = 0: z6 = z5
            z = _unit(z) if np.linalg.norm(z) > PARALLEL_TOL else z_prev
        theta = _angle_about(z_prev, x_prev, x)
        d = float((o - origin) @ z_prev)
        a = float((o - origin) @ x)
        alpha = _angle_about(x, z_prev, z)
        rows.append((theta, alpha, a, d))
        origin, z_prev, x_prev = o, z, x
    frame6 = np.column_stack([x_prev, np.cross(z_prev, x_prev), z_prev])
    return np.array(rows), frame6.T @ np.asarray(end[:3, :3], dtype=float)


__all__ = ["dh_rows"]
