"""URDF import (kinematics/urdf_import.py, urdf_legs.py): the profile's FK, IK and COM against
pinocchio on the original file, for robots the test writes (tests/kinematics/urdf_robots.py)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from gaitdeck.kinematics.leg_fk import foot_pose_in_hip
from gaitdeck.kinematics.leg_ik import solve_leg_ik
from gaitdeck.kinematics.profile import JOINTS, LEGS, profile_from_dict
from gaitdeck.kinematics.robot_model import RobotModel
from gaitdeck.kinematics.urdf_file import UrdfError, rpy_matrix
from gaitdeck.kinematics.urdf_import import import_urdf, import_urdf_file
from gaitdeck.kinematics.urdf_legs import NotClosedFormError
from gaitdeck.kinematics.xacro_expand import expand_xacro

from .urdf_robots import Variant, humanoid_urdf

GOOD = {
    "plain": Variant(),
    "rotated frames, reversed axes": Variant(seed=1, rotated_frames=True, reversed_axes=True),
    "knee and ankle offsets, bent at zero": Variant(seed=2, knee_forward_m=0.015, ankle_forward_m=-0.01,
                                                    knee_bent_rad=0.5, foot_pitch_rad=-0.15),
    "fixed joints, arms and a head": Variant(seed=3, rotated_frames=True, reversed_axes=True, fixed_joints=True,
                                             arms_and_head=True, knee_forward_m=0.01, knee_bent_rad=0.3),
    "numerical: hip and ankle axes apart": Variant(seed=4, rotated_frames=True, reversed_axes=True, arms_and_head=True,
                                                   roll_below_m=0.02, ankle_gap_m=0.015, knee_forward_m=0.01,
                                                   knee_bent_rad=0.2),
    "numerical: knee and ankle beside the hip's plane": Variant(seed=6, rotated_frames=True, reversed_axes=True,
                                                                 ankle_side_m=0.012, knee_forward_m=0.01),
}
NUMERICAL = "numerical: hip and ankle axes apart"
LATERAL = "numerical: knee and ankle beside the hip's plane"


def _imported(v: Variant):
    text = humanoid_urdf(v)
    result = import_urdf(text, "testbot.urdf")
    profile = profile_from_dict(result.document)
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())  # the trunk a body: its mass counts
    return text, result, profile, model


def _urdf_q(model, result, q_legs: dict[str, np.ndarray]) -> np.ndarray:
    q = pin.neutral(model)
    for side in LEGS:
        for name, value in zip(result.chains[side].joints, q_legs[side]):
            q[model.joints[model.getJointId(name)].idx_q] = value
    return q


def _random_in_limits(model, result, rng, n: int) -> dict[str, np.ndarray]:
    out = {}
    for side in LEGS:
        lo = np.array([model.lowerPositionLimit[model.joints[model.getJointId(j)].idx_q] for j in result.chains[side].joints])
        hi = np.array([model.upperPositionLimit[model.joints[model.getJointId(j)].idx_q] for j in result.chains[side].joints])
        out[side] = rng.uniform(lo, hi, size=(n, 6))
    return out


def _foot_in_trunk(profile, side: str, theta: np.ndarray) -> np.ndarray:
    """The profile's Table 2.1 FK, placed by the import record: hip centre, foot frame, foot link."""
    rec = profile.source_file.imported.legs
    leg = getattr(rec, side)
    hip = np.eye(4)
    hip[:3, 3] = leg.hip_centre
    foot = np.eye(4)
    foot[:3, :3] = rpy_matrix(*leg.foot_rpy)
    foot[:3, 3] = leg.foot_xyz
    return hip @ foot_pose_in_hip(profile, theta, side) @ foot


def _table_angles(profile, side: str, q: np.ndarray) -> np.ndarray:
    rec = getattr(profile.source_file.imported.legs, side)
    sign = np.array([getattr(rec, j).sign for j in JOINTS])
    offset = np.radians([getattr(rec, j).offset_deg for j in JOINTS])
    return sign * q + offset


