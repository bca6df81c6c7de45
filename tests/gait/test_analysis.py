"""analyze() end to end (gait/analysis.py), each property against a computation written here:
Eq. 4.9 by harmonic fitting, the point-mass reduction of Eq. 4.3, left/right mirror symmetry,
time-shift invariance, independent geometry for reach and collisions, result hygiene."""

import copy
import functools
import json
import math
from importlib import resources

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from gaitdeck.gait.contact_events import contact_schedule
from gaitdeck.gait.analysis import ARRAY_FIELDS, AnalysisOptions, analyze
from gaitdeck.gait.errors import GaitdeckError, ParamsError, UnreachablePoseError
from gaitdeck.gait.presets import _PRESET_DATA, get_preset, preset_names
from gaitdeck.kinematics.profile import JOINTS, default_profile, profile_from_dict

G = 9.81
LEGS = ("right", "left")
#: Table 2.1 uses one convention for both legs: mirroring negates hip yaw, hip roll, ankle roll.
MIRROR = np.array([-1.0, -1.0, 1.0, 1.0, 1.0, -1.0])


def _yaml_doc():
    text = resources.files("gaitdeck.kinematics.profiles").joinpath("charli2.yaml").read_text()
    return yaml.safe_load(text)


def preset_doc(name, **changes):
    d = copy.deepcopy(_PRESET_DATA[name])
    d.update(changes)
    return d


