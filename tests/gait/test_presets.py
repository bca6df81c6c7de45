"""Built-in presets (gait/presets.py): names, validation, what each one claims.

The ZMP-inside-the-footprints claim of Fig. 5.14 is checked with point-in-rectangle and
point-in-hull tests written here against the footprints' corners, not with the analysis's
own support polygon.
"""

import itertools
import json

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze, coerce_params
from gaitdeck.gait.errors import ParamsError
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import PRESET_DESCRIPTIONS, all_presets, get_preset, preset_names
from gaitdeck.gait.trajectory import feet_trajectory
from gaitdeck.kinematics.profile import default_profile

NAMES = ["march_in_place", "forward_walk", "turn_left", "side_step_left", "han_figs_4_9_to_4_11"]


@pytest.fixture(scope="module")
def results():
    return {name: analyze(p) for name, p in all_presets().items()}


def test_names_and_descriptions():
    assert preset_names() == NAMES
    assert list(PRESET_DESCRIPTIONS) == NAMES
    assert all(PRESET_DESCRIPTIONS[n].strip() for n in NAMES)
    presets = all_presets()
    assert list(presets) == NAMES
    for name, p in presets.items():
        assert isinstance(p, GaitParams)
        assert get_preset(name) == p
        # a plain parameter document: dumping and validating it again gives the same set
        assert coerce_params(json.loads(json.dumps(p.model_dump(mode="json")))) == p


def test_unknown_preset():
    with pytest.raises(ParamsError) as info:
        get_preset("moonwalk")
    assert info.value.field == "preset"
    assert "moonwalk" in info.value.reason
    for name in NAMES:
        assert name in info.value.reason


def test_presets_are_read_only():
    p = get_preset("forward_walk")
    with pytest.raises(Exception):
        p.frequency = 1.0
    get_preset("forward_walk").model_copy(update={"frequency": 1.0})
    assert get_preset("forward_walk").frequency == p.frequency


def test_all_presets_ok_except_han(results):
    for name, r in results.items():
        s = r.summary
        if name == "han_figs_4_9_to_4_11":
            continue
        assert s.ok, (name, s.reasons)
        assert s.stable and s.feasible and not s.double_support_conflict and not s.foot_collision
        assert s.flight_fraction == 0.0
        assert s.reasons == ()
        assert not [w for w in r.warnings if w.severity == "error"], name


def test_han_figs_reports_a_double_support_conflict(results):
    r = results["han_figs_4_9_to_4_11"]
    s = r.summary
    assert not s.ok and not s.feasible
    assert s.double_support_conflict
    assert s.max_double_support_slip_m > r.options.slip_tolerance_m
    w = [w for w in r.warnings if w.code == "double_support_conflict"]
    assert len(w) == 1
    w = w[0]
    assert w.severity == "error" and w.value > w.limit == r.options.slip_tolerance_m
    assert w.time_s is not None and 0.0 <= w.time_s < s.period_s
    assert any("double support" in reason for reason in s.reasons)
    # the slip happens where both feet are down: at the reported time both are in contact
    i = int(round(w.time_s / r.dt_s))
    assert r.contact[0, i] and r.contact[1, i]
    # independent: the relative position of the soles (in the walking frame) since the exact
    # touchdown, from the trajectory sampled at 20 kHz: the largest over the samples is the slip
    # reported (which the analysis takes at its own samples, so within a 100 Hz sample's motion)
    t = np.arange(0, 20000) * (s.period_s / 20000)
    ft = feet_trajectory(r.params, t)
    rel = ft.position_in_walk[0, :, :2] - ft.position_in_walk[1, :, :2]
    both = ft.contact[0] & ft.contact[1]
    worst = 0.0
    idx = np.flatnonzero(both)
    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
        begin = feet_trajectory(r.params, np.array([t[run[0]] - s.period_s / 20000, t[run[0]]]))
        start = begin.position_in_walk[0, 1, :2] - begin.position_in_walk[1, 1, :2]
        worst = max(worst, float(np.hypot(*(rel[run] - start).T).max()))
    assert s.max_double_support_slip_m == pytest.approx(worst, abs=2e-4)
    assert s.max_double_support_slip_m <= worst + 1e-9


def test_preset_shapes_match_their_descriptions():
    fw = get_preset("forward_walk")
    assert len(fw.y.terms) == 1  # no second y term (Fig. 5.14)
    han = get_preset("han_figs_4_9_to_4_11")
    assert sorted(t.multiple for t in han.x.terms) == [1, 2, 4]
    assert sorted(t.multiple for t in han.z.terms) == [1, 2, 4]
    assert sorted(t.multiple for t in han.y.terms) == [1, 2]  # Fig. 4.10's extra 2x term
    assert get_preset("march_in_place").x.terms == [] and get_preset("march_in_place").yaw.terms == []
    turn = get_preset("turn_left")
    assert turn.yaw.legs == "anti_phase" and turn.yaw.terms
    side = get_preset("side_step_left")
    assert side.y.legs == "in_phase"
    assert any(t.legs == "anti_phase" for t in side.y.terms)