@pytest.mark.parametrize("name", GOOD)
def test_profile_fk_equals_pinocchio_on_the_file(name, rng):
    _, result, profile, model = _imported(GOOD[name])
    data = model.createData()
    q_legs = _random_in_limits(model, result, rng, 40)
    for side in LEGS:
        foot = model.getFrameId(result.chains[side].foot)
        theta = _table_angles(profile, side, q_legs[side])
        mine = _foot_in_trunk(profile, side, theta)
        for k in range(40):
            pin.framesForwardKinematics(model, data, _urdf_q(model, result, {s: q_legs[s][k] for s in LEGS}))
            np.testing.assert_allclose(mine[k], data.oMf[foot].homogeneous, atol=1e-9)


@pytest.mark.parametrize("name", GOOD)
def test_ik_round_trips_on_random_configurations_in_limits(name, rng):
    _, _, profile, _ = _imported(GOOD[name])
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    theta = rng.uniform(lo, hi, size=(200, 6))
    theta[:, 3] = rng.uniform(max(lo[3], 0.2), hi[3], size=200)  # away from the straight knee's other branch
    for side in LEGS:
        poses = foot_pose_in_hip(profile, theta, side)
        sol = solve_leg_ik(profile, poses, leg=side)
        if name != LATERAL:
            np.testing.assert_allclose(sol.q, theta, atol=1e-9)
            continue
        # a leg with a lateral offset can reach a pose two ways inside the limits (measured: 3 of
        # these 200): the IK gives one of them, exactly, and the same angles when they are its start
        np.testing.assert_allclose(foot_pose_in_hip(profile, sol.q, side), poses, atol=1e-9)
        assert sol.within_limits
        assert (np.abs(sol.q - theta).max(axis=1) < 1e-9).mean() > 0.95


@pytest.mark.parametrize("name", GOOD)
def test_com_equals_pinocchio_on_the_file(name, rng):
    _, result, profile, model = _imported(GOOD[name])
    data = model.createData()
    robot = RobotModel(profile)
    q_legs = _random_in_limits(model, result, rng, 20)
    theta = np.stack([_table_angles(profile, side, q_legs[side]) for side in LEGS])
    pelvis = np.tile(np.eye(4), (20, 1, 1))
    legs = profile.source_file.imported.legs
    pelvis[:, :3, 3] = (np.array(legs.right.hip_centre) + np.array(legs.left.hip_centre)) / 2
    com = robot.center_of_mass(robot.body_positions(pelvis, robot.leg_frames(theta)))
    for k in range(20):
        ref = pin.centerOfMass(model, data, _urdf_q(model, result, {s: q_legs[s][k] for s in LEGS}))
        np.testing.assert_allclose(com[k], ref, atol=1e-9)
    assert profile.total_mass_kg == pytest.approx(sum(i.mass for i in model.inertias), abs=1e-9)


def test_the_kinematics_path_is_chosen_and_said():
    for name in GOOD:
        _, result, profile, _ = _imported(GOOD[name])
        rec = profile.source_file.imported
        numerical = name in (NUMERICAL, LATERAL)
        assert profile.ik_solver == rec.kinematics == ("numerical" if numerical else "closed_form"), name
        assert profile.legs_share_chain == (name != LATERAL), name  # a lateral offset: the left leg its own rows
        if name == NUMERICAL:
            assert rec.kinematics_reason.startswith("the hip axes miss each other by 10.000 mm; the ankle axes miss")
            assert "Newton" in rec.kinematics_reason
        if name == LATERAL:
            assert rec.kinematics_reason.startswith("the ankle roll axis runs 12.000 mm beside the hip yaw axis")


