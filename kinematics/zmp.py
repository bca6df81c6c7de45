"""Zero moment point, vectorised over samples: the inverted-pendulum ZMP of Eq. 4.5
(:func:`zmp_lipm`) and the exact ZMP of Eq. 4.1 from the ground wrench inverse dynamics
requires (:func:`zmp_from_wrench`). The concentrated-mass ZMP of Eq. 4.3 and the support
margin run compiled (``_kernels.zmp_multimass``, ``_kernels.support_margins``); their numpy
forms are in tests/kinematics/references.py.
"""

from __future__ import annotations

import numpy as np

GRAVITY = 9.81  # [m/s^2]


def zmp_lipm(com: np.ndarray, com_acc: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """Eq. 4.5: x_zmp = x_com - z_com / g * xdd_com (same for y). (N, 3) -> (N, 2) [m]."""
    return com[:, :2] - (com[:, 2:3] / g) * com_acc[:, :2]


def zmp_from_wrench(force: np.ndarray, moment_about_origin: np.ndarray) -> np.ndarray:
    """Eq. 4.1: the point on z = 0 where the ground wrench has no horizontal moment.

    force, moment_about_origin: (N, 3) ground reaction on the robot, moment about the world
    origin [N, N m]. Returns (N, 2) [m]; NaN where the vertical force is not positive.
    """
    fz = force[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        px = -moment_about_origin[:, 1] / fz
        py = moment_about_origin[:, 0] / fz
    out = np.stack([px, py], axis=1)
    out[fz <= 0] = np.nan
    return out
