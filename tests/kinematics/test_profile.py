"""Profile loading and validation (kinematics/profile.py).

The numbers the shipped profile must carry are typed in here from the dissertation
(Table 2.1, Table 5.1, Table 5.2) and the EX-106+ datasheet, not read back from the YAML.
"""

import json
import math

import numpy as np
import pytest
import yaml

from gaitdeck.kinematics.errors import InputError, ProfileError
from gaitdeck.kinematics.profile import JOINTS, LEGS, default_profile, load_profile, profile_from_dict

# Table 2.1: theta offset [deg], alpha [deg], a, d (link symbols resolved below)
TABLE_2_1 = [
    (90, 90, "0", "0"),
    (-90, -90, "0", "0"),
    (0, 0, "l3", "0"),
    (0, 0, "l4", "0"),
    (0, 90, "0", "0"),
    (0, 0, "l6", "0"),
]
# Table 5.1: mass per piece [kg]
TABLE_5_1_LEG = {"thigh": 1.729, "shin": 0.783, "foot": 0.886}
TABLE_5_1_UPPER = {"torso": 3.565, "upper_arm": 0.372, "forearm": 0.411, "head": 0.212}
TABLE_5_1_TOTAL = 12.139
# Table 5.2: Ixx, Iyy, Izz about the COM [kg m^2]
TABLE_5_2 = {
    "thigh": (0.020246, 0.021065, 0.001386),
    "shin": (0.011036, 0.011152, 0.000296),
    "foot": (0.001189, 0.003119, 0.003056),
    "torso": (0.076047, 0.069303, 0.018555),
    "upper_arm": (0.000725, 0.000726, 0.000184),
    "forearm": (0.002315, 0.002329, 0.000125),
    "head": (0.000395, 0.000463, 0.000181),
}


# --------------------------------------------------------------------------- shipped profile


def test_default_profile_loads_and_is_cached():
    """load_profile(None) and default_profile() give the same validated profile."""
    a = load_profile(None)
    b = default_profile()
    assert b is default_profile()
    assert a.name == b.name == "CHARLI-2"
    np.testing.assert_array_equal(a.dh_alpha_rad, b.dh_alpha_rad)


def test_dh_table_is_table_2_1(profile):
    """The D-H table in rad/m equals Table 2.1 typed in by hand."""
    links = {"0": 0.0, "l3": profile.l3, "l4": profile.l4, "l6": profile.l6}
    np.testing.assert_allclose(profile.dh_theta_offset_rad, [math.radians(r[0]) for r in TABLE_2_1], atol=1e-15)
    np.testing.assert_allclose(profile.dh_alpha_rad, [math.radians(r[1]) for r in TABLE_2_1], atol=1e-15)
    np.testing.assert_allclose(profile.dh_a_m, [links[r[2]] for r in TABLE_2_1], atol=1e-15)
    np.testing.assert_allclose(profile.dh_d_m, [links[r[3]] for r in TABLE_2_1], atol=1e-15)
    # Eq. 2.8
    np.testing.assert_array_equal(profile.foot_rotation, [[0, 0, -1], [0, 1, 0], [1, 0, 0]])
    assert profile.leg_length_m == pytest.approx(profile.l3 + profile.l4 + profile.l6, abs=1e-15)


def test_masses_and_inertias_are_table_5_1_and_5_2(profile):
    """Leg and upper-body masses/inertias equal Tables 5.1/5.2; total is 12.139 kg."""
    legs = {b.name: b for b in profile.leg_bodies}
    assert set(legs) == set(TABLE_5_1_LEG)
    for name, m in TABLE_5_1_LEG.items():
        assert legs[name].mass_kg == pytest.approx(m, abs=1e-12)
        np.testing.assert_allclose(legs[name].inertia_kg_m2, np.diag(TABLE_5_2[name]), atol=1e-12)
    upper = {b.name: b for b in profile.upper_bodies}
    for name, b in upper.items():
        kind = name.replace("_left", "").replace("_right", "")
        assert b.mass_kg == pytest.approx(TABLE_5_1_UPPER[kind], abs=1e-12)
        np.testing.assert_allclose(b.inertia_kg_m2, np.diag(TABLE_5_2[kind]), atol=1e-12)
    assert sum(b.mass_kg for b in profile.upper_bodies) == pytest.approx(5.343, abs=1e-9)  # Table 5.1 sub total
    assert profile.total_mass_kg == pytest.approx(TABLE_5_1_TOTAL, abs=1e-9)
    assert profile.summary()["masses_kg"]["total"] == pytest.approx(TABLE_5_1_TOTAL, abs=1e-9)