def test_the_numerical_ik_says_leg_time_and_deficit_out_of_reach(rng):
    from gaitdeck.kinematics.errors import UnreachablePoseError

    _, _, profile, _ = _imported(GOOD[NUMERICAL])
    theta = np.tile([0.0, 0.0, -0.4, 0.8, -0.4, 0.0], (5, 1))
    poses = foot_pose_in_hip(profile, theta)
    poses[3, 2, 3] -= 0.2  # 20 cm lower: beyond the straight leg
    with pytest.raises(UnreachablePoseError) as e:
        solve_leg_ik(profile, poses, leg="left", times_s=np.arange(5) * 0.1)
    assert e.value.leg == "left" and e.value.time_s == pytest.approx(0.3) and e.value.deficit_m > 0.05


def test_the_guessed_mapping_and_the_sources_are_reported():
    _, result, profile, _ = _imported(GOOD["fixed joints, arms and a head"])
    assert result.trunk == "trunk"
    assert result.chains["right"].joints == tuple(f"r_{j}" for j in JOINTS)
    assert result.chains["left"].foot == "l_ankle_roll_link"
    doc = result.document
    assert doc["links"]["l3"]["source"].startswith("from testbot.urdf")
    assert doc["bodies"]["r_hip_pitch_link"]["mass"]["source"] == "from testbot.urdf link(s) r_hip_pitch_link, r_thigh_mount"
    assert "r_upper_arm" in doc["upper_body"] and "camera" in doc["upper_body"]
    rec = profile.source_file.imported
    assert rec.kinematics == "closed_form" and "section 2.2" in rec.kinematics_reason
    assert any("servo_map" in a for a in rec.assumed)
    # asymmetric hip roll limits mirror into Table 2.1's one convention: the overlap, with a warning
    assert any(w.startswith("joints.hip_roll: the legs' limits differ") for w in rec.warnings)
    assert math.degrees(profile.joint_min_rad[1]) == pytest.approx(-25) and \
        math.degrees(profile.joint_max_rad[1]) == pytest.approx(25)
    # the sole from the foot's collision box
    assert profile.sole_length_m == pytest.approx(0.2) and profile.sole_width_m == pytest.approx(0.11)
    assert profile.l6 == pytest.approx(0.035)


def test_an_outboard_sole_is_kept_and_mirrored():
    """Feet whose soles sit outboard of the ankles (OP3's do, by 12.5 mm): the right sole's
    centre as found, the left one's its mirror image, in the analysis and the MuJoCo robot."""
    import mujoco

    from gaitdeck.hardware.backends.mujoco_model import build_model, foot_geom_name

    _, result, profile, _ = _imported(Variant(seed=2, sole_out_m=0.012))
    np.testing.assert_allclose(profile.sole_centre_of("right"), [0.02, -0.012], atol=1e-12)
    np.testing.assert_allclose(profile.sole_centre_of("left"), [0.02, 0.012], atol=1e-12)
    model, _ = build_model(profile)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    y = {leg: data.geom_xpos[model.geom(foot_geom_name(leg)).id][1] for leg in LEGS}
    assert y["left"] == pytest.approx(-y["right"], abs=1e-9)
    assert abs(y["right"]) == pytest.approx(profile.hip_spacing_m / 2 + 0.012, abs=1e-9)


def test_a_stance_for_the_arms_moves_their_masses(rng):
    v = GOOD["fixed joints, arms and a head"]
    text = humanoid_urdf(v)
    straight = import_urdf(text, "t.urdf").document["upper_body"]["r_forearm"]["com"]["value"]
    bent = import_urdf(text, "t.urdf", stance_deg={"r_elbow": -90.0}).document
    assert bent["imported"]["stance_deg"] == {"r_elbow": -90.0}
    assert np.linalg.norm(np.subtract(bent["upper_body"]["r_forearm"]["com"]["value"], straight)) > 0.05
    with pytest.raises(UrdfError) as e:
        import_urdf(text, "t.urdf", stance_deg={"r_knee": 10.0})
    assert e.value.field == "stance.r_knee" and "leg joint" in e.value.reason


