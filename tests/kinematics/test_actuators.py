"""Actuator model (kinematics/actuators.py, section 6.2).

Reference numbers are worked out by hand from the EX-106+ datasheet (10.9 N m stall and
7 A stall current at 18.5 V, 91 rpm no-load, 55 mA standby), the 14.8 V supply, and the
drive layout of section 6.2.2 (two servos through 1:3 gears on hip roll, hip pitch and knee).
"""

import json
import math

import numpy as np
import pytest

from gaitdeck.kinematics.actuators import available_torque, energy_table, joint_current
from gaitdeck.kinematics.profile import JOINTS

SCALE = 14.8 / 18.5  # datasheet values are at 18.5 V
SERVOS = np.array([1, 2, 2, 2, 1, 1])
RATIO = np.array([1, 3, 3, 3, 1, 1])
STALL_SERVO = 10.9 * SCALE  # 8.72 N m
NO_LOAD_SERVO = 91 * 2 * math.pi / 60 * SCALE  # rad/s at the servo shaft
KT = 10.9 / 7.0  # N m / A
STANDBY = 0.055  # A


def test_stall_torque_at_zero_speed(profile):
    """At rest each joint gives servos x stall x ratio: 8.72 N m direct, 52.32 N m for the dual 1:3 joints."""
    got = available_torque(profile, np.zeros(6))
    np.testing.assert_allclose(got, SERVOS * STALL_SERVO * RATIO, rtol=1e-12)
    np.testing.assert_allclose(got, [8.72, 52.32, 52.32, 52.32, 8.72, 8.72], rtol=1e-12)


def test_zero_torque_at_no_load_speed(profile):
    """At the joint's no-load speed (servo no-load / ratio) and beyond, no torque is left; either sign."""
    w0 = NO_LOAD_SERVO / RATIO
    np.testing.assert_allclose(profile.max_joint_speed_rad_s, w0, rtol=1e-12)
    for factor in (1.0, -1.0, 1.5, -7.0):
        np.testing.assert_allclose(available_torque(profile, factor * w0), 0.0, atol=1e-12)


def test_linear_torque_speed_line(profile, rng):
    """Between the ends the torque falls linearly with |speed|: tau_stall (1 - |w| / w0)."""
    w0 = NO_LOAD_SERVO / RATIO
    frac = rng.uniform(-1, 1, size=(3, 50, 6))
    got = available_torque(profile, frac * w0)
    assert got.shape == (3, 50, 6)
    np.testing.assert_allclose(got, SERVOS * STALL_SERVO * RATIO * (1 - np.abs(frac)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(available_torque(profile, 0.5 * w0), 0.5 * SERVOS * STALL_SERVO * RATIO, rtol=1e-12)


def test_standby_current_at_zero_torque(profile):
    """No load: every servo draws its 55 mA standby current."""
    np.testing.assert_allclose(joint_current(profile, np.zeros(6)), SERVOS * STANDBY, rtol=1e-12)


def test_current_at_stall_torque(profile):
    """At the joint stall torque each servo draws its stall current at 14.8 V (7 A x 0.8 = 5.6 A) plus standby."""
    got = joint_current(profile, SERVOS * STALL_SERVO * RATIO)
    np.testing.assert_allclose(got, SERVOS * (STANDBY + 5.6), rtol=1e-12)
    np.testing.assert_allclose(got[[0, 1]], [5.655, 11.31], rtol=1e-12)


def test_current_hand_values(profile):
    """10 N m on the knee: each of two servos gives 10 / (2 x 3) N m and draws that / k_t; sign does not matter."""
    tau = np.array([2.0, -10.0, 4.0, 10.0, -3.0, 0.5])
    per_servo_torque = np.abs(tau) / (SERVOS * RATIO)
    expected = SERVOS * (STANDBY + per_servo_torque / KT)
    got = joint_current(profile, tau)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert got[3] == pytest.approx(2 * 0.055 + 2 * (10 / 6) / (10.9 / 7), rel=1e-12)
    np.testing.assert_allclose(joint_current(profile, -tau), got, rtol=0)
    assert joint_current(profile, np.zeros((2, 7, 6))).shape == (2, 7, 6)


def test_energy_table_hand_values(profile):
    """Constant currents per leg and joint: rows average the legs, P = 14.8 V x I, E = P x window;
    mechanical power = mean over samples of the sum of |tau omega| over both legs."""
    n = 30
    right = np.array([0.3, 1.2, 1.0, 1.1, 0.4, 0.2])
    left = np.array([0.5, 1.0, 1.2, 0.9, 0.2, 0.4])
    current = np.stack([np.tile(right, (n, 1)), np.tile(left, (n, 1))])
    torque = np.full((2, n, 6), 2.0)
    speed = np.full((2, n, 6), -3.0)
    speed[:, ::2] = 3.0
    table = energy_table(profile, current, torque, speed, window_s=9.0)
    one_leg = (right + left) / 2
    assert [r.joint for r in table.rows] == list(JOINTS)
    np.testing.assert_allclose([r.current_a for r in table.rows], one_leg, rtol=1e-12)
    np.testing.assert_allclose([r.power_w for r in table.rows], 14.8 * one_leg, rtol=1e-12)
    np.testing.assert_allclose([r.energy_j for r in table.rows], 14.8 * one_leg * 9.0, rtol=1e-12)
    assert table.total_current_a == pytest.approx(one_leg.sum(), rel=1e-12)
    assert table.total_power_w == pytest.approx(14.8 * one_leg.sum(), rel=1e-12)
    assert table.total_energy_j == pytest.approx(14.8 * one_leg.sum() * 9.0, rel=1e-12)
    assert table.mechanical_power_w == pytest.approx(12 * 2.0 * 3.0, rel=1e-12)
    assert table.window_s == 9.0 and table.supply_voltage_v == 14.8
    np.testing.assert_allclose([r["current_a"] for r in table.per_leg["right"]], right, rtol=1e-12)
    np.testing.assert_allclose([r["energy_j"] for r in table.per_leg["left"]], 14.8 * left * 9.0, rtol=1e-12)
    d = json.loads(json.dumps(table.to_dict()))
    assert d["total"]["energy_j"] == pytest.approx(table.total_energy_j, rel=1e-12)


def test_energy_of_a_standing_robot(profile):
    """Holding zero torque the servos draw only standby: 9 servos per leg x 55 mA, both legs averaged."""
    n = 10
    current = joint_current(profile, np.zeros((2, n, 6)))
    table = energy_table(profile, current, np.zeros((2, n, 6)), np.zeros((2, n, 6)), window_s=9.0)
    assert table.total_current_a == pytest.approx(9 * 0.055, rel=1e-12)
    assert table.total_energy_j == pytest.approx(14.8 * 9 * 0.055 * 9.0, rel=1e-12)
    assert table.mechanical_power_w == 0.0
