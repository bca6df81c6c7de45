"""Closed-form leg IK (kinematics/leg_ik.py, section 2.2).

The reference is always forward kinematics: a pose is made by FK from known angles and
the IK's answer is pushed back through FK (Eq. 2.9, itself checked against pinocchio and a
hand-written chain in test_leg_fk.py). Branch choice, limits and reach are checked against
quantities computed here from the candidates and the geometry.
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gaitdeck.kinematics.errors import GaitdeckError, UnreachablePoseError
from gaitdeck.kinematics.leg_fk import foot_pose_in_hip
from gaitdeck.kinematics.leg_ik import reach_deficit, solve_leg_ik, solve_leg_ik_candidates
from gaitdeck.kinematics.profile import LEGS, default_profile, profile_from_dict

POS_TOL = 1e-9  # [m]
ROT_TOL = 1e-9  # [rad]


def rotation_error(Ra, Rb):
    """(N,) angle of Ra^T Rb [rad], accurate near zero (atan2 of the skew part and the trace)."""
    M = np.swapaxes(Ra, -1, -2) @ Rb
    skew = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)
    s = np.linalg.norm(skew, axis=-1) / 2
    c = (np.trace(M, axis1=-2, axis2=-1) - 1) / 2
    return np.arctan2(s, c)


def pose_errors(profile, q, poses):
    """Max position [m] and rotation [rad] error of FK(q) against the target poses."""
    back = foot_pose_in_hip(profile, q.reshape(-1, 6)).reshape(q.shape[:-1] + (4, 4))
    pos = np.linalg.norm(back[..., :3, 3] - poses[..., :3, 3], axis=-1)
    rot = rotation_error(back[..., :3, :3], poses[..., :3, :3])
    return pos, rot


def in_limit_q(profile, rng, n):
    return rng.uniform(profile.joint_min_rad, profile.joint_max_rad, size=(n, 6))


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def excess(profile, q):
    """Distance beyond the nearest limit per joint, computed here (0 inside)."""
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    return np.maximum(0.0, np.maximum(lo - q, q - hi))


@pytest.fixture(scope="module")
def two_branch_profile():
    """Knee limits [-40, 40] deg: the knee-flipped branch is valid too (range 80 < 251/3)."""
    from importlib import resources

    import yaml

    doc = yaml.safe_load(resources.files("gaitdeck.kinematics.profiles").joinpath("charli2.yaml").read_text())
    doc["joints"]["knee"] = {"min_deg": -40, "max_deg": 40, "source": "test: both knee branches allowed"}
    return profile_from_dict(doc)


# --------------------------------------------------------------------------- FK of IK


@pytest.mark.parametrize("leg", LEGS)
def test_fk_of_ik_on_10000_in_limit_configurations(profile, leg):
    """FK(IK(FK(q))) returns the pose within 1e-9 m / 1e-9 rad for 10,000 in-limit q per leg,
    the answer is inside the limits, and away from the straight knee it is q itself (the only
    in-limit branch of this profile)."""
    rng = np.random.default_rng({"right": 11, "left": 22}[leg])
    q = in_limit_q(profile, rng, 10_000)
    poses = foot_pose_in_hip(profile, q)
    sol = solve_leg_ik(profile, poses, leg=leg)
    pos, rot = pose_errors(profile, sol.q, poses)
    assert pos.max() <= POS_TOL, pos.max()
    assert rot.max() <= ROT_TOL, rot.max()
    assert sol.within_limits
    np.testing.assert_array_equal(sol.limit_excess_rad, 0.0)
    lo, hi = profile.joint_min_rad - 1e-7, profile.joint_max_rad + 1e-7  # round-off near a straight knee
    assert np.all((sol.q >= lo) & (sol.q <= hi))
    bent = q[:, 3] > 1e-3
    assert np.abs(sol.q[bent] - q[bent]).max() < 1e-7


def test_fk_of_ik_on_random_reachable_poses(profile, rng):
    """Arbitrary reachable poses (random rotation, ankle anywhere in the annulus): FK of the answer is exact."""
    n = 5000
    R = random_rotations(rng, n)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = rng.uniform(0.05, profile.l3 + profile.l4 - 1e-6, size=n)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = R
    poses[:, :3, 3] = r[:, None] * d - profile.l6 * R[:, :, 2]  # ankle = p + l6 z_F (sole below the ankle)
    sol = solve_leg_ik(profile, poses)
    pos, rot = pose_errors(profile, sol.q, poses)
    assert pos.max() <= POS_TOL and rot.max() <= ROT_TOL


# --------------------------------------------------------------------------- candidates


def test_every_candidate_is_an_exact_fk_solution(profile, rng):
    """All 8 candidates reproduce the pose; the generating q is one of them; branches as documented."""
    n = 3000
    q = rng.uniform(-math.pi, math.pi, size=(n, 6))
    q[:, 1] = rng.uniform(-1.4, 1.4, size=n)  # away from the hip gimbal lock |hip roll| = pi/2
    q[:, 3] = rng.choice([-1, 1], size=n) * rng.uniform(0.05, 3.0, size=n)  # away from the straight / folded knee
    poses = foot_pose_in_hip(profile, q)
    cand, ok = solve_leg_ik_candidates(profile, poses)
    assert cand.shape == (n, 8, 6) and ok.shape == (n, 8) and ok.all()
    pos, rot = pose_errors(profile, cand, np.repeat(poses[:, None], 8, axis=1))
    assert pos.max() <= POS_TOL, pos.max()
    assert rot.max() <= ROT_TOL, rot.max()
    assert np.all(np.abs(cand) <= np.pi + 1e-12)
    # the generating angles are among the candidates (modulo 2 pi)
    dist = np.abs(wrap(cand - q[:, None])).max(axis=2).min(axis=1)
    assert dist.max() < 1e-7
    # branch k = 4 roll_flip + 2 euler_flip + knee_negative
    assert np.all(cand[:, 0::2, 3] >= 0) and np.all(cand[:, 1::2, 3] <= 0)
    np.testing.assert_allclose(np.abs(wrap(cand[:, 4:, 5] - cand[:, :4, 5])), np.pi, atol=1e-9)
    # the 8 solutions are genuinely different joint vectors
    gaps = [np.abs(wrap(cand[:, i] - cand[:, j])).max(axis=1).min() for i in range(8) for j in range(i)]
    assert min(gaps) > 1e-3


def test_candidates_flag_unreachable_poses(profile):
    """The reachable mask is False for a pose out of reach and True for one in reach."""
    L = profile.l3 + profile.l4 + profile.l6
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[0, 2, 3] = -(L - 0.1)
    poses[1, 2, 3] = -(L + 0.01)
    _, ok = solve_leg_ik_candidates(profile, poses)
    assert ok[0].all() and not ok[1].any()


# --------------------------------------------------------------------------- limits and branch choice


def test_solution_inside_limits_when_one_exists(two_branch_profile, rng):
    """With two valid branches possible, the chosen q is in limits whenever any candidate is."""
    p = two_branch_profile
    q = in_limit_q(p, rng, 4000)
    poses = foot_pose_in_hip(p, q)
    sol = solve_leg_ik(p, poses)
    assert sol.within_limits
    assert np.all(excess(p, sol.q) <= 1e-9)
    pos, rot = pose_errors(p, sol.q, poses)
    assert pos.max() <= POS_TOL and rot.max() <= ROT_TOL
    cand, _ = solve_leg_ik_candidates(p, poses)
    n_valid = (excess(p, cand).max(axis=2) <= 1e-9).sum(axis=1)
    assert (n_valid >= 2).mean() > 0.2  # the test really exercises the choice


def test_out_of_limit_excess_is_reported(profile):
    """A pose only reachable with the hip yaw 15 deg past its limit is returned with that excess, not clipped."""
    lo, hi = profile.joint_min_rad, profile.joint_max_rad
    q = np.array([[hi[0] + math.radians(15), 0.1, -0.3, 0.6, -0.3, 0.05]])
    sol = solve_leg_ik(profile, foot_pose_in_hip(profile, q))
    assert not sol.within_limits
    np.testing.assert_allclose(sol.q, q, atol=1e-9)
    np.testing.assert_allclose(sol.limit_excess_rad, [[math.radians(15), 0, 0, 0, 0, 0]], atol=1e-9)
    np.testing.assert_allclose(sol.limit_excess_rad, excess(profile, sol.q), atol=1e-12)
    assert lo[0] < hi[0]


def test_in_limits_at_pitch_limit_with_nearly_straight_knee(profile):
    """q with the hip pitch exactly at its upper limit and the knee nearly straight (1.19e-7 rad)
    is in limits, so the answer must be reported in limits too, and FK-exact. (The knee is
    ill-conditioned there: the split between hip pitch, knee and ankle pitch carries ~1e-8 rad
    of round-off, which the limit tolerance must absorb.)"""
    hi = profile.joint_max_rad
    q = np.array([[0.0, 0.5, hi[2], 1.192092896e-07, 0.0, 0.0]])
    poses = foot_pose_in_hip(profile, q)
    sol = solve_leg_ik(profile, poses)
    pos, rot = pose_errors(profile, sol.q, poses)
    assert pos[0] <= POS_TOL and rot[0] <= ROT_TOL
    assert sol.within_limits, sol.limit_excess_rad


def test_least_outside_solution_when_none_in_limits(profile):
    """No candidate in limits: the one least outside is returned (sum and max of the excess).

    q = (0, 0, lo3 - 0.1, -0.1, lo5, 0) is 0.1 rad beyond the hip pitch limit and 0.1 below
    the knee's 0 limit. Its knee-positive twin (l3 = l4: hip pitch lo3 - 0.2, knee 0.1, ankle
    pitch lo5 - 0.1) is 0.3 rad outside in total. The answer must be the 0.2 rad one.
    """
    lo = profile.joint_min_rad
    k = 0.1
    q = np.array([[0.0, 0.0, lo[2] - k, -k, lo[4], 0.0]])
    poses = foot_pose_in_hip(profile, q)
    cand, _ = solve_leg_ik_candidates(profile, poses)
    best = excess(profile, cand[0]).sum(axis=1).min()
    assert best == pytest.approx(2 * k, abs=1e-9)
    sol = solve_leg_ik(profile, poses)
    assert not sol.within_limits
    assert sol.limit_excess_rad.sum() == pytest.approx(best, abs=1e-9)
    assert sol.limit_excess_rad.max() == pytest.approx(k, abs=1e-9)
    np.testing.assert_allclose(sol.q, q, atol=1e-9)


def test_least_outside_on_random_out_of_limit_poses(two_branch_profile, rng):
    """For out-of-limit q (all 8 branches considered), the returned total excess is the minimum over candidates."""
    p = two_branch_profile
    lo, hi = p.joint_min_rad, p.joint_max_rad
    q = rng.uniform(lo - 0.3, hi + 0.3, size=(2000, 6))
    poses = foot_pose_in_hip(p, q)
    cand, _ = solve_leg_ik_candidates(p, poses)
    cand_ex = excess(p, cand).sum(axis=2)
    sol = solve_leg_ik(p, poses)
    got = sol.limit_excess_rad.sum(axis=1)
    none_valid = cand_ex.min(axis=1) > 1e-9
    assert none_valid.sum() > 100
    np.testing.assert_allclose(got[none_valid], cand_ex[none_valid].min(axis=1), atol=1e-9)
    np.testing.assert_allclose(sol.limit_excess_rad, excess(p, sol.q), atol=1e-9)


def _trajectory(n, knee_center, knee_amp, hip_pitch_center, hip_pitch_amp):
    t = np.linspace(0.0, 2.0, n)
    w = 2 * np.pi / 1.0
    q = np.empty((n, 6))
    q[:, 0] = 0.2 * np.sin(w * t)
    q[:, 1] = 0.1 * np.sin(w * t + 0.4)
    q[:, 2] = hip_pitch_center + hip_pitch_amp * np.sin(w * t + 1.0)
    q[:, 3] = knee_center + knee_amp * np.sin(w * t + 2.0)
    q[:, 4] = 0.1 + 0.2 * np.sin(w * t + 0.7)
    q[:, 5] = 0.15 * np.sin(w * t + 1.9)
    return t, q


@pytest.mark.parametrize("knee_center, hip_pitch_center", [(-0.4, -0.3), (0.4, -0.6)],
                         ids=["negative_knee_branch", "positive_knee_branch"])
def test_continuous_trajectory_stays_on_its_branch(two_branch_profile, knee_center, hip_pitch_center):
    """Two valid branches everywhere: seeded with the first sample, IK follows the trajectory's own branch."""
    p = two_branch_profile
    t, q = _trajectory(400, knee_center, 0.15, hip_pitch_center, 0.15)
    poses = foot_pose_in_hip(p, q)
    cand, _ = solve_leg_ik_candidates(p, poses)
    valid = excess(p, cand).max(axis=2) <= 1e-9
    assert np.all(valid.sum(axis=1) >= 2)  # really ambiguous at every sample
    sol = solve_leg_ik(p, poses, times_s=t, seed=q[0])
    np.testing.assert_allclose(sol.q, q, atol=1e-9)
    # seeded on the other branch, it follows that one instead: still continuous, still exact
    other = cand[0][valid[0]]
    far = other[np.argmax(np.abs(wrap(other - q[0])).sum(axis=1))]
    sol2 = solve_leg_ik(p, poses, seed=far)
    assert np.sign(sol2.q[:, 3]).min() == np.sign(sol2.q[:, 3]).max() == -np.sign(knee_center)
    assert np.abs(np.diff(sol2.q, axis=0)).max() < 3 * np.abs(np.diff(q, axis=0)).max()
    pos, rot = pose_errors(p, sol2.q, poses)
    assert pos.max() <= POS_TOL and rot.max() <= ROT_TOL