def test_leg_bodies_ride_on_the_right_joints(profile):
    """Thigh on hip pitch, shin on the knee, foot on ankle roll (Fig. 3.1 masses)."""
    on = {b.name: JOINTS[b.joint_index] for b in profile.leg_bodies}
    assert on == {"thigh": "hip_pitch", "shin": "knee", "foot": "ankle_roll"}


def test_units_and_limits_converted_to_si(profile):
    """Degrees in the file become radians; the order is JOINTS."""
    deg = {"hip_yaw": (-45, 45), "hip_roll": (-30, 30), "hip_pitch": (-62, 20), "knee": (0, 82),
           "ankle_pitch": (-60, 60), "ankle_roll": (-30, 30)}
    for i, j in enumerate(JOINTS):
        assert profile.joint_min_rad[i] == pytest.approx(deg[j][0] * math.pi / 180, abs=1e-15)
        assert profile.joint_max_rad[i] == pytest.approx(deg[j][1] * math.pi / 180, abs=1e-15)
    assert profile.hip_origin_in_pelvis("left")[1] == pytest.approx(profile.hip_spacing_m / 2)
    assert profile.hip_origin_in_pelvis("right")[1] == pytest.approx(-profile.hip_spacing_m / 2)
    assert LEGS == ("right", "left")


def test_actuator_values_from_datasheet(profile):
    """Stall torque and no-load speed scaled 14.8/18.5 from the EX-106+ datasheet (10.9 N m, 91 rpm)."""
    scale = 14.8 / 18.5
    servos = {"hip_yaw": 1, "hip_roll": 2, "hip_pitch": 2, "knee": 2, "ankle_pitch": 1, "ankle_roll": 1}
    ratio = {"hip_yaw": 1, "hip_roll": 3, "hip_pitch": 3, "knee": 3, "ankle_pitch": 1, "ankle_roll": 1}
    for i, j in enumerate(JOINTS):
        assert profile.max_joint_torque_nm[i] == pytest.approx(servos[j] * 10.9 * scale * ratio[j], rel=1e-12)
        assert profile.max_joint_speed_rad_s[i] == pytest.approx(91 * 2 * math.pi / 60 * scale / ratio[j], rel=1e-12)
        act = profile.actuators[i]
        assert act.servo.torque_constant_nm_per_a == pytest.approx(10.9 / 7.0, rel=1e-12)
        assert act.servo.standby_current_a == pytest.approx(0.055)
    assert profile.max_joint_torque_nm[1] == pytest.approx(52.32, rel=1e-12)  # 2 x 8.72 x 3
    assert profile.supply_voltage_v == 14.8


def test_sole_corners_ccw_around_centre(profile_dict):
    """Each foot's four sole corners are counter-clockwise (positive shoelace area = length x
    width) around its centre; the left sole is the right one's mirror image."""
    profile_dict["sole"]["center_offset"]["value"] = [0.02, -0.015]  # the right sole 15 mm outboard
    profile = profile_from_dict(profile_dict)
    corners = profile.sole_corners_in_foot()
    assert corners.shape == (2, 4, 2)
    for leg, c in zip(LEGS, corners):
        x, y = c[:, 0], c[:, 1]
        area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        assert area == pytest.approx(profile.sole_length_m * profile.sole_width_m, rel=1e-12)
        np.testing.assert_allclose(c.mean(axis=0), profile.sole_centre_of(leg), atol=1e-15)
    np.testing.assert_allclose(profile.sole_centre_of("left"), [0.02, 0.015])


def test_summary_is_json_ready(profile):
    """summary() serialises to JSON and names every joint in order."""
    s = json.loads(json.dumps(profile.summary()))
    assert [j["name"] for j in s["joints"]] == list(JOINTS)
    assert s["legs"] == ["right", "left"]


def test_json_profile_loads(tmp_path, profile_dict, profile):
    """The same document written as JSON loads to the same numbers."""
    path = tmp_path / "p.json"
    path.write_text(json.dumps(profile_dict))
    p = load_profile(path)
    np.testing.assert_array_equal(p.dh_alpha_rad, profile.dh_alpha_rad)
    assert p.total_mass_kg == profile.total_mass_kg


# --------------------------------------------------------------------------- malformed profiles


