"""Presets for any robot (gait/scaled_presets.py): Froude scaling checked on a CHARLI-2 scaled
by r (its ZMP path scales by r exactly), CHARLI-2 keeps its own sets, and an imported robot
gets sets that pass the analysis."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from gaitdeck.gait.analysis import AnalysisOptions, analyze
from gaitdeck.gait.presets import get_preset, preset_names
from gaitdeck.gait.scaled_presets import fitted_preset, scaled_preset, size_ratio
from gaitdeck.kinematics.profile import profile_from_dict


def _scaled_profile(doc: dict, r: float) -> dict:
    """CHARLI-2 with every length times r (masses kept, inertias times r^2)."""
    d = copy.deepcopy(doc)
    for key in ("l3", "l4", "l6"):
        d["links"][key]["value"] *= r
    d["hip_spacing"]["value"] *= r
    for key in ("length", "width", "height"):
        d["sole"][key]["value"] *= r
    d["sole"]["center_offset"]["value"] = [v * r for v in d["sole"]["center_offset"]["value"]]
    for group in ("bodies", "upper_body"):
        for body in d[group].values():
            body["com"]["value"] = [v * r for v in body["com"]["value"]]
            body["inertia"]["value"] = [v * r * r for v in body["inertia"]["value"]]
    return d


@pytest.mark.parametrize("name", ["march_in_place", "forward_walk", "turn_left"])
def test_froude_scaling_scales_the_zmp_path_by_r(profile_dict, profile, name):
    r = 0.7
    small = profile_from_dict(_scaled_profile(profile_dict, r))
    assert size_ratio(small) == pytest.approx(r)
    params = scaled_preset(name, small)
    assert params.frequency == pytest.approx(get_preset(name).frequency / math.sqrt(r))
    assert params.hip_height == pytest.approx(get_preset(name).hip_height * r)
    # the same samples per cycle and the same derivative step in cycles: times scale as sqrt(r)
    big = analyze(get_preset(name), profile, AnalysisOptions(sample_rate_hz=100.0, derivative_step_s=0.01))
    little = analyze(params, small, AnalysisOptions(sample_rate_hz=100.0 / math.sqrt(r),
                                                    derivative_step_s=0.01 * math.sqrt(r)))
    assert little.time_s.shape == big.time_s.shape
    for zmp in ("zmp_multimass", "zmp_lipm", "zmp_exact"):
        np.testing.assert_allclose(getattr(little, zmp), r * getattr(big, zmp), atol=1e-8)  # turn_left 1.8e-9
    np.testing.assert_allclose(little.joint_angles, big.joint_angles, atol=1e-9)  # the same motion, smaller
    np.testing.assert_allclose(little.margin_multimass, r * big.margin_multimass, atol=1e-9)


def test_charli2_keeps_its_own_presets(profile):
    for name in preset_names():
        assert fitted_preset(name, profile) == get_preset(name)


def test_a_smaller_robot_of_other_proportions_gets_sets_that_pass(tmp_path):
    from gaitdeck.kinematics.urdf_import import import_urdf

    from ..kinematics.urdf_robots import Variant, humanoid_urdf

    bot = profile_from_dict(import_urdf(humanoid_urdf(Variant(seed=3, arms_and_head=True)), "t.urdf").document)
    for name in ("march_in_place", "forward_walk"):
        params = fitted_preset(name, bot)
        s = analyze(params, bot).summary
        assert s.ok, (name, [w.code for w in analyze(params, bot).warnings])
        assert params.hip_height < bot.leg_length_m
    assert fitted_preset("forward_walk", bot) is fitted_preset("forward_walk", bot)  # fitted once


def test_wider_soles_widen_the_stance_so_the_feet_keep_their_gap(profile_dict, profile):
    r = 0.5
    doc = _scaled_profile(profile_dict, r)
    doc["sole"]["width"]["value"] *= 1.6  # wider than similarity: the soles would overlap at r x stance
    wide = profile_from_dict(doc)
    params = scaled_preset("march_in_place", wide)
    gap = r * (get_preset("march_in_place").stance_width - profile.sole_width_m)
    assert params.stance_width == pytest.approx(wide.sole_width_m + gap)
    assert params.stance_width > r * get_preset("march_in_place").stance_width
    assert "foot_collision" not in [w.code for w in analyze(params, wide).warnings]