def test_choice_is_nearest_previous_sample(two_branch_profile):
    """Each sample's answer is, among the in-limit candidates, the nearest to the previous answer.

    The knee-flipped twin is out of the hip pitch limit for part of the cycle, so the test
    also crosses samples that have a single valid branch.
    """
    p = two_branch_profile
    t, q = _trajectory(500, -0.4, 0.1, -0.75, 0.25)
    poses = foot_pose_in_hip(p, q)
    cand, _ = solve_leg_ik_candidates(p, poses)
    valid = excess(p, cand).max(axis=2) <= 1e-9
    n_valid = valid.sum(axis=1)
    assert (n_valid == 1).any() and (n_valid >= 2).any()
    sol = solve_leg_ik(p, poses, times_s=t, seed=q[0])
    np.testing.assert_allclose(sol.q, q, atol=1e-9)
    for i in range(1, len(t)):
        d = np.linalg.norm(wrap(cand[i] - sol.q[i - 1]), axis=1)
        d[~valid[i]] = np.inf
        assert np.linalg.norm(wrap(sol.q[i] - sol.q[i - 1])) <= d.min() + 1e-9, i


def test_first_sample_nearest_default_seed(two_branch_profile):
    """Without a seed, the first sample is compared with q = 0.

    q has a negative knee; its knee-positive twin (hip pitch -0.5, knee 0.3, ankle pitch -0.2
    for l3 = l4) is farther from 0, so q itself must come back, not the principal branch.
    """
    p = two_branch_profile
    q = np.array([[0.0, 0.0, -0.2, -0.3, 0.1, 0.0]])
    poses = foot_pose_in_hip(p, q)
    cand, _ = solve_leg_ik_candidates(p, poses)
    valid = excess(p, cand).max(axis=2) <= 1e-9
    d0 = np.abs(wrap(cand[0])).sum(axis=1)
    d0[~valid[0]] = np.inf
    expected = cand[0, np.argmin(d0)]
    np.testing.assert_allclose(expected, q[0], atol=1e-9)
    np.testing.assert_allclose(solve_leg_ik(p, poses).q[0], expected, atol=1e-12)


