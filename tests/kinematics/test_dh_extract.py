"""D-H rows from axis lines (kinematics/dh_extract.py) against the chain's product of
exponentials: random chains, and the special cases (parallel, intersecting, coincident axes)."""

from __future__ import annotations

import numpy as np
import pytest

from gaitdeck.kinematics.dh_extract import dh_rows
from gaitdeck.kinematics.leg_fk import foot_pose_of_rows  # Eq. 2.9, itself checked against pinocchio
from gaitdeck.kinematics.urdf_file import axis_angle


def _poe(points, axes, end, q):
    """T(q) = prod_i exp(screw_i q_i) T(0): each joint turns everything after it about its line."""
    out = []
    for qs in q:
        t = np.eye(4)
        for p, a, qi in zip(points, axes, qs):
            m = np.eye(4)
            m[:3, :3] = axis_angle(a, qi)
            m[:3, 3] = p - m[:3, :3] @ p
            t = t @ m
        out.append(t @ end)
    return np.array(out)


def _random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r)) * (1 if np.linalg.det(q * np.sign(np.diag(r))) > 0 else -1)


@pytest.mark.parametrize("kind", ["random", "leg with offsets", "table 2.1"])
def test_dh_rows_reproduce_the_chain(kind, rng):
    for _ in range(20):
        if kind == "random":
            points, axes = rng.normal(size=(6, 3)) * 0.2, rng.normal(size=(6, 3))
            axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        else:
            axes = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]], dtype=float)
            points = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, -0.3], [0, 0, -0.6], [0, 0, -0.6]])
            if kind == "leg with offsets":  # hip axes not meeting, knee ahead, ankle axes apart (in the x-z plane)
                points = points + np.array([[0, 0, 0], [0.02, 0, -0.01], [0.0, 0.013, -0.03], [0.015, 0.02, 0],
                                            [-0.01, -0.01, 0], [0.0, 0, -0.025]]) * rng.uniform(0.5, 1.5)
        points[0] = [0, 0, 0] if kind != "random" else points[0]
        if kind == "random":  # frame 0: origin on the first line, z along it
            r0 = _random_rotation(rng)
            r0 = np.column_stack([np.cross(np.cross(axes[0], r0[:, 0]), axes[0]), np.cross(axes[0], np.cross(
                np.cross(axes[0], r0[:, 0]), axes[0])), axes[0]])
            x0 = r0[:, 0] / np.linalg.norm(r0[:, 0])
        else:
            x0 = np.array([1.0, 0, 0])
        end = np.eye(4)
        end[:3, :3] = _random_rotation(rng) if kind == "random" else np.eye(3)
        end[:3, 3] = points[5] + (rng.normal(size=3) * 0.1 if kind == "random" else [0.02, 0, -0.05])
        rows, end_rot = dh_rows(points, axes, x0, end)
        q = rng.uniform(-2, 2, size=(10, 6))
        base = np.eye(4)
        base[:3, :3] = np.column_stack([x0, np.cross(axes[0], x0), axes[0]])
        base[:3, 3] = points[0]
        # the chain in frame 0's coordinates: D-H gives the end in frame 0
        np.testing.assert_allclose(base @ foot_pose_of_rows(rows, end_rot, q), _poe(points, axes, end, q), atol=1e-9)
        np.testing.assert_allclose(base @ foot_pose_of_rows(rows, end_rot, np.zeros((1, 6)))[0], end, atol=1e-12)