def _set(path, value):
    def edit(d):
        *head, last = path
        for k in head:
            d = d[k]
        d[last] = value
    return edit


def _delete(path):
    def edit(d):
        *head, last = path
        for k in head:
            d = d[k]
        del d[last]
    return edit


def _swap_alpha(i, j):
    def edit(d):
        rows = d["dh"]["rows"]
        rows[i]["alpha_deg"], rows[j]["alpha_deg"] = rows[j]["alpha_deg"], rows[i]["alpha_deg"]
    return edit


# (id, edit, expected field, a fragment the reason must contain)
MALFORMED = [
    ("missing_link", _delete(("links", "l3")), "links.l3", "required"),
    ("missing_top_level", _delete(("actuators",)), "actuators", "required"),
    ("missing_source", _delete(("bodies", "thigh", "mass", "source")), "bodies.thigh.mass.source", "required"),
    ("negative_mass", _set(("bodies", "thigh", "mass", "value"), -1.729), "bodies.thigh.mass.value", "greater than 0"),
    ("zero_mass", _set(("upper_body", "head", "mass", "value"), 0.0), "upper_body.head.mass.value", "greater than 0"),
    ("negative_length", _set(("links", "l4", "value"), -0.3), "links.l4.value", "greater than 0"),
    ("nan_length", _set(("links", "l3", "value"), float("nan")), "links.l3.value", "finite"),
    ("inf_hip_spacing", _set(("hip_spacing", "value"), float("inf")), "hip_spacing.value", "finite"),
    ("nan_com", _set(("bodies", "shin", "com", "value"), [0.0, float("nan"), -0.42]), "bodies.shin.com.value", "finite"),
    ("nan_joint_limit", _set(("joints", "knee", "max_deg"), float("nan")), "joints.knee.max_deg", "finite"),
    ("negative_inertia", _set(("bodies", "foot", "inertia", "value"), [0.001, -0.003, 0.003]),
     "bodies.foot.inertia.value", "not positive definite"),
    ("triangle_inertia", _set(("bodies", "thigh", "inertia", "value"), [0.001, 0.001, 0.003]),
     "bodies.thigh.inertia.value", "triangle inequality"),
    ("products_not_definite", _set(("upper_body", "head", "inertia", "value"), [0.001, 0.001, 0.001, 0.002, 0, 0]),
     "upper_body.head.inertia.value", "not positive definite"),
    ("inertia_four_values", _set(("bodies", "foot", "inertia", "value"), [0.001, 0.001, 0.001, 0.0]),
     "bodies.foot.inertia.value", "tuple"),
    ("foot_rotation_reflection", _set(("dh", "foot_rotation"), [[0, 0, 1], [0, 1, 0], [1, 0, 0]]),
     "dh.foot_rotation", "rotation"),
    ("foot_rotation_scaled", _set(("dh", "foot_rotation"), [[0, 0, -2], [0, 1, 0], [1, 0, 0]]),
     "dh.foot_rotation", "rotation"),
    ("foot_rotation_sheared", _set(("dh", "foot_rotation"), [[0, 0.1, -1], [0, 1, 0], [1, 0, 0]]),
     "dh.foot_rotation", "rotation"),
    ("joint_min_equals_max", _set(("joints", "knee", "min_deg"), 82), "joints.knee", "below"),
    ("joint_min_above_max", _set(("joints", "hip_yaw", "min_deg"), 50), "joints.hip_yaw", "below"),
    ("joint_range_beyond_gear", _set(("joints", "hip_roll"), {"min_deg": -45, "max_deg": 45, "source": "x"}),
     "joints.hip_roll", "83.7"),
    ("unknown_servo_model", _set(("actuators", "joints", "hip_yaw", "model"), "MX-64"),
     "actuators.joints.hip_yaw.model", "unknown servo model"),
    ("too_many_servos", _set(("actuators", "joints", "knee", "servos"), 5), "actuators.joints.knee.servos", "4"),
    ("zero_gear_ratio", _set(("actuators", "joints", "knee", "gear_ratio"), 0), "actuators.joints.knee.gear_ratio",
     "greater than 0"),
    ("bad_schema_version", _set(("schema_version",), 2), "schema_version", "1"),
    ("unknown_field", _set(("wheels",), 4), "wheels", "not permitted"),
    ("five_dh_rows", lambda d: d["dh"]["rows"].pop(), "dh.rows", "6"),
    ("unknown_link_symbol", _set(("dh", "rows", 2, "a"), "l9"), "dh.rows.2.a", ""),
    ("empty_source", _set(("links", "l6", "source"), ""), "links.l6.source", "at least 1"),
]