# --------------------------------------------------------------------------- reach


def _pose_with_ankle_at(profile, ankle, R):
    pose = np.eye(4)
    pose[:3, :3] = R
    pose[:3, 3] = ankle - profile.l6 * R[:, 2]  # the sole is l6 along -z_F from the ankle
    return pose


@pytest.mark.parametrize("leg", LEGS)
def test_unreachable_beyond_full_extension(profile, leg):
    """Foot 5 cm below the straight leg: UnreachablePoseError with the leg, the time and 0.05 m."""
    L = profile.l3 + profile.l4 + profile.l6
    poses = np.tile(np.eye(4), (5, 1, 1))
    poses[:, 2, 3] = -(L - 0.05)
    poses[3, 2, 3] = -(L + 0.05)
    times = np.array([0.0, 0.01, 0.02, 1.234, 0.04])
    with pytest.raises(UnreachablePoseError) as info:
        solve_leg_ik(profile, poses, leg=leg, times_s=times)
    e = info.value
    assert isinstance(e, GaitdeckError)
    assert e.leg == leg
    assert e.time_s == pytest.approx(1.234)
    assert e.deficit_m == pytest.approx(0.05, abs=1e-12)
    msg = str(e)
    assert msg.startswith(f"{leg} foot") and "t = 1.234 s" in msg and "50.0 mm" in msg and "too far" in msg
    assert e.to_dict()["deficit_m"] == pytest.approx(0.05, abs=1e-12)
    np.testing.assert_allclose(reach_deficit(profile, poses), [-0.05, -0.05, -0.05, 0.05, -0.05], atol=1e-12)


