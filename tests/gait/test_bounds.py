"""Robot-aware stance bounds (gait/bounds.py) against an independent computation: the foot pose
of a stance built here from world geometry, and a joint-limited least-squares IK written here on
the D-H forward kinematics alone. Just inside each bound the stance has a solution inside the
joint limits; just outside it has none (or the soles overlap)."""

import math

import numpy as np
import pytest

from gaitdeck.gait.bounds import STANCE_FIELDS, check_stance, stance_bounds
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset
from gaitdeck.kinematics.leg_fk import foot_pose_in_hip, leg_frames_in_hip
from gaitdeck.kinematics.leg_ik import solve_leg_ik_candidates
from gaitdeck.kinematics.profile import default_profile

STEP = 2e-4  # how far inside / outside a bound the stance is checked [m or rad]


@pytest.fixture(scope="module")
def profile():
    return default_profile()


def stance_pose_here(profile, leg_side, hip_height, stance_width, x_offset, torso_pitch):
    """The foot's pose in its hip frame 0, from world geometry: the foot flat at
    (x_offset, side w/2, 0), the hip at the pelvis (0, 0, H) rotated by the torso pitch about y."""
    c, s = math.cos(torso_pitch), math.sin(torso_pitch)
    r_pelvis = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    hip = np.array([0.0, 0.0, hip_height]) + r_pelvis @ np.array([0.0, leg_side * profile.hip_spacing_m / 2, 0.0])
    foot = np.array([x_offset, leg_side * stance_width / 2, 0.0])
    pose = np.eye(4)
    pose[:3, :3] = r_pelvis.T
    pose[:3, 3] = r_pelvis.T @ (foot - hip)
    return pose


def residual(profile, q, target):
    got = foot_pose_in_hip(profile, q[None])[0]
    return np.concatenate([got[:3, 3] - target[:3, 3], 0.1 * (got[:3, :3] - target[:3, :3]).ravel()])


def limited_ik_residual(profile, target, starts):
    """Smallest pose residual over joint angles inside the limits: damped Gauss-Newton on
    numerical FK Jacobians, projected onto the limit box, from each start."""
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    best = np.inf
    for q in starts:
        q = np.clip(q, lo, hi)
        for _ in range(60):
            r = residual(profile, q, target)
            jac = np.stack([(residual(profile, q + h, target) - r) / 1e-7 for h in np.eye(6) * 1e-7], axis=1)
            dq = np.linalg.solve(jac.T @ jac + 1e-9 * np.eye(6), -jac.T @ r)
            q = np.clip(q + dq, lo, hi)
        best = min(best, float(np.linalg.norm(residual(profile, q, target))))
    return best


def stance_has_solution(profile, values):
    """Whether both feet of the stance have joint angles inside the limits (by the FK search)."""
    worst = 0.0
    for side in (-1.0, 1.0):
        target = stance_pose_here(profile, side, **values)
        cand, _ = solve_leg_ik_candidates(profile, target[None])
        starts = list(cand[0]) + [np.zeros(6), (profile.joint_min_rad + profile.joint_max_rad) / 2]
        worst = max(worst, limited_ik_residual(profile, target, starts))
    return worst < 1e-6, worst


def soles_overlap(profile, stance_width):
    corners = profile.sole_corners_in_foot()  # (right, left)
    right_top = -stance_width / 2 + corners[0, :, 1].max()
    left_bottom = stance_width / 2 + corners[1, :, 1].min()
    return right_top > left_bottom


STANCES = {
    "forward_walk": {},
    "leaning_forward_low": {"torso_pitch": 0.3, "hip_height": 0.56},
    "wide_and_forward": {"stance_width": 0.4, "x_offset": 0.08, "hip_height": 0.6},
}


def params_of(changes):
    return get_preset("forward_walk").model_copy(update=changes)


@pytest.mark.parametrize("stance", sorted(STANCES))
def test_just_inside_every_bound_is_reachable_and_just_outside_is_not(profile, stance):
    params = params_of(STANCES[stance])
    values = {k: getattr(params, k) for k in STANCE_FIELDS}
    bounds = stance_bounds(params, profile)
    for name, b in bounds.items():
        assert b.schema_minimum <= b.minimum <= b.maximum <= b.schema_maximum
        for edge, sign, why in ((b.minimum, -1.0, b.min_reason), (b.maximum, 1.0, b.max_reason)):
            ok, res = stance_has_solution(profile, {**values, name: edge - sign * STEP})
            assert ok, f"{stance} {name} {edge:.4f}: just inside has no solution (residual {res:.2e})"
            if why == "schema":
                assert edge in (b.schema_minimum, b.schema_maximum)
                continue
            out = edge + sign * STEP
            if "soles" in why:
                assert soles_overlap(profile, out)
            else:
                ok, res = stance_has_solution(profile, {**values, name: out})
                assert not ok and res > 1e-5, f"{stance} {name} {out:.4f} is reachable ({why})"


def test_hip_height_of_charli2_is_bounded_by_the_straight_leg_and_the_knee(profile):
    b = stance_bounds(get_preset("forward_walk"), profile)["hip_height"]
    # straight leg above: the ankle at the FK's straight-leg distance (frame 5 is the ankle)
    straight = np.linalg.norm(leg_frames_in_hip(profile, np.zeros((1, 6)))[0, 5, :3, 3])
    p = get_preset("forward_walk")
    dy = p.stance_width / 2 - profile.hip_spacing_m / 2
    assert b.maximum == pytest.approx(profile.l6 + math.sqrt(straight**2 - p.x_offset**2 - dy**2), abs=1e-6)
    assert "straight" in b.max_reason and b.maximum < 0.68 < GaitParams.model_json_schema()["properties"]["hip_height"]["maximum"]
    # the knee at its upper limit below
    q = np.zeros((1, 6))
    q[0, 3] = profile.joint_max_rad[3]
    folded = np.linalg.norm(leg_frames_in_hip(profile, q)[0, 5, :3, 3])
    assert b.minimum == pytest.approx(profile.l6 + math.sqrt(folded**2 - p.x_offset**2 - dy**2), abs=1e-6)
    assert "knee" in b.min_reason


def test_stance_width_is_bounded_below_by_the_soles(profile):
    b = stance_bounds(get_preset("forward_walk"), profile)["stance_width"]
    assert b.minimum == pytest.approx(profile.sole_width_m, abs=1e-6)
    assert "soles overlap" in b.min_reason


def test_a_bound_names_the_field_the_value_and_the_cause(profile):
    b = stance_bounds(get_preset("forward_walk"), profile)["hip_height"]
    text = b.describe(0.7)
    assert text.startswith("hip_height: 0.7 m is above the robot's 0.679 m") and "straight" in text
    assert b.describe(0.6) == ""
    assert "below" in b.describe(0.3) and "knee" in b.describe(0.3)


def test_check_stance_is_vectorised_like_one_at_a_time(profile):
    h = np.linspace(0.3, 0.75, 31)
    many = check_stance(profile, h, 0.18, 0.03, 0.1)
    for i in range(0, 31, 5):
        one = check_stance(profile, h[i], 0.18, 0.03, 0.1)
        assert bool(one.feasible[0]) == bool(many.feasible[i])
        assert one.reach_deficit_m[0] == pytest.approx(many.reach_deficit_m[i])