def test_a_map_overrides_the_guess():
    text = humanoid_urdf(GOOD["plain"])
    mapping = {side: {j: f"{side[0]}_{j}" for j in JOINTS} for side in LEGS}
    result = import_urdf(text, "t.urdf", mapping=mapping)
    assert result.chains["left"].joints == tuple(f"l_{j}" for j in JOINTS)
    mapping["right"]["knee"], mapping["right"]["hip_pitch"] = "r_hip_pitch", "r_knee"
    with pytest.raises(UrdfError) as e:
        import_urdf(text, "t.urdf", mapping=mapping)
    assert e.value.field == "map.right" and "order" in e.value.reason


BAD = [
    ("five joints", Variant(drop_joint="ankle_roll"), "legs.", "5 moving joints"),
    ("seven joints", Variant(toe=True), "legs.", "7 moving joints between the trunk link trunk and the foot"),
    ("one leg", Variant(one_leg=True), "legs", "no two legs"),
    ("negative inertia", Variant(inertia_override={"r_knee_link": (0.01, -0.01, 0.001, 0, 0, 0)}),
     "link r_knee_link.inertial.inertia", "not positive definite"),
    ("triangle", Variant(inertia_override={"l_hip_pitch_link": (0.001, 0.001, 0.01, 0, 0, 0)}),
     "link l_hip_pitch_link.inertial.inertia", "triangle inequality"),
    ("continuous knee", Variant(continuous=("knee",)), "joint r_knee.limit", "lower and upper"),
    ("loop", Variant(loop=True), "", "loop"),
    ("tilted hip yaw", Variant(tilt_yaw_rad=0.3), "legs.right.hip_yaw", "not the trunk's z"),
]


@pytest.mark.parametrize("name, v, field, reason", BAD, ids=[b[0] for b in BAD])
def test_bad_files_name_the_link_or_joint(name, v, field, reason):
    with pytest.raises(UrdfError) as e:
        import_urdf(humanoid_urdf(v), "bad.urdf")
    assert e.value.field.startswith(field), e.value
    assert reason in e.value.reason, e.value
    if name == "tilted hip yaw":
        assert isinstance(e.value, NotClosedFormError)


def test_inertias_in_the_wrong_units_warn_with_the_factor():
    v = Variant(inertia_scale={"r_knee_link": 1e6, "l_knee_link": 1e6})  # kg m^2 written as g mm^2 x 1e-3...
    result = import_urdf(humanoid_urdf(v), "t.urdf")
    warning = next(w for w in result.warnings if w.startswith("link r_knee_link: radius of gyration"))
    assert "x 1e-06" in warning


@pytest.mark.parametrize("text, reason", [
    ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;">]><robot name="x">&b;</robot>',
     "refused"),
    ("<robot><link name='a'/><link name='a'/></robot>", "defined twice"),
    ("<robot><link", "not well-formed"),
    ("<notrobot/>", "<robot>"),
    ("<robot>" + "<a>" * 30 + "</a>" * 30 + "</robot>", "deeper"),
])
def test_hostile_or_broken_xml_is_refused(text, reason):
    with pytest.raises(UrdfError) as e:
        import_urdf(text, "x.urdf")
    assert reason in str(e.value)


def test_the_sole_from_a_foot_mesh_found_next_to_the_file_or_in_its_package(tmp_path):
    trimesh = pytest.importorskip("trimesh")  # a declared dependency: present wherever the suite runs

    pkg = tmp_path / "testbot_description"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    trimesh.creation.box(extents=(0.2, 0.11, 0.03)).export(pkg / "meshes" / "foot.stl")
    for name in ("../meshes/foot.stl", "package://testbot_description/meshes/foot.stl"):
        path = pkg / "urdf" / "bot.urdf"
        path.write_text(humanoid_urdf(Variant(foot_mesh=name)))
        result = import_urdf_file(path)
        sole = result.document["sole"]
        assert sole["length"]["value"] == pytest.approx(0.2) and sole["width"]["value"] == pytest.approx(0.11)
        assert result.document["links"]["l6"]["value"] == pytest.approx(0.035)
        assert not any("sole" in a for a in result.assumed)
    path.write_text(humanoid_urdf(Variant(foot_mesh="package://elsewhere/foot.stl")))
    result = import_urdf_file(path)
    assert any("mesh package://elsewhere/foot.stl not found" in a for a in result.assumed)
    assert result.document["sole"]["length"]["source"].startswith("assumed")