def test_unreachable_reports_the_worst_sample(profile, rng):
    """Several samples out of reach in random directions with random foot rotations: the worst one is named."""
    L = profile.l3 + profile.l4
    over = np.array([0.01, 0.0, 0.07, 0.03, -0.2, 0.02])
    d = rng.normal(size=(6, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    R = random_rotations(rng, 6)
    poses = np.stack([_pose_with_ankle_at(profile, (L + over[i]) * d[i], R[i]) for i in range(6)])
    np.testing.assert_allclose(reach_deficit(profile, poses)[over > 0], over[over > 0], atol=1e-12)
    with pytest.raises(UnreachablePoseError) as info:
        solve_leg_ik(profile, poses, leg="left", times_s=np.arange(6) * 0.5)
    assert info.value.leg == "left"
    assert info.value.time_s == pytest.approx(1.0)
    assert info.value.deficit_m == pytest.approx(0.07, abs=1e-12)


def test_unreachable_too_close_to_the_hip(profile_dict):
    """With l4 = 0.25 the ankle cannot come nearer than 5 cm to the hip: 2 cm away is 3 cm short."""
    profile_dict["links"]["l4"]["value"] = 0.25
    p = profile_from_dict(profile_dict)
    pose = _pose_with_ankle_at(p, np.array([0.0, 0.0, -0.02]), np.eye(3))[None]
    assert reach_deficit(p, pose)[0] == pytest.approx(0.03, abs=1e-12)
    with pytest.raises(UnreachablePoseError) as info:
        solve_leg_ik(p, pose, leg="right")
    assert info.value.deficit_m == pytest.approx(0.03, abs=1e-12)
    assert info.value.time_s is None
    assert "too close" in str(info.value)


def test_full_extension_is_reachable(profile):
    """Exactly at full extension the deficit is 0 and the straight leg is returned."""
    L = profile.l3 + profile.l4 + profile.l6
    pose = np.eye(4)[None].copy()
    pose[0, 2, 3] = -L
    assert reach_deficit(profile, pose)[0] == pytest.approx(0.0, abs=1e-15)
    sol = solve_leg_ik(profile, pose)
    np.testing.assert_allclose(sol.q, 0.0, atol=1e-7)


def test_non_finite_and_malformed_poses(profile):
    """A NaN pose raises UnreachablePoseError at its time; a wrong shape raises ValueError."""
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, 2, 3] = -0.6
    poses[2, 0, 3] = np.nan
    with pytest.raises(UnreachablePoseError) as info:
        solve_leg_ik(profile, poses, leg="left", times_s=np.array([0.0, 0.1, 0.2]))
    assert info.value.leg == "left" and info.value.time_s == pytest.approx(0.2)
    with pytest.raises(ValueError):
        solve_leg_ik(profile, np.eye(4))


# --------------------------------------------------------------------------- property tests


_P = default_profile()


def _joint(i):
    return st.floats(float(_P.joint_min_rad[i]), float(_P.joint_max_rad[i]), allow_nan=False)


@settings(max_examples=300, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.tuples(*[_joint(i) for i in range(6)]), st.sampled_from(LEGS))
def test_property_fk_of_ik(q, leg):
    """Hypothesis: any in-limit q (including limit values) gives a pose the IK returns exactly, in limits."""
    q = np.array([q])
    pose = foot_pose_in_hip(_P, q)
    sol = solve_leg_ik(_P, pose, leg=leg)
    pos, rot = pose_errors(_P, sol.q, pose)
    assert pos[0] <= POS_TOL and rot[0] <= ROT_TOL
    assert sol.within_limits


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(
    centre=st.tuples(*[st.floats(0.3, 0.7) for _ in range(6)]),
    amp=st.tuples(*[st.floats(0.0, 0.3) for _ in range(6)]),
    phase=st.tuples(*[st.floats(0.0, 2 * math.pi) for _ in range(6)]),
    harmonic=st.sampled_from([1, 2, 4]),
)
def test_property_periodic_trajectory(centre, amp, phase, harmonic):
    """Hypothesis: a periodic in-limit joint trajectory (sinusoids, 1x/2x/4x harmonics) maps to a
    periodic foot path whose IK is exact, in limits, and equal at t = 0 and t = T."""
    lo, hi = _P.joint_min_rad, _P.joint_max_rad
    span = hi - lo
    t = np.linspace(0.0, 1.0, 101)  # one period, both ends included
    u = np.array(centre) + np.array(amp) * np.sin(2 * np.pi * harmonic * t[:, None] + np.array(phase))
    q = lo + span * u  # u stays in [0, 1]
    poses = foot_pose_in_hip(_P, q)
    np.testing.assert_allclose(poses[0], poses[-1], atol=1e-12)
    sol = solve_leg_ik(_P, poses, times_s=t)
    pos, rot = pose_errors(_P, sol.q, poses)
    assert pos.max() <= POS_TOL and rot.max() <= ROT_TOL
    assert sol.within_limits
    np.testing.assert_allclose(sol.q[0], sol.q[-1], atol=1e-7)


# --------------------------------------------------------------------------- both legs at once


def test_solve_legs_ik_equals_per_leg_solution(profile, two_branch_profile, rng):
    """solve_legs_ik (both legs in one pass) equals solve_leg_ik leg by leg, FK-exact, also when a
    profile needs the full branch search; an unreachable left pose names the left leg."""
    from gaitdeck.kinematics.leg_ik import solve_legs_ik

    n = 2000
    t = np.arange(n) * 0.01
    for p in (profile, two_branch_profile):
        q = np.stack([in_limit_q(p, rng, n), in_limit_q(p, rng, n)])
        poses = np.stack([foot_pose_in_hip(p, q[0]), foot_pose_in_hip(p, q[1])])
        q_both, ex_both = solve_legs_ik(p, poses, t)
        for li, leg in enumerate(LEGS):
            sol = solve_leg_ik(p, poses[li], leg=leg, times_s=t)
            np.testing.assert_allclose(q_both[li], sol.q, atol=1e-12)
            np.testing.assert_allclose(ex_both[li], sol.limit_excess_rad, atol=1e-12)
            pos, rot = pose_errors(p, q_both[li], poses[li])
            assert pos.max() <= POS_TOL and rot.max() <= ROT_TOL
    poses[1, 7, 2, 3] = -(p.l3 + p.l4 + p.l6 + 0.05)
    poses[1, 7, :3, :3] = np.eye(3)
    poses[1, 7, :2, 3] = 0.0
    with pytest.raises(UnreachablePoseError) as info:
        solve_legs_ik(p, poses, t)
    assert info.value.leg == "left" and info.value.time_s == pytest.approx(0.07)
    assert info.value.deficit_m == pytest.approx(0.05, abs=1e-12)