@pytest.mark.parametrize("edit, field, reason", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_profile_names_field_and_reason(profile_dict, edit, field, reason):
    """Each malformation raises ProfileError whose .field is that field and whose reason says why."""
    edit(profile_dict)
    with pytest.raises(ProfileError) as info:
        profile_from_dict(profile_dict)
    err = info.value
    assert isinstance(err, InputError) and isinstance(err, ValueError)
    assert err.field.startswith(field), f"field {err.field!r} should name {field!r} (reason: {err.reason})"
    assert reason.lower() in err.reason.lower()
    assert str(err).startswith(err.field + ": ")
    assert err.to_dict() == {"field": err.field, "reason": err.reason}


# Non-trivial swaps of two alpha values of Table 2.1 (values differ), each a different chain.
ALPHA_SWAPS = [(0, 1), (0, 2), (1, 4), (2, 4), (1, 5), (0, 5), (4, 5)]


@pytest.mark.parametrize("i, j", ALPHA_SWAPS, ids=[f"rows{i + 1}{j + 1}" for i, j in ALPHA_SWAPS])
def test_dh_table_not_table_2_1_structure_refused(profile_dict, i, j):
    """Swapping two different alpha values gives another chain: refused with field dh.rows.

    (Rows 5 and 6 swapped put the ankle-roll axis parallel to ankle pitch: the leg loses a
    degree of freedom, so it is not Table 2.1's structure either.)
    """
    rows = profile_dict["dh"]["rows"]
    assert rows[i]["alpha_deg"] != rows[j]["alpha_deg"]
    _swap_alpha(i, j)(profile_dict)
    with pytest.raises(ProfileError) as info:
        profile_from_dict(profile_dict)
    assert info.value.field == "dh.rows"
    assert "Table 2.1" in info.value.reason


def test_dh_table_with_changed_theta_offset_refused(profile_dict):
    """Hip-roll offset 0 instead of -90 deg twists the chain: refused."""
    profile_dict["dh"]["rows"][1]["theta_offset_deg"] = 0
    with pytest.raises(ProfileError) as info:
        profile_from_dict(profile_dict)
    assert info.value.field == "dh.rows"


@pytest.mark.parametrize("doc", [[1, 2, 3], "CHARLI-2", 42, None])
def test_non_mapping_document(doc):
    """A document that is not a mapping is refused at the top level (empty field)."""
    with pytest.raises(ProfileError) as info:
        profile_from_dict(doc)
    assert info.value.field == ""
    assert "mapping" in info.value.reason


def test_unreadable_file(tmp_path):
    """A missing file and a directory are refused with the path and the OS reason."""
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ProfileError) as info:
        load_profile(missing)
    assert str(missing) in info.value.reason and "No such file" in info.value.reason
    with pytest.raises(ProfileError) as info:
        load_profile(tmp_path)
    assert str(tmp_path) in info.value.reason


@pytest.mark.parametrize("name, text, kind", [("bad.yaml", "a: [1, 2\nb: }", "YAML"), ("bad.json", "{bad json", "JSON")])
def test_invalid_yaml_or_json(tmp_path, name, text, kind):
    """Unparseable text is refused naming the file, the format and where it breaks."""
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ProfileError) as info:
        load_profile(path)
    assert str(path) in info.value.reason
    assert f"is not valid {kind}: " in info.value.reason and "line " in info.value.reason


@pytest.mark.parametrize("text", ["", "- 1\n- 2\n", "just a string\n"])
def test_yaml_that_is_not_a_mapping(tmp_path, text):
    """Empty and non-mapping YAML documents are refused, not crashed on."""
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(ProfileError) as info:
        load_profile(path)
    assert "mapping" in info.value.reason


def test_modified_valid_profile_roundtrip(tmp_path, profile_dict):
    """A valid edit (longer shin, 1:2 knee gear) loads with the new numbers."""
    profile_dict["links"]["l4"]["value"] = 0.32
    profile_dict["actuators"]["joints"]["knee"]["gear_ratio"] = 2
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(profile_dict))
    p = load_profile(path)
    assert p.l4 == 0.32 and p.dh_a_m[3] == 0.32
    assert p.max_joint_torque_nm[3] == pytest.approx(2 * 10.9 * 14.8 / 18.5 * 2, rel=1e-12)