XACRO = """<?xml version="1.0"?>
<robot name="xbot" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:property name="thigh" value="0.2"/>
  <xacro:property name="shin" value="${thigh * 1.05}"/>
  <xacro:arg name="hip_width" default="0.05"/>
  <xacro:macro name="box_inertial" params="m x y z">
    <inertial><origin xyz="0 0 ${-z/2}"/><mass value="${m}"/>
      <inertia ixx="${m*(y*y+z*z)/12}" ixy="0" ixz="0" iyy="${m*(x*x+z*z)/12}" iyz="0" izz="${m*(x*x+y*y)/12}"/>
    </inertial>
  </xacro:macro>
  <xacro:macro name="joint" params="name parent child xyz axis lo hi">
    <joint name="${name}" type="revolute"><parent link="${parent}"/><child link="${child}"/>
      <origin xyz="${xyz}"/><axis xyz="${axis}"/><limit lower="${lo}" upper="${hi}" effort="6" velocity="5"/></joint>
  </xacro:macro>
  <xacro:macro name="leg" params="prefix reflect">
    <link name="${prefix}_hip1"><xacro:box_inertial m="0.1" x="0.04" y="0.04" z="0.04"/></link>
    <link name="${prefix}_hip2"><xacro:box_inertial m="0.2" x="0.04" y="0.04" z="0.04"/></link>
    <link name="${prefix}_thigh"><xacro:box_inertial m="0.8" x="0.05" y="0.05" z="${thigh}"/></link>
    <link name="${prefix}_shin"><xacro:box_inertial m="0.6" x="0.05" y="0.05" z="${shin}"/></link>
    <link name="${prefix}_ankle"><xacro:box_inertial m="0.1" x="0.03" y="0.03" z="0.03"/></link>
    <link name="${prefix}_foot"><xacro:box_inertial m="0.3" x="0.16" y="0.09" z="0.03"/>
      <collision><origin xyz="0.015 0 -0.035"/><geometry><box size="0.16 0.09 0.02"/></geometry></collision></link>
    <xacro:joint name="${prefix}_hip_yaw" parent="torso" child="${prefix}_hip1"
                 xyz="0 ${reflect*$(arg hip_width)} -0.08" axis="0 0 ${reflect}" lo="-0.5" hi="0.5"/>
    <xacro:joint name="${prefix}_hip_roll" parent="${prefix}_hip1" child="${prefix}_hip2" xyz="0 0 0"
                 axis="${reflect} 0 0" lo="-0.4" hi="0.4"/>
    <xacro:joint name="${prefix}_hip_pitch" parent="${prefix}_hip2" child="${prefix}_thigh" xyz="0 0 0"
                 axis="0 1 0" lo="-1.5" hi="0.5"/>
    <xacro:joint name="${prefix}_knee" parent="${prefix}_thigh" child="${prefix}_shin" xyz="0 0 ${-thigh}"
                 axis="0 1 0" lo="0" hi="2.2"/>
    <xacro:joint name="${prefix}_ankle_pitch" parent="${prefix}_shin" child="${prefix}_ankle" xyz="0 0 ${-shin}"
                 axis="0 1 0" lo="-1" hi="1"/>
    <xacro:joint name="${prefix}_ankle_roll" parent="${prefix}_ankle" child="${prefix}_foot" xyz="0 0 0"
                 axis="${reflect} 0 0" lo="-0.4" hi="0.4"/>
  </xacro:macro>
  <link name="torso"><xacro:box_inertial m="2.5" x="0.1" y="0.15" z="-0.25"/></link>
  <xacro:leg prefix="right" reflect="-1"/>
  <xacro:leg prefix="left" reflect="1"/>
</robot>
"""