def _double_support_windows(p, step=1e-4):
    t = np.arange(0.0, p.period_s, step)
    ft = feet_trajectory(p, t)
    both = ft.contact[0] & ft.contact[1]
    assert not both[0] and not both[-1]
    edges = np.flatnonzero(np.diff(both.astype(np.int8)))
    return [(t[a + 1], t[b + 1]) for a, b in zip(edges[::2], edges[1::2])]


def test_forward_walk_has_fig_4_9_timing():
    """Fig. 4.9 (dissertation line 980): 1.5 s stride, feet together in double support over
    0.25-0.5 s and 1.0-1.25 s. The preset description claims "1.5 s stride with 0.25 s double
    support (Fig. 4.9 timing)"."""
    p = get_preset("forward_walk")
    assert p.period_s == pytest.approx(1.5, abs=1e-5)
    windows = _double_support_windows(p)
    assert len(windows) == 2
    for (on, off), (fig_on, fig_off) in zip(windows, [(0.25, 0.5), (1.0, 1.25)]):
        assert (on + off) / 2 == pytest.approx((fig_on + fig_off) / 2, abs=0.02)
        assert off - on == pytest.approx(0.25, abs=0.025), f"double support {on:.3f}-{off:.3f} s"


def test_forward_walk_feet_move_together_in_double_support(results):
    r = results["forward_walk"]
    assert r.summary.max_double_support_slip_m <= r.options.slip_tolerance_m
    assert all(fp.slip_m <= r.options.slip_tolerance_m for fp in r.footprints)


# --------------------------------------------------------------------------- Fig. 5.14: ZMP in the footprints


def _in_rectangle(p, corners, length, width):
    """Signed inside distance of p to a rectangle of known size given by its 4 corners."""
    c = corners.mean(axis=0)
    u = corners[0] - corners[1]
    u = u / np.linalg.norm(u)
    v = np.array([-u[1], u[0]])
    d = p - c
    return min(length / 2 - abs(d @ u), width / 2 - abs(d @ v))


def _in_hull(p, points):
    """True if p lies in the convex hull of points: inside some triangle of them (Caratheodory)."""
    for a, b, c in itertools.combinations(points, 3):
        m = np.array([b - a, c - a]).T
        if abs(np.linalg.det(m)) < 1e-14:
            continue
        l1, l2 = np.linalg.solve(m, p - a)
        if l1 >= 0 and l2 >= 0 and l1 + l2 <= 1:
            return True
    return False


def test_forward_walk_zmp_stays_inside_the_footprints(results):
    r = results["forward_walk"]
    prof = default_profile()
    s = r.summary
    assert s.stable and s.ok
    assert s.min_zmp_margin_m > 0
    assert np.all(r.margin_multimass > 0)
    # the least of the samples, the phase ends and the minima between samples
    assert 0 <= float(r.margin_multimass.min()) - s.min_zmp_margin_m < 1e-4
    legs = ("right", "left")
    for i, t in enumerate(r.time_s):
        zmp = r.zmp_multimass[i]
        prints = []
        for leg in range(2):
            if not r.contact[leg, i]:
                continue
            fp = [f for f in r.footprints if f.leg == legs[leg] and f.t_on_s - 1e-9 <= t < f.t_off_s - 1e-9]
            assert len(fp) == 1, (i, leg)
            prints.append(fp[0])
        assert prints, i
        if len(prints) == 1:
            assert _in_rectangle(zmp, prints[0].corners, prof.sole_length_m, prof.sole_width_m) > 0, i
        else:
            assert _in_hull(zmp, np.concatenate([f.corners for f in prints])), i


def test_footprint_corners_are_the_sole_where_the_foot_stands(results):
    prof = default_profile()
    for name in ("forward_walk", "turn_left"):
        r = results[name]
        for fp in r.footprints:
            c = fp.corners
            assert c.shape == (4, 2)
            # a rectangle of the sole's size
            assert np.linalg.norm(c[0] - c[1]) == pytest.approx(prof.sole_length_m, abs=1e-12)
            assert np.linalg.norm(c[1] - c[2]) == pytest.approx(prof.sole_width_m, abs=1e-12)
            assert np.linalg.norm(c[0] - c[2]) == pytest.approx(np.hypot(prof.sole_length_m, prof.sole_width_m), abs=1e-12)
            # centred on the sole centre offset ahead of the ankle, in the foot's heading
            ox, oy = prof.sole_center_offset_m
            cy, sy = np.cos(fp.yaw), np.sin(fp.yaw)
            np.testing.assert_allclose(c.mean(axis=0), [fp.x + cy * ox - sy * oy, fp.y + sy * ox + cy * oy], atol=1e-12)
            heading = (c[0] - c[1]) / np.linalg.norm(c[0] - c[1])
            np.testing.assert_allclose(heading, [cy, sy], atol=1e-12)
            json.dumps(fp.to_dict(), allow_nan=False)
