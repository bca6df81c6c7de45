"""The compliant multi-mass ZMP (gait/compliance.py): the servo deflection law against the
MuJoCo robot standing, the rigid limit against the analysis, and a deflection's first-order
effect against a hand computation."""

from __future__ import annotations

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.compliance import (
    acceleration, compliant_zmp, deflected_joint_angles, periodic_smooth, zmp_multimass_of,
)
from gaitdeck.gait.player import stand_params
from gaitdeck.gait.presets import get_preset
from gaitdeck.kinematics.actuators import joint_stiffness_nm_per_rad


def test_the_deflection_is_what_the_mujoco_servos_give_standing(profile):
    """q - goal = -tau / k for the P-law servos: the physics backend standing at a stand pose
    settles there, to 0.1 mrad, under the torques the analysis predicts."""
    from gaitdeck.hardware.backends.base import JointCommand
    from gaitdeck.hardware.backends.mujoco_model import ModelOptions
    from gaitdeck.hardware.backends.physics import PhysicsBackend

    params = stand_params(get_preset("forward_walk"))
    plan = analyze(params, profile)
    k = joint_stiffness_nm_per_rad(profile, ModelOptions().compliance_slope_ticks)
    goal = plan.joint_angles[:, 0]
    backend = PhysicsBackend(profile)
    m = backend.open(goal)
    for _ in range(100):
        m = backend.step(JointCommand(goal), 0.01)
    predicted = deflected_joint_angles(plan, k, settle_s=0.0)[:, 0]
    np.testing.assert_allclose(m.position_rad, predicted, atol=1e-4)
    assert np.abs(m.position_rad - goal).max() > 5e-4  # the deflection is there to see


def test_the_stiffness_through_gears_and_servos_in_parallel(profile):
    k = joint_stiffness_nm_per_rad(profile, 16.0)
    a = profile.actuators
    expected = [x.servos * x.gear_ratio ** 2 * x.servo.stall_torque_nm / (16.0 * x.servo.resolution_rad) for x in a]
    np.testing.assert_allclose(k, expected)
    assert k[0] == pytest.approx(520, rel=0.01) and k[2] == pytest.approx(9368, rel=0.01)
    with pytest.raises(ValueError, match="compliance_slope_ticks"):
        joint_stiffness_nm_per_rad(profile, 0.0)


def test_rigid_servos_give_the_analysis_zmp(profile):
    """Infinitely stiff servos: the analysis' multi-mass ZMP, wherever the analysis took plain
    central differences (it uses its contact-law stencil at contact changes)."""
    plan = analyze(get_preset("forward_walk"), profile)
    rigid = compliant_zmp(plan, profile, np.full(6, 1e15))
    d = np.linalg.norm(rigid - plan.zmp_multimass, axis=1)
    assert np.percentile(d, 80) < 1e-6


def test_the_multimass_formula_on_a_point_mass():
    """One mass at height h accelerating at a: the ZMP is x - a h / (z'' + g) (Eq. 4.3)."""
    bodies = np.array([[[0.1, -0.2, 0.6]]])
    acc = np.array([[[1.0, -0.5, 0.3]]])
    z = zmp_multimass_of(bodies, acc, np.array([2.0]), g=9.81)
    np.testing.assert_allclose(z[0], [0.1 - 1.0 * 0.6 / 10.11, -0.2 + 0.5 * 0.6 / 10.11])


def test_smoothing_and_acceleration_on_known_signals():
    t = np.arange(100) * 0.01
    x = np.sin(2 * np.pi * t)[None, :, None]
    smooth = periodic_smooth(x, 0.01, 0.04)  # a 1 Hz sine through a Gaussian of 40 ms
    np.testing.assert_allclose(smooth, x * np.exp(-0.5 * (2 * np.pi * 0.04) ** 2), atol=1e-12)
    np.testing.assert_allclose(periodic_smooth(x, 0.01, 0.0), x)
    q = 3.0 * t ** 2  # x'' = 6, exact for second differences of a quadratic
    np.testing.assert_allclose(acceleration(q, 0.01), 6.0, atol=1e-9)
