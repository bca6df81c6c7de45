"""The multi-mass ZMP (Eq. 4.3) of a cycle as the compliant servos would walk it.

A Dynamixel is a P controller: it gives tau = k (q_goal - q), so under the torque tau the
analysis predicts, each joint settles short of its goal by tau / k (k: the joint's
stiffness, ``kinematics.actuators.joint_stiffness_nm_per_rad``; 520 N m/rad on CHARLI-2's
single-servo ankles at compliance slope 16). With the stance foot flat where the plan puts
it, those deflections move the body instead: the pelvis is re-found from the stance foot
through the deflected leg, every mass is placed from the deflected legs, and the ZMP follows
from their accelerations. First order: the torques are the rigid plan's, not re-solved for
the deflected motion.
"""

from __future__ import annotations

import numpy as np

from ..kinematics.zmp import GRAVITY
from .analysis import GaitResult, robot_model


#: the deflection follows the torque over about this long, not at once [s]: a torque that
#: jumps at a touchdown would otherwise move the legs' masses within a sample (an
#: acceleration of tens of g, a ZMP kilometres away)
SETTLE_S = 0.04


def periodic_smooth(x: np.ndarray, dt: float, sigma_s: float) -> np.ndarray:
    """A Gaussian moving average of width ``sigma_s`` [s] along axis 1 of (2, n, ...) samples
    of one cycle, wrapping at its ends (by FFT: the cycle is periodic)."""
    n = x.shape[1]
    if sigma_s <= 0 or n < 3:
        return x.copy()
    f = np.fft.rfftfreq(n, dt)
    gain = np.exp(-0.5 * (2 * np.pi * f * sigma_s) ** 2)
    shape = (1, -1) + (1,) * (x.ndim - 2)
    return np.fft.irfft(np.fft.rfft(x, axis=1) * gain.reshape(shape), n=n, axis=1)


def deflected_joint_angles(result: GaitResult, stiffness_nm_per_rad: np.ndarray,
                           settle_s: float = SETTLE_S) -> np.ndarray:
    """(2, n, 6) the joint angles under the predicted torques [rad]: q - tau / k, the
    deflection tau / k smoothed over ``settle_s`` (:data:`SETTLE_S`)."""
    deflection = result.joint_torques / np.asarray(stiffness_nm_per_rad, dtype=float)
    return result.joint_angles - periodic_smooth(deflection, result.dt_s, settle_s)


def compliant_pelvis(result: GaitResult, frames_c: np.ndarray) -> np.ndarray:
    """(n, 4, 4) the pelvis with the feet down where the plan puts them and the legs deflected.

    Each loaded foot gives one pelvis, T_foot (T_hip T_foot_in_hip(q'))^-1; in double support
    they differ (the legs deflect differently) and are blended by the share of the ground
    force each foot carries (``result.contact_share``, continuous through the support
    exchange), the rotation made orthonormal again. In flight: the plan's pelvis.
    """
    n = result.time_s.shape[0]
    hips = np.zeros((2, 4, 4))
    hips[:] = np.eye(4)
    hips[:, 1, 3] = result._hip_y
    share = np.where(result.contact, result.contact_share, 0.0)  # (2, n)
    total = share.sum(axis=0)
    blend = np.zeros((n, 4, 4))
    for leg in (0, 1):
        foot_world = result.pelvis_in_world @ hips[leg] @ result.leg_frames_in_hip[leg, :, 7]
        from_leg = foot_world @ np.linalg.inv(hips[leg] @ frames_c[leg, :, 7])
        blend += (share[leg] / np.where(total > 0, total, 1.0))[:, None, None] * from_leg
    u, _, vt = np.linalg.svd(blend[:, :3, :3])
    blend[:, :3, :3] = u @ vt  # the nearest rotation to the blend
    blend[:, 3] = [0.0, 0.0, 0.0, 1.0]
    return np.where((total > 0)[:, None, None], blend, result.pelvis_in_world)


def acceleration(x: np.ndarray, dt: float) -> np.ndarray:
    """(n, ...) second differences along axis 0: (x[i+1] - 2 x[i] + x[i-1]) / dt^2 inside (the
    analysis' own central difference at 100 Hz), second-order one-sided at the two ends (the
    walk's world does not wrap: it moves on by a stride and a turn per cycle). n >= 4."""
    out = np.empty_like(x)
    out[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (dt * dt)
    out[0] = (2.0 * x[0] - 5.0 * x[1] + 4.0 * x[2] - x[3]) / (dt * dt)
    out[-1] = (2.0 * x[-1] - 5.0 * x[-2] + 4.0 * x[-3] - x[-4]) / (dt * dt)
    return out


def zmp_multimass_of(bodies: np.ndarray, acc: np.ndarray, masses: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """(n, 2) Eq. 4.3: x = (sum m (z'' + g) x - sum m x'' z) / sum m (z'' + g), and y alike."""
    w = masses * (acc[..., 2] + g)  # (n, B)
    x = ((w * bodies[..., 0]).sum(1) - (masses * acc[..., 0] * bodies[..., 2]).sum(1)) / w.sum(1)
    y = ((w * bodies[..., 1]).sum(1) - (masses * acc[..., 1] * bodies[..., 2]).sum(1)) / w.sum(1)
    return np.stack([x, y], axis=1)


def compliant_zmp(result: GaitResult, profile, stiffness_nm_per_rad: np.ndarray,
                  settle_s: float = SETTLE_S) -> np.ndarray:
    """(n, 2) the multi-mass ZMP of the cycle walked by the compliant servos (module doc)."""
    model = robot_model(profile)
    q_c = deflected_joint_angles(result, stiffness_nm_per_rad, settle_s)
    frames_c = model.leg_frames(np.ascontiguousarray(q_c))
    pelvis_c = compliant_pelvis(result, frames_c)
    bodies = model.body_positions(pelvis_c, frames_c)  # (n, B, 3)
    return zmp_multimass_of(bodies, acceleration(bodies, result.dt_s), model.body_masses)


__all__ = ["SETTLE_S", "compliant_zmp", "deflected_joint_angles", "periodic_smooth", "compliant_pelvis", "zmp_multimass_of",
           "acceleration"]