def sway_gait(axis="y", frequency=1.0, amplitude=0.05, hip_height=0.61, phase=0.0):
    """Pure double support: one in-phase term on ``axis``, z a zero-amplitude term, both feet
    held down by a negative ground offset, nothing else."""
    d = {"frequency": frequency, "stance_width": 0.18, "hip_height": hip_height, "z_ground_offset": -0.01,
         "x": {"legs": "in_phase", "terms": []}, "y": {"legs": "in_phase", "terms": []},
         "yaw": {"legs": "anti_phase", "terms": []},
         "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.0, "multiple": 1, "phase": 0.0}]}}
    d[axis]["terms"] = [{"amplitude": amplitude, "multiple": 1, "phase": phase}]
    return d


def shifted(doc, k, n):
    """The same gait with its cycle starting k samples (of n per cycle) later:
    s'(t) = s(t + k T / n), i.e. phase += 2 pi m k / n."""
    d = copy.deepcopy(doc)
    for axis in ("x", "y", "z", "yaw"):
        for term in d[axis]["terms"]:
            ph = term["phase"] + 2 * math.pi * term["multiple"] * k / n
            term["phase"] = (ph + math.pi) % (2 * math.pi) - math.pi
    return d


@functools.lru_cache(maxsize=None)
def preset_result(name, rate=100.0):
    return analyze(get_preset(name), options=AnalysisOptions(sample_rate_hz=rate))


def _straddling(r, k):
    """(n,) the samples whose +/- k difference has a contact change inside (periodic)."""
    c = r.contact
    change = (c != np.roll(c, 1, axis=1)).any(axis=0)  # a change between samples i - 1 and i
    return np.array([change[(np.arange(i - k + 1, i + k + 1)) % c.shape[1]].any() for i in range(c.shape[1])])


def _derivative_samples(r):
    """Samples per side of the central differences: one, or the derivative step option if the
    analysis has one."""
    step = getattr(r.options, "derivative_step_s", None)
    if step is None:
        return 1
    return min(max(1, int(round(step / r.dt_s))), r.summary.samples // 2)


def fit(signal, t, omega):
    """Complex amplitude of the base harmonic over an exactly sampled cycle."""
    s = signal - signal.mean()
    return 2 * np.mean(s * np.exp(-1j * omega * t))


# --------------------------------------------------------------------------- Eq. 4.9


@pytest.mark.parametrize("axis, frequency, amplitude, tol", [
    ("y", 1.0, 0.05, 5e-3), ("y", 0.6, 0.1, 5e-3), ("y", 1.5, 0.03, 5e-3), ("x", 1.0, 0.05, 5e-3),
])
def test_lipm_zmp_amplitude_obeys_eq_4_9(axis, frequency, amplitude, tol):
    r = analyze(sway_gait(axis, frequency, amplitude), options=AnalysisOptions(sample_rate_hz=1000.0))
    k = "xy".index(axis)
    assert r.contact.all() and r.summary.double_support_fraction == 1.0
    assert not r.summary.double_support_conflict and r.summary.max_double_support_slip_m < 1e-12
    omega = 2 * math.pi * frequency
    a_com = fit(r.com[:, k], r.time_s, omega)
    a_zmp = fit(r.zmp_lipm[:, k], r.time_s, omega)
    # the COM moves less than the feet (the legs have mass), but it does move
    assert 0.3 * amplitude < abs(a_com) < amplitude
    z_com = r.com[:, 2].mean()
    expected = 1 + omega ** 2 / (G / z_com)  # (w / w_n)^2 with w_n = sqrt(g / z_com)
    assert abs(a_zmp) / abs(a_com) == pytest.approx(expected, rel=tol)
    assert abs(np.angle(a_zmp / a_com)) < 1e-6  # same phase: x_zmp = (1 + w^2/w_n^2) x_com
    assert r.summary.com_height_m == pytest.approx(z_com, rel=1e-12)


# --------------------------------------------------------------------------- point mass


def _point_mass_profile(tiny_inertia=False):
    doc = _yaml_doc()
    for group in ("bodies", "upper_body"):
        for name, body in doc[group].items():
            if name != "torso":
                body["mass"]["value"] = 1e-9
                if tiny_inertia:
                    body["inertia"]["value"] = [1e-12, 1e-12, 1e-12]
    doc["upper_body"]["torso"]["mass"]["value"] = 12.0
    if tiny_inertia:
        doc["upper_body"]["torso"]["inertia"]["value"] = [1e-12, 1e-12, 1e-12]
    doc["name"] = "point-mass CHARLI-2"
    return profile_from_dict(doc)


@pytest.mark.parametrize("frequency, amplitude", [(1.0, 0.05), (0.5, 0.08)])
def test_multimass_zmp_of_a_point_mass_is_the_lipm_zmp(frequency, amplitude):
    prof = _point_mass_profile()
    r = analyze(sway_gait("y", frequency, amplitude), profile=prof, options=AnalysisOptions(sample_rate_hz=200.0))
    assert r.profile_name == "point-mass CHARLI-2"
    # the COM is the torso point: above the pelvis by its COM offset, at constant height
    assert np.ptp(r.com[:, 2]) < 1e-9
    assert r.com[:, 2].mean() == pytest.approx(0.61 + 0.22, abs=1e-6)
    np.testing.assert_allclose(r.com[:, :2], r.walk_in_world[:, :2], atol=1e-6)
    np.testing.assert_allclose(r.zmp_multimass, r.zmp_lipm, atol=1e-6)
    assert np.abs(r.zmp_lipm[:, 1] - r.com[:, 1]).max() > 1e-3  # the test is not trivial


def test_exact_zmp_of_a_point_mass_is_the_lipm_zmp():
    r = analyze(sway_gait("y", 1.0, 0.05), profile=_point_mass_profile(tiny_inertia=True),
                options=AnalysisOptions(sample_rate_hz=200.0))
    np.testing.assert_allclose(r.zmp_exact, r.zmp_lipm, atol=1e-6)
    np.testing.assert_allclose(r.ground_force[:, 2], 12.0 * G, rtol=1e-6)


# --------------------------------------------------------------------------- consistency of the arrays


@pytest.mark.parametrize("name", ["march_in_place", "forward_walk", "turn_left"])
def test_com_lipm_and_derivatives_consistent(name):
    r = preset_result(name)
    m = r.body_masses
    assert m.sum() == pytest.approx(default_profile().total_mass_kg, rel=1e-12)
    np.testing.assert_allclose(r.com, (r.body_positions * m[None, :, None]).sum(axis=1) / m.sum(), atol=1e-12)
    np.testing.assert_allclose(r.zmp_lipm, r.com[:, :2] - r.com[:, 2:3] / G * r.com_acceleration[:, :2], atol=1e-12)
    # joint angles are periodic: periodic central differences (over the derivative step, one
    # sample at the default rate) hold at every sample, the ends included, except where the
    # difference straddles a contact change (there the contact-law stencil: test_stencil.py)
    dt = r.dt_s
    k = _derivative_samples(r)
    q = r.joint_angles
    ok = ~_straddling(r, k)
    np.testing.assert_allclose(r.joint_velocities[:, ok], ((np.roll(q, -k, 1) - np.roll(q, k, 1)) / (2 * k * dt))[:, ok],
                               atol=1e-9)
    np.testing.assert_allclose(r.joint_accelerations[:, ok],
                               ((np.roll(q, -k, 1) - 2 * q + np.roll(q, k, 1)) / (k * dt) ** 2)[:, ok], atol=1e-6)
    assert r.dt_s * r.summary.samples == pytest.approx(r.params.period_s, rel=1e-14)
    np.testing.assert_allclose(r.time_s, np.arange(r.summary.samples) * r.dt_s, atol=1e-15)


def test_march_com_acceleration_is_periodic_second_difference():
    r = preset_result("march_in_place")  # no drift, so the COM itself is periodic
    c = r.com
    k = _derivative_samples(r)
    ok = ~_straddling(r, k)
    np.testing.assert_allclose(r.com_acceleration[ok],
                               ((np.roll(c, -k, 0) - 2 * c + np.roll(c, k, 0)) / (k * r.dt_s) ** 2)[ok], atol=1e-8)


@pytest.mark.parametrize("name", ["march_in_place", "forward_walk", "han_figs_4_9_to_4_11"])
def test_summary_matches_arrays(name):
    r = preset_result(name)
    s = r.summary
    n = s.samples
    assert n == round(r.params.period_s * 100.0) and s.period_s == r.params.period_s
    both = r.contact[0] & r.contact[1]  # the samples; the summary's fractions are exact (gait/contact_events.py)
    assert s.double_support_fraction == pytest.approx(both.mean(), abs=4 / n)  # within a sample per contact change
    assert s.flight_fraction == pytest.approx((~(r.contact[0] | r.contact[1])).mean(), abs=4 / n)
    for row, (margin, value, when) in enumerate((
            (r.margin_multimass, s.min_zmp_margin_m, s.min_zmp_margin_time_s),
            (r.margin_lipm, s.min_zmp_margin_lipm_m, s.min_zmp_margin_lipm_time_s),
            (r.margin_exact, s.min_zmp_margin_exact_m, s.min_zmp_margin_exact_time_s))):
        # over the samples, the exact ends of the contact phases and the minima between samples
        every = np.concatenate([margin, r.phase_end_margins[row], r.minimum_margins[row]])
        i = int(np.argmin(every))
        assert value == every[i] <= margin.min()
        assert when == pytest.approx(np.concatenate([r.time_s, r.phase_end_s, r.minimum_s])[i], abs=1e-12)
    assert s.ok == (s.stable and s.feasible)
    wt = s.worst_joint_torque
    leg, j = LEGS.index(wt["leg"]), JOINTS.index(wt["joint"])
    i = int(round(wt["time_s"] / r.dt_s))
    assert wt["value_nm"] == pytest.approx(abs(r.joint_torques[leg, i, j]), rel=1e-12)
    assert wt["available_nm"] == pytest.approx(r.available_torque[leg, i, j], rel=1e-12)
    load = np.abs(r.joint_torques) / np.maximum(r.available_torque, 1e-9)
    assert wt["ratio"] == pytest.approx(load.max(), rel=1e-9)
    assert wt["ratio"] == pytest.approx(wt["value_nm"] / max(wt["available_nm"], 1e-9), rel=1e-9)
    ws = s.worst_joint_speed
    ratio = np.abs(r.joint_velocities) / default_profile().max_joint_speed_rad_s
    assert ws["ratio"] == pytest.approx(ratio.max(), rel=1e-12)
    assert s.energy_per_cycle_j == pytest.approx(s.total_power_w * s.period_s, rel=1e-12)


def test_sample_rate_option():
    p = get_preset("forward_walk")
    r = analyze(p, options=AnalysisOptions(sample_rate_hz=240.0))
    assert r.summary.samples == 360 and r.time_s.shape == (360,)
    assert r.options.sample_rate_hz == 240.0
    assert r.dt_s == pytest.approx(p.period_s / 360, rel=1e-15)
    assert r.summary.stride_length_m == pytest.approx(preset_result("forward_walk").summary.stride_length_m, rel=1e-2)
    with pytest.raises(ValidationError):
        AnalysisOptions(sample_rate_hz=5.0)
    with pytest.raises(ValidationError):
        AnalysisOptions(sample_rate_hz=float("nan"))
    with pytest.raises(ValidationError):
        AnalysisOptions(sample_rate_hz=100.0, samples=3)


@pytest.mark.parametrize("rate", [200.0, 400.0])
def test_verdict_converges_with_the_sample_rate(rate):
    """A finer sampling of the same cycle must not change the physics: the forward walk that is
    stable at the default 100 Hz stays stable, its ZMP margin and peak COM acceleration
    change little. (Accelerations are central differences; the ground clip of z puts a
    velocity kink at every touchdown and lift-off.)"""
    coarse = preset_result("forward_walk")
    fine = preset_result("forward_walk", rate)
    assert fine.summary.min_zmp_margin_m == pytest.approx(coarse.summary.min_zmp_margin_m, abs=5e-3)
    peak = np.abs(coarse.com_acceleration).max()
    assert np.abs(fine.com_acceleration).max() < 1.5 * peak
    assert fine.summary.ok, fine.summary.reasons


# --------------------------------------------------------------------------- mirror symmetry


@pytest.mark.parametrize("name", ["march_in_place", "forward_walk"])
def test_left_leg_mirrors_the_right_half_a_cycle_later(name):
    r = preset_result(name)
    n = r.summary.samples
    assert n == round(r.params.period_s * 100.0) and n % 2 == 0
    h = n // 2

    def later(a, axis=1):  # the left leg's array half a cycle later
        return np.roll(a, -h, axis=axis)

    scale = np.abs(r.joint_angles).max()
    np.testing.assert_allclose(later(r.joint_angles[1], 0), r.joint_angles[0] * MIRROR, atol=1e-9 * scale)
    np.testing.assert_allclose(later(r.joint_velocities[1], 0), r.joint_velocities[0] * MIRROR, atol=1e-7)
    np.testing.assert_allclose(later(r.joint_accelerations[1], 0), r.joint_accelerations[0] * MIRROR, atol=1e-4)
    tau = np.abs(r.joint_torques).max()
    np.testing.assert_allclose(later(r.joint_torques[1], 0), r.joint_torques[0] * MIRROR, atol=1e-8 * tau)
    np.testing.assert_allclose(later(np.abs(r.joint_current[1]), 0), np.abs(r.joint_current[0]), atol=1e-8)
    assert np.array_equal(later(r.contact[1], 0), r.contact[0])
    np.testing.assert_allclose(later(r.contact_share[1], 0), r.contact_share[0], atol=1e-9)
    # the feet mirror in y (x, z the same; yaw negated) in the walking frame
    np.testing.assert_allclose(later(r.feet_in_walk[1], 0), r.feet_in_walk[0] * np.array([1, -1, 1, -1]), atol=1e-12)
    # and in the world: half a cycle on, the left foot is where the right was, mirrored about
    # the line of progress and half a stride ahead
    fw = r.feet_in_world
    first = slice(0, n - h)
    dx = fw[1, h:, 0] - fw[0, first, 0]
    sy = fw[1, h:, 1] + fw[0, first, 1]
    assert np.ptp(dx) < 1e-9 and np.ptp(sy) < 1e-9
    assert dx.mean() == pytest.approx(r.summary.stride_length_m / 2, abs=1e-9)
    assert r.joint_limit_excess.max() == 0.0


# --------------------------------------------------------------------------- time origin


def _shift_cases():
    """Sample offsets for the new cycle start: inside the first double support (a few samples
    in, and its middle) and in the middle of the first single support (a control)."""
    c = preset_result("forward_walk").contact
    both = np.flatnonzero(c[0] & c[1])
    ds = both[: int(np.argmax(np.diff(both) > 1)) + 1]  # the first double-support run
    single = np.flatnonzero(c[0] ^ c[1])
    ss = single[single > ds[-1]]
    ss = ss[: int(np.argmax(np.diff(ss) > 1)) + 1] if np.any(np.diff(ss) > 1) else ss
    return {"double_support_start": int(ds[3]), "double_support_middle": int(ds[len(ds) // 2]),
            "single_support_middle": int(ss[len(ss) // 2])}


@pytest.mark.parametrize("where", ["double_support_start", "double_support_middle", "single_support_middle"])
def test_result_does_not_depend_on_where_the_cycle_starts(where):
    """The same forward walk, with t = 0 moved k samples on: physical results (pelvis-frame
    joint torques, ZMP margins, accelerations, the verdict) are the same samples rolled by k."""
    k = _shift_cases()[where]
    base = preset_result("forward_walk")
    n = base.summary.samples
    r = analyze(shifted(_PRESET_DATA["forward_walk"], k, n))

    def roll(a, axis):
        return np.roll(a, -k, axis=axis)

    np.testing.assert_allclose(r.joint_angles, roll(base.joint_angles, 1), atol=1e-9)
    np.testing.assert_allclose(r.com_acceleration, roll(base.com_acceleration, 0), atol=1e-6)
    np.testing.assert_allclose(r.margin_multimass, roll(base.margin_multimass, 0), atol=1e-6)
    np.testing.assert_allclose(r.joint_torques, roll(base.joint_torques, 1), atol=1e-6)
    s, b = r.summary, base.summary
    assert (s.ok, s.stable, s.feasible) == (b.ok, b.stable, b.feasible), s.reasons
    assert s.min_zmp_margin_m == pytest.approx(b.min_zmp_margin_m, abs=1e-6)
    assert s.worst_joint_torque["value_nm"] == pytest.approx(b.worst_joint_torque["value_nm"], rel=1e-6)
    assert s.max_double_support_slip_m == pytest.approx(b.max_double_support_slip_m, abs=1e-9)
    assert s.stride_length_m == pytest.approx(b.stride_length_m, rel=1e-6)


# --------------------------------------------------------------------------- errors


def test_unreachable_pose():
    prof = default_profile()
    H, A, f = 0.67, 0.15, 0.5
    doc = {"frequency": f, "stance_width": prof.hip_spacing_m, "hip_height": H,
           "x": {"legs": "anti_phase", "terms": [{"amplitude": A, "multiple": 1, "phase": 0.0}]},
           "y": {"legs": "in_phase", "terms": []}, "yaw": {"legs": "anti_phase", "terms": []},
           "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.02, "multiple": 1, "phase": 0.0}]}}
    # feet under the hips: the reach is in the x-z plane of each hip
    with pytest.raises(UnreachablePoseError) as info:
        analyze(doc)
    e = info.value
    assert isinstance(e, GaitdeckError)
    assert e.leg in LEGS
    # independent geometry: ankle l6 above the sole, hip H above the ground, foot at x(t)
    t = np.arange(0, 1 / f, 1e-3)
    shift = 0.0 if e.leg == "right" else 0.5 / f
    x = A * np.sin(2 * np.pi * f * (t + shift))
    lift = np.maximum(0.02 * np.sin(2 * np.pi * f * (t + shift)), 0.0)
    deficit = np.hypot(x, H - lift - prof.l6) - (prof.l3 + prof.l4)
    assert e.deficit_m == pytest.approx(deficit.max(), abs=1e-6)
    assert e.time_s == pytest.approx(t[np.argmax(deficit)], abs=0.011)
    assert e.deficit_m > 0
    assert e.leg in str(e) and f"{e.time_s:.3f}" in str(e)
    json.dumps(e.to_dict(), allow_nan=False)


@pytest.mark.parametrize("hip_height", [0.68, 0.7, 1.2])
def test_hip_height_above_leg_length(hip_height):
    with pytest.raises(ParamsError) as info:
        analyze(preset_doc("forward_walk", hip_height=hip_height))
    e = info.value
    assert e.field == "hip_height"
    doc = _yaml_doc()
    leg = doc["links"]["l3"]["value"] + doc["links"]["l4"]["value"] + doc["links"]["l6"]["value"]
    assert f"{leg:.3f}" in e.reason


def test_hip_height_is_checked_against_the_profile():
    doc = _yaml_doc()
    doc["links"]["l3"]["value"] = 0.35
    doc["links"]["l4"]["value"] = 0.35
    long_legs = profile_from_dict(doc)
    r = analyze(preset_doc("forward_walk", hip_height=0.7), profile=long_legs)
    assert r.summary.samples == 150
    with pytest.raises(ParamsError) as info:
        analyze(preset_doc("forward_walk", hip_height=0.79), profile=long_legs)
    assert info.value.field == "hip_height"


# --------------------------------------------------------------------------- result hygiene


def _expected_shapes(n, b, e, r):
    return {
        "time_s": (n,), "contact": (2, n), "stance": (n,), "feet_in_walk": (2, n, 4), "feet_in_world": (2, n, 4),
        "walk_in_world": (n, 3), "pelvis_in_world": (n, 4, 4), "foot_pose_in_hip": (2, n, 4, 4),
        "joint_angles": (2, n, 6), "joint_velocities": (2, n, 6), "joint_accelerations": (2, n, 6),
        "joint_limit_excess": (2, n, 6), "leg_frames_in_hip": (2, n, 8, 4, 4), "body_positions": (n, b, 3), "body_accelerations": (n, b, 3),
        "body_masses": (b,), "com": (n, 3), "com_acceleration": (n, 3), "zmp_lipm": (n, 2), "zmp_multimass": (n, 2),
        "zmp_exact": (n, 2), "support_hull": (n, 8, 2), "margin_lipm": (n,), "margin_multimass": (n,),
        "margin_exact": (n,), "ground_force": (n, 3), "contact_share": (2, n), "contact_cop": (2, n, 2),
        "joint_torques": (2, n, 6), "available_torque": (2, n, 6), "joint_current": (2, n, 6),
        "phase_end_s": (e,), "phase_end_margins": (3, e), "minimum_s": (r,), "minimum_margins": (3, r),
    }


@pytest.mark.parametrize("name", preset_names())
def test_result_shapes_and_finiteness(name):
    r = preset_result(name)
    n = r.summary.samples
    b = 2 * len(default_profile().leg_bodies) + len(default_profile().upper_bodies)
    for field, shape in _expected_shapes(n, b, r.phase_end_s.size, r.minimum_s.size).items():
        a = getattr(r, field)
        assert isinstance(a, np.ndarray) and a.shape == shape, field
        if field == "support_hull":
            continue
        if field == "contact_cop":  # NaN exactly where a foot is off the ground
            np.testing.assert_array_equal(np.isnan(a).any(axis=-1), ~r.contact)
            continue
        if a.dtype.kind == "f":
            assert np.all(np.isfinite(a)), field
    assert r.contact.dtype == bool and r.stance.dtype.kind == "i"
    assert set(ARRAY_FIELDS) <= set(_expected_shapes(n, b, r.phase_end_s.size, r.minimum_s.size))
    assert r.legs == LEGS and r.joint_names == JOINTS and r.profile_name == "CHARLI-2"
    # the hull: counter-clockwise vertices first, NaN padding after, at least the 4 corners of a sole
    for i in range(n):
        hull = r.support_hull[i]
        ok = np.isfinite(hull).all(axis=1)
        k = int(ok.sum())
        assert k >= 4 and ok[:k].all() and not ok[k:].any(), i
        v = hull[:k]
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        assert np.all(cross > 0), i
    frames = r.link_frames_in_world()
    assert frames.shape == (2, n, 8, 4, 4)
    # the last frame of each leg is the foot: on the ground where the foot is down
    np.testing.assert_allclose(frames[:, :, 7, 2, 3][r.contact], 0.0, atol=1e-9)
    np.testing.assert_allclose(frames[:, :, 7, :2, 3], r.feet_in_world[..., :2], atol=1e-9)
    d = r.to_dict()
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    for field in ARRAY_FIELDS:  # (NaN padding of the hull becomes null, read back as NaN)
        assert np.asarray(back[field], dtype=float).shape == getattr(r, field).shape, field
    assert back["summary"]["samples"] == n and back["legs"] == list(LEGS)
    assert "joint_angles" not in r.to_dict(arrays=False)
    json.dumps(r.to_dict(arrays=False), allow_nan=False)


FLIGHT = {"frequency": 1.0, "stance_width": 0.18, "hip_height": 0.6, "z_ground_offset": 0.0,
          "x": {"legs": "anti_phase", "terms": []}, "y": {"legs": "in_phase", "terms": []},
          "yaw": {"legs": "anti_phase", "terms": []},
          "z": {"legs": "in_phase", "terms": [{"amplitude": 0.03, "multiple": 1, "phase": 0.0}]}}


def test_flight_reports_no_support_and_stays_serialisable():
    r = analyze(FLIGHT)
    s = r.summary
    flight = ~(r.contact[0] | r.contact[1])
    # independent: both feet lift together while sin(2 pi t) > 0, i.e. over the first half cycle
    assert flight[1:50].all() and not flight[51:].any() and not flight[0]
    assert s.flight_fraction == pytest.approx(0.5, abs=1e-6)  # exact (gait/contact_events.py): t in (0, 0.5)
    assert not s.stable and not s.ok
    w = [w for w in r.warnings if w.code == "no_support"]
    assert len(w) == 1 and w[0].severity == "error"
    assert w[0].time_s == pytest.approx(0.0, abs=1e-9)  # the exact start, before the first sample that sees it
    assert np.all(np.isneginf(r.margin_multimass[flight])) and np.all(np.isfinite(r.margin_multimass[~flight]))
    assert np.isnan(r.support_hull[flight]).all()
    text = json.dumps(r.to_dict(), allow_nan=False)
    back = json.loads(text)
    assert back["margin_multimass"][int(np.argmax(flight))] is None
    for field in ("com", "zmp_lipm", "zmp_multimass", "joint_angles", "walk_in_world", "feet_in_world"):
        assert np.all(np.isfinite(getattr(r, field))), field


def test_joint_speed_warning_is_located():
    r = analyze(preset_doc("forward_walk", frequency=2.0))
    w = [w for w in r.warnings if w.code == "joint_speed"]
    assert len(w) == 1
    w = w[0]
    assert w.severity == "error" and not r.summary.feasible and not r.summary.ok
    assert w.leg in LEGS and w.joint in JOINTS
    assert w.value > w.limit
    # the limit from the datasheet: 91 rpm at 18.5 V, run at 14.8 V, through the joint's gear
    doc = _yaml_doc()
    gear = doc["actuators"]["joints"][w.joint]["gear_ratio"]
    assert w.limit == pytest.approx(91 * 2 * math.pi / 60 * 14.8 / 18.5 / gear, rel=1e-9)
    leg, j = LEGS.index(w.leg), JOINTS.index(w.joint)
    i = int(round(w.time_s / r.dt_s))
    assert w.time_s == pytest.approx(r.time_s[i], abs=1e-12)
    assert w.value == pytest.approx(abs(r.joint_velocities[leg, i, j]), rel=1e-12)
    # it is the worst joint relative to its limit, over the whole cycle
    limits = np.array([91 * 2 * math.pi / 60 * 0.8 / doc["actuators"]["joints"][n]["gear_ratio"] for n in JOINTS])
    ratio = np.abs(r.joint_velocities) / limits
    assert ratio[leg, i, j] == pytest.approx(ratio.max(), rel=1e-9)
    assert w.leg in w.message and w.joint in w.message and f"{w.time_s:.3f}" in w.message


WARNING_CASES = {
    "joint_speed": lambda: preset_doc("forward_walk", frequency=2.0),
    "joint_torque": lambda: preset_doc("forward_walk", frequency=2.0),
    "zmp_outside": lambda: preset_doc("forward_walk", frequency=2.0),
    "zmp_lipm_outside": lambda: preset_doc("forward_walk", frequency=2.0),
    "torque_above_recommended": lambda: preset_doc("forward_walk"),
    "double_support_conflict": lambda: preset_doc("han_figs_4_9_to_4_11"),
    "no_support": lambda: FLIGHT,
    "joint_limit": lambda: preset_doc("forward_walk", hip_height=0.45),
    "foot_collision": lambda: preset_doc("forward_walk", stance_width=0.10),
    "feet_close": lambda: preset_doc("march_in_place", stance_width=0.148),
    "low_clearance": lambda: {**preset_doc("march_in_place"), "z_ground_offset": -0.001,
                              "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.005, "multiple": 1, "phase": 0.0}]}},
    "hard_touchdown": lambda: {**preset_doc("march_in_place"),
                               "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.04, "multiple": 1, "phase": 0.0}]},
                               "z_ground_offset": 0.0},
}
JOINT_CODES = {"joint_speed", "joint_torque", "joint_limit", "torque_above_recommended"}
PER_FOOT_CODES = {"low_clearance", "hard_touchdown"}


@pytest.mark.parametrize("code", list(WARNING_CASES))
def test_warnings_are_located(code):
    r = analyze(WARNING_CASES[code]())
    found = [w for w in r.warnings if w.code == code]
    assert found, [w.code for w in r.warnings]
    for w in found:
        assert w.severity in ("error", "warning") and w.message
        assert w.time_s is not None, f"{code} warning has no time: {w.message}"
        assert 0.0 <= w.time_s < r.params.period_s
        if code in JOINT_CODES:
            assert w.leg in LEGS and w.joint in JOINTS
        if code in PER_FOOT_CODES:
            assert w.leg in LEGS, f"{code} warning names no foot: {w.message}"
        if w.severity == "error":
            assert not r.summary.ok
        json.dumps(w.to_dict(), allow_nan=False)


# --------------------------------------------------------------------------- feet collisions


def test_min_foot_distance_of_the_presets():
    sole_w = default_profile().sole_width_m
    for name in ("march_in_place", "forward_walk"):
        r = preset_result(name)
        # the feet keep their lateral spacing (in-phase sway, no yaw): gap = stance width - sole width
        assert r.summary.min_foot_distance_m == pytest.approx(r.params.stance_width - sole_w, abs=1e-9)
        assert not r.summary.foot_collision


@pytest.mark.parametrize("name", ["march_in_place", "forward_walk"])
def test_overlapping_soles_are_a_collision(name):
    """Stance width 0.10 m with 0.14 m wide soles: the soles overlap by 4 cm laterally
    whenever they are side by side (both down, level)."""
    r = analyze(preset_doc(name, stance_width=0.10))
    sole_l, sole_w = default_profile().sole_length_m, default_profile().sole_width_m
    fw = r.feet_in_world
    both = r.contact[0] & r.contact[1]
    # level soles (no yaw) overlap when their centres are closer than a sole in both x and y,
    # and they collide if the foot boxes are at overlapping heights as well
    assert np.abs(fw[..., 3]).max() < 1e-12
    level = np.abs(fw[1, :, 2] - fw[0, :, 2]) < default_profile().foot_height_m
    overlap = level & (np.abs(fw[1, :, 1] - fw[0, :, 1]) < sole_w - 1e-6) & (np.abs(fw[1, :, 0] - fw[0, :, 0]) < sole_l - 1e-6)
    assert (overlap & both).any()
    s = r.summary
    assert s.foot_collision, [w.code for w in r.warnings]
    # negative distance = the penetration: side by side the soles overlap by sole width - stance width
    assert s.min_foot_distance_m == pytest.approx(-(sole_w - 0.10), abs=1e-6)
    assert not s.ok and not s.feasible
    w = [w for w in r.warnings if w.code == "foot_collision"]
    assert len(w) == 1 and w[0].severity == "error" and w[0].value < 0 and w[0].time_s is not None
    i = int(round(w[0].time_s / r.dt_s))
    assert overlap[i]


@pytest.mark.parametrize("name", ["forward_walk", "side_step_left"])
def test_footprints_straddling_the_cycle_ends_have_their_real_times(name):
    """A contact already on at t = 0 began, by periodicity, where the contact still on at the end
    of the cycle began (one period earlier); the latter lifts where the former did, one period
    later. So the two footprints of the same foot last equally long, a period apart."""
    r = preset_result(name)
    period = r.summary.period_s
    right = [f for f in r.footprints if f.leg == "right"]
    first, last = right[0], right[-1]
    assert first.t_on_s < 0 < first.t_off_s and last.t_on_s < period < last.t_off_s
    assert last.t_on_s - first.t_on_s == pytest.approx(period, abs=1e-9)
    assert last.t_off_s - first.t_off_s == pytest.approx(period, abs=1e-9)
    # the contact lasts what the exact schedule says (and what the samples say, within a sample)
    sched = contact_schedule(r.params)
    down = sched.duration_s[sched.down[:, 0]].sum()
    assert first.t_off_s - first.t_on_s == pytest.approx(down, abs=1e-9)
    assert first.t_off_s - first.t_on_s == pytest.approx(r.contact[0].sum() * r.dt_s, abs=r.dt_s)
    for fp in right:  # its ends are the schedule's events
        assert any(abs((fp.t_on_s - t) % period) < 1e-9 or abs((fp.t_on_s - t) % period - period) < 1e-9
                   for t, leg, what in sched.events() if leg == "right" and what == "touchdown")


@pytest.mark.parametrize("rate_hz, step_s", [(50.0, 0.01), (100.0, 0.01), (300.0, 0.01), (1000.0, 0.01)])
def test_the_result_gives_the_derivative_step_it_used(rate_hz, step_s):
    """The step asked at every rate: a whole number of samples where the grid has it, else
    (50 Hz: one sample is 20 ms) the contact-law stencil off the grid (gait/stencil.py)."""
    p = get_preset("forward_walk")
    r = analyze(p, options=AnalysisOptions(sample_rate_hz=rate_hz))
    assert r.summary.derivative_step_s == pytest.approx(step_s, rel=0.02)
    assert r.to_dict(arrays=False)["summary"]["derivative_step_s"] == pytest.approx(step_s, rel=0.02)
    assert r.options.derivative_step_s == 0.01  # what was asked


def test_a_z_phase_of_plus_or_minus_pi_gives_one_analysis():
    """The same gait: one contact schedule, the same numbers (one z term, no ground offset,
    so both lifts are 0 at t = 0, to 1e-16; an in-phase x term makes the legs differ, so no
    worst value ties between them)."""
    def with_z_phase(phase):
        doc = get_preset("march_in_place").model_dump(mode="json")
        doc["z"]["terms"] = [{"amplitude": 0.02, "multiple": 1, "phase": phase}]
        doc["z_ground_offset"] = 0.0
        doc["x"] = {"legs": "in_phase", "terms": [{"amplitude": 0.01, "multiple": 1, "phase": 0.3}]}
        return doc

    plus, minus = analyze(with_z_phase(math.pi)), analyze(with_z_phase(-math.pi))
    a, b = plus.summary.to_dict(), minus.summary.to_dict()
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], float):
            assert a[key] == pytest.approx(b[key], abs=1e-9), key
        else:
            assert a[key] == b[key], key
    for name in ("contact", "stance"):
        assert np.array_equal(getattr(plus, name), getattr(minus, name)), name
    for name in ("margin_multimass", "margin_lipm", "joint_torques", "zmp_multimass"):
        np.testing.assert_allclose(getattr(plus, name), getattr(minus, name), rtol=0, atol=1e-9, err_msg=name)
    assert plus.summary.ok == minus.summary.ok and plus.summary.reasons == minus.summary.reasons


def test_standing_symmetric_each_foot_carries_its_half_under_its_own_sole():
    """The stand pose: the load of each foot is under it, not at the ZMP between the feet
    (there each ankle rolled the half weight 9 cm: 5.36 N m, and the hip roll 4.94)."""
    from gaitdeck.gait.player import stand_params

    r = analyze(stand_params(get_preset("march_in_place")))
    assert r.contact.all()
    np.testing.assert_allclose(r.contact_share, 0.5, atol=1e-6)
    ankle_roll, hip_roll = JOINTS.index("ankle_roll"), JOINTS.index("hip_roll")
    assert np.abs(r.joint_torques[:, :, ankle_roll]).max() <= 0.05
    assert np.abs(r.joint_torques[:, :, hip_roll]).max() < 1.0


def _cop_outside_own_sole_m(r, profile) -> float:
    """How far the worst centre of pressure lies outside its own sole over the double support [m]."""
    local = profile.sole_corners_in_foot()
    both = r.contact[0] & r.contact[1]
    worst = 0.0
    for leg in range(2):
        lo, hi = local[leg].min(axis=0), local[leg].max(axis=0)
        feet = r.feet_in_world[leg, both]
        c, s = np.cos(feet[:, 3]), np.sin(feet[:, 3])
        d = r.contact_cop[leg, both] - feet[:, :2]
        x, y = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        out = np.maximum.reduce([lo[0] - x, x - hi[0], lo[1] - y, y - hi[1], np.zeros_like(x)])
        worst = max(worst, float(out.max(initial=0.0)))
    return worst


@pytest.mark.parametrize("name", preset_names())
def test_each_foot_s_pressure_stays_in_its_own_sole_and_together_they_make_the_zmp(name):
    """Over every preset's double support each foot's centre of pressure lies within 1 mm of
    its own sole, the shares add up to 1, and the share-weighted centres of pressure are the
    ZMP of the whole wrench (Eq. 4.1). That the feet's wrenches add up to the floating base's
    is checked against pinocchio in tests/kinematics/test_dynamics.py."""
    profile = default_profile()
    r = analyze(get_preset(name), profile)
    both = r.contact[0] & r.contact[1]
    assert _cop_outside_own_sole_m(r, profile) <= 1e-3
    F = r.ground_force[both]
    share, cop = r.contact_share[:, both], r.contact_cop[:, both]
    np.testing.assert_allclose(share.sum(axis=0), 1.0, atol=1e-12)
    pbar = (share[..., None] * cop).sum(axis=0)
    zmp = r.zmp_exact[both]
    inside = np.isfinite(zmp).all(axis=1)
    assert np.abs(pbar[inside] - zmp[inside]).max() <= 1e-3 or not inside.any()
    assert np.isfinite(F).all()

