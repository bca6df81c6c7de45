"""The profile's servo map: joint -> Dynamixel servos (ID, direction, offset, model), bus defaults."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitdeck.kinematics.errors import ProfileError
from gaitdeck.kinematics.profile import JOINTS, LEGS, profile_from_dict

DUAL = ("hip_roll", "hip_pitch", "knee")


def test_shipped_map_has_every_servo_once(profile):
    sm = profile.servo_map
    assert (sm.protocol, sm.baud_rate) == (1, 1_000_000)
    assert len(sm.servos) == 18 and len(set(sm.ids)) == 18
    for leg in LEGS:
        for j, joint in enumerate(JOINTS):
            servos = sm.of_joint(leg, joint)
            assert len(servos) == profile.actuators[j].servos
            assert all(s.model == "EX-106+" and s.gear_ratio == profile.actuators[j].gear_ratio for s in servos)
    assert sm.by_id(6).name == "right.knee"
    with pytest.raises(KeyError, match="no servo with ID 99"):
        sm.by_id(99)


def test_shipped_map_is_marked_assumed(profile_dict):
    doc = profile_dict["servo_map"]
    assert doc["source"].startswith("assumed:")
    assert "assumed" in doc["bus"]["source"]


def test_pairs_turn_opposite_ways_and_legs_mirror(profile):
    sm = profile.servo_map
    for leg in LEGS:
        for joint in DUAL:
            a, b = sm.of_joint(leg, joint)
            assert a.direction == -b.direction and a.offset_rad == pytest.approx(-b.offset_rad)
    for joint in JOINTS:
        right, left = sm.of_joint("right", joint)[0], sm.of_joint("left", joint)[0]
        assert left.direction == (right.direction if joint == "hip_yaw" else -right.direction)


def test_every_joint_range_fits_in_its_servos_range(profile):
    """The offsets centre the joint ranges: a goal inside the joint limits is never clamped."""
    half = math.radians(251.0) / 2
    for s in profile.servo_map.servos:
        j = s.joint_index
        ends = s.servo_rad(np.array([profile.joint_min_rad[j], profile.joint_max_rad[j]]))
        assert np.abs(ends).max() <= half + 1e-12, s


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 17), st.floats(-1.5, 1.5))
def test_servo_angle_round_trip(profile, index, joint_rad):
    s = profile.servo_map.servos[index]
    servo = s.servo_rad(joint_rad)
    assert s.joint_rad(servo) == pytest.approx(joint_rad, abs=1e-12)
    assert servo - s.offset_rad == pytest.approx(s.direction * s.gear_ratio * joint_rad, abs=1e-12)


def test_summary_carries_the_map(profile):
    sm = json.loads(json.dumps(profile.summary()))["servo_map"]
    assert sm["protocol"] == 1 and len(sm["servos"]) == 18
    assert sm["servos"][0] == {"id": 1, "joint": "right.hip_yaw", "direction": 1, "offset_rad": 0.0,
                               "model": "EX-106+", "gear_ratio": 1.0}
    assert sm["walk_speed_rad_s"] is None and sm["stand_speed_rad_s"] == pytest.approx(10 * 2 * math.pi / 60)


def test_a_profile_without_a_servo_map_loads(profile_dict):
    del profile_dict["servo_map"]
    p = profile_from_dict(profile_dict)
    assert p.servo_map is None and p.summary()["servo_map"] is None


def test_speeds_and_per_servo_model(profile_dict):
    profile_dict["servo_map"]["walk_speed_rpm"] = 60
    profile_dict["servo_map"]["legs"]["left"]["knee"][0]["model"] = "EX-106+"
    sm = profile_from_dict(profile_dict).servo_map
    assert sm.walk_speed_rad_s == pytest.approx(2 * math.pi)
    assert sm.by_id(16).model == "EX-106+"


def _edit(path, value):
    def edit(d):
        node = d["servo_map"]
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return edit


def _add_model(name):
    def edit(d):
        d["actuators"]["models"][name] = d["actuators"]["models"]["EX-106+"]
        d["servo_map"]["legs"]["right"]["knee"][1]["model"] = name
    return edit


def _drop_servo(d):
    d["servo_map"]["legs"]["left"]["hip_pitch"].pop()


# (id, edit, expected field, a fragment of the reason)
MALFORMED = [
    ("duplicate_id", _edit(("legs", "left", "knee", 1, "id"), 6), "servo_map.legs.left.knee.1.id",
     "already used by right.knee"),
    ("count_mismatch", _drop_servo, "servo_map.legs.left.hip_pitch", "actuators.joints.hip_pitch.servos says 2"),
    ("unknown_model", _edit(("legs", "right", "ankle_roll", 0, "model"), "AX-12"),
     "servo_map.legs.right.ankle_roll.0.model", "unknown servo model 'AX-12'"),
    ("model_not_the_joints", _add_model("EX-106"), "servo_map.legs.right.knee.1.model", "differs from"),
    ("direction_zero", _edit(("legs", "right", "hip_yaw", 0, "direction"), 0), "servo_map.legs.right.hip_yaw.0.direction",
     "-1 or 1"),
    ("broadcast_id", _edit(("legs", "right", "hip_yaw", 0, "id"), 254), "servo_map.legs.right.hip_yaw.0.id", "252"),
    ("nan_offset", _edit(("legs", "right", "knee", 0, "offset_deg"), float("nan")),
     "servo_map.legs.right.knee.0.offset_deg", "finite"),
    ("protocol_3", _edit(("bus", "protocol"), 3), "servo_map.bus.protocol", "1 or 2"),
    ("zero_baud", _edit(("bus", "baud"), 0), "servo_map.bus.baud", "greater than 0"),
    ("missing_bus_source", lambda d: d["servo_map"]["bus"].pop("source"), "servo_map.bus.source", "required"),
    ("missing_joint", lambda d: d["servo_map"]["legs"]["left"].pop("ankle_pitch"),
     "servo_map.legs.left.ankle_pitch", "required"),
    ("empty_joint", _edit(("legs", "left", "knee"), []), "servo_map.legs.left.knee", "at least 1"),
    ("negative_stand_speed", _edit(("stand_speed_rpm",), -1), "servo_map.stand_speed_rpm", "greater than 0"),
    ("unknown_field", _edit(("legs", "right", "knee", 0, "reverse"), True), "servo_map.legs.right.knee.0.reverse",
     "not permitted"),
]


@pytest.mark.parametrize("edit, field, reason", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_servo_map_names_field_and_reason(profile_dict, edit, field, reason):
    edit(profile_dict)
    with pytest.raises(ProfileError) as info:
        profile_from_dict(profile_dict)
    assert info.value.field == field, info.value
    assert reason.lower() in info.value.reason.lower(), info.value.reason


def test_servo_registers_come_from_the_profile_with_return_delay_0_by_default(profile_dict):
    from gaitdeck.kinematics.profile import DEFAULT_REGISTERS

    regs = profile_from_dict(profile_dict).servo_map.registers
    assert regs["cw_compliance_slope"] == regs["ccw_compliance_slope"] == 16 and regs["return_delay_time"] == 0
    assert list(regs)[0] == "return_delay_time"  # file order: the order they are written in
    del profile_dict["servo_map"]["registers"]
    assert dict(profile_from_dict(profile_dict).servo_map.registers) == DEFAULT_REGISTERS == {"return_delay_time": 0}
    profile_dict["servo_map"]["registers"] = {"Compliance Slope": {"value": 16, "source": "x"}}
    with pytest.raises(ProfileError, match="servo_map.registers.*not a control-table item name"):
        profile_from_dict(profile_dict)
    profile_dict["servo_map"]["registers"] = {"cw_compliance_slope": {"value": -1, "source": "x"}}
    with pytest.raises(ProfileError, match="servo_map.registers.cw_compliance_slope.value"):
        profile_from_dict(profile_dict)
