"""The Dynamixel models' motor data (hardware/dynamixel/models.py) against the robot profile."""

import math

import pytest

from gaitdeck.hardware.bench.bus import p2_profile
from gaitdeck.hardware.dynamixel.models import EX_106_PLUS, MX_106_2


def _servo_of(profile, name):
    servos = {a.servo.name: a.servo for a in profile.actuators}
    return servos[name]


@pytest.mark.parametrize(("model", "make_profile"), [(EX_106_PLUS, None), (MX_106_2, p2_profile)],
                         ids=["EX-106+ in charli2.yaml", "MX-106(2.0) in the protocol-2 what-if"])
def test_the_emulated_motor_line_is_the_one_the_profile_analyses(model, make_profile, profile):
    """Stall torque and no-load speed at the profile's supply voltage (DC motor: both scale with
    V), k_t and the servo range: what the torque analysis assumes is what the emulated servo does."""
    prof = make_profile() if make_profile else profile
    servo = _servo_of(prof, model.name)
    scale = prof.supply_voltage_v / model.spec_voltage_v
    assert servo.stall_torque_nm == pytest.approx(model.stall_torque_nm * scale, rel=1e-12)
    assert servo.no_load_speed_rad_s == pytest.approx(model.no_load_speed_rpm * 2 * math.pi / 60 * scale, rel=1e-12)
    assert servo.torque_constant_nm_per_a == pytest.approx(model.torque_constant_nm_per_a, rel=1e-12)
    assert servo.standby_current_a == pytest.approx(model.standby_current_a, rel=1e-12)
    assert servo.range_rad == pytest.approx(math.radians(model.position_range_deg), rel=1e-12)