def test_xacro_with_properties_macros_and_args_is_expanded_without_ros(tmp_path, rng):
    path = tmp_path / "xbot.urdf.xacro"
    path.write_text(XACRO)
    result = import_urdf_file(path, xacro_args={"hip_width": "0.06"})
    profile = profile_from_dict(result.document)
    assert profile.l3 == pytest.approx(0.2) and profile.l4 == pytest.approx(0.21)
    assert profile.hip_spacing_m == pytest.approx(0.12) and profile.l6 == pytest.approx(0.045)
    assert result.chains["right"].joints[3] == "right_knee" and result.trunk == "torso"
    model = pin.buildModelFromXML(expand_xacro(path, {"hip_width": "0.06"}), pin.JointModelFreeFlyer())
    data = model.createData()
    q_legs = _random_in_limits(model, result, rng, 20)
    for side in LEGS:
        mine = _foot_in_trunk(profile, side, _table_angles(profile, side, q_legs[side]))
        foot = model.getFrameId(result.chains[side].foot)
        for k in range(20):
            pin.framesForwardKinematics(model, data, _urdf_q(model, result, {s: q_legs[s][k] for s in LEGS}))
            np.testing.assert_allclose(mine[k], data.oMf[foot].homogeneous, atol=1e-9)
    bad = tmp_path / "bad.urdf.xacro"
    bad.write_text(XACRO.replace("${thigh * 1.05}", "${thigh * undefined_name}"))
    with pytest.raises(UrdfError) as e:
        import_urdf_file(bad)
    assert e.value.reason.startswith("xacro: bad.urdf.xacro:") and "undefined_name" in e.value.reason


def test_charli2_through_its_own_urdf_comes_back_as_itself(profile):
    """``gaitdeck urdf`` then ``profile import``: the same legs, limits, masses and analysis
    (the URDF prints 9 significant digits; the sole, absent from that URDF, is assumed)."""
    from gaitdeck.gait.analysis import analyze
    from gaitdeck.gait.presets import get_preset
    from gaitdeck.kinematics.robot_model import urdf_from_profile

    result = import_urdf(urdf_from_profile(profile), "charli2.urdf")
    back = profile_from_dict(result.document)
    assert result.trunk == "pelvis"
    for key in ("l3", "l4", "l6", "hip_spacing_m", "total_mass_kg"):
        assert getattr(back, key) == pytest.approx(getattr(profile, key), abs=1e-8), key
    np.testing.assert_allclose(back.joint_min_rad, profile.joint_min_rad, atol=1e-7)
    np.testing.assert_allclose(back.joint_max_rad, profile.joint_max_rad, atol=1e-7)
    assert back.joint_min_rad[3] == 0.0  # the knee's stop exactly (no round-off opening the other branch)
    mine = {b.joint_index: b for b in back.leg_bodies}
    for b in profile.leg_bodies:
        assert mine[b.joint_index].mass_kg == pytest.approx(b.mass_kg)
        np.testing.assert_allclose(mine[b.joint_index].com_m, b.com_m, atol=1e-8)
        np.testing.assert_allclose(mine[b.joint_index].inertia_kg_m2, b.inertia_kg_m2, atol=1e-9)
    upper = {b.name: b for b in back.upper_bodies}
    for b in profile.upper_bodies:
        np.testing.assert_allclose(upper[b.name].com_m, b.com_m, atol=1e-8)
    assert any(a.startswith("l6: assumed: the origin of link right_foot") for a in result.assumed)
    params = get_preset("forward_walk")
    a, b = analyze(params, profile), analyze(params, back)
    np.testing.assert_allclose(b.joint_angles, a.joint_angles, atol=1e-7)
    np.testing.assert_allclose(b.zmp_multimass, a.zmp_multimass, atol=1e-7)
