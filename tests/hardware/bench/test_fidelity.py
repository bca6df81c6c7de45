"""The fidelity benchmark (hardware/bench/fidelity.py): its gaits, its statistics against
independent computations, and a small real run."""

from __future__ import annotations

import numpy as np
import pytest

from gaitdeck.gait.params import GaitParams
from gaitdeck.hardware.bench.fidelity import CLASSES, auc, confusion, draw_gaits, run_fidelity, support_class


def test_the_gaits_are_reproducible_valid_and_cover_the_space():
    gaits = draw_gaits(60, seed=3)
    assert gaits == draw_gaits(60, seed=3) and gaits != draw_gaits(60, seed=4)
    families = [f for f, _ in gaits]
    assert sum(f.startswith("perturbed") for f in families) == 30
    for _, doc in gaits:
        GaitParams.model_validate(doc)  # every one is a valid set (it may still be unreachable)
    offsets = [doc["z_ground_offset"] for f, doc in gaits if f.startswith("one-harmonic")]
    assert min(offsets) < 0 < max(offsets) and 0.0 in offsets  # flight, double support, neither
    assert any("turn" in f for f in families) and any("side step" in f for f in families)


def test_auc_is_the_mann_whitney_probability():
    rng = np.random.default_rng(0)
    scores = np.round(rng.normal(size=40), 1)  # ties on purpose
    positive = rng.random(40) < 0.4
    pairs = [(p, n) for p in scores[positive] for n in scores[~positive]]
    expected = np.mean([1.0 if p > n else 0.5 if p == n else 0.0 for p, n in pairs])
    assert auc(scores, positive) == pytest.approx(expected)
    assert auc(np.array([1.0, 2.0]), np.array([False, True])) == 1.0
    assert np.isnan(auc(np.array([1.0]), np.array([True])))


def test_the_confusion_matrix_and_balanced_accuracy():
    rows = [{"analytic_ok": ok, "walked": w} for ok, w in
            [(True, True)] * 3 + [(True, False)] * 1 + [(False, True)] * 2 + [(False, False)] * 4]
    m = confusion(rows)
    assert (m["ok_walked"], m["ok_fell"], m["notok_walked"], m["notok_fell"]) == (3, 1, 2, 4)
    assert m["balanced_accuracy"] == pytest.approx((3 / 5 + 4 / 5) / 2)
    for r in rows:
        r["analytic_stable"] = r["walked"]  # a perfect score on the other key
    assert confusion(rows, "analytic_stable")["balanced_accuracy"] == 1.0


def test_the_margin_away_from_the_exchanges_leaves_out_the_samples_near_a_contact_change():
    from gaitdeck.gait.analysis import analyze
    from gaitdeck.gait.contact_events import contact_schedule
    from gaitdeck.gait.presets import get_preset
    from gaitdeck.hardware.bench.fidelity import EXCHANGE_WINDOW_S, margin_away_from_exchanges

    r = analyze(get_preset("forward_walk"))
    events = np.array([t for t, _, _ in contact_schedule(r.params).events()])
    # independent: a sample is kept when no event, also one period away, is within the window
    keep = [i for i, t in enumerate(r.time_s)
            if all(abs(t - e + k * r.params.period_s) > EXCHANGE_WINDOW_S for e in events for k in (-1, 0, 1))]
    assert 0 < len(keep) < r.time_s.size
    assert margin_away_from_exchanges(r) == pytest.approx(r.margin_multimass[keep].min(), abs=1e-15)
    assert margin_away_from_exchanges(r) >= r.summary.min_zmp_margin_m
    from gaitdeck.gait.player import stand_params

    stand = analyze(stand_params(get_preset("march_in_place")))
    assert margin_away_from_exchanges(stand) == pytest.approx(stand.margin_multimass.min())  # no exchange


def test_the_marginal_share_grows_with_the_disturbance_set():
    from gaitdeck.hardware.bench.fidelity import marginal_by_disturbance_set

    rows = [{"walked": True, "outcomes": [["friction -30 %", "model", True], ["mass +10 %", "model", False],
                                          ["push left at phase 0.25", "push", False]]},
            {"walked": False, "outcomes": [["friction -30 %", "model", True]]},
            {"walked": True, "outcomes": [["latency 2 ticks", "model", True],
                                          ["push right at phase 0.75", "push", False]]},
            {"walked": True, "outcomes": [["joining mid-gait", "model", False]]},
            {"error": "unanalysable"}]
    got = marginal_by_disturbance_set(rows)
    assert list(got.values()) == [1, 2, 2, 3, 4]  # friction flips #2, mass #1, joining #4, a push #3


def test_support_classes():
    assert support_class(0.33, 0.0) == CLASSES[0] and support_class(0.05, 0.0) == CLASSES[1]
    assert support_class(0.0, 0.0) == CLASSES[2] and support_class(0.0, 0.02) == CLASSES[3]


def test_a_small_run_judges_every_gait(capsys):
    r = run_fidelity(4, seed=1, walk_s=3.0, workers=2)
    judged = r["all"]["n"] + len(r["unanalysable"])
    assert judged == 4 and len(r["rows"]) == 4
    for row in r["rows"]:
        if "error" not in row:
            assert row["verdict"] in ("walks_robustly", "marginal", "falls") and row["total"] == 11
            assert 0 <= row["flips_1pct"] <= 4
    assert sum(r["verdicts"].values()) == r["all"]["n"]
    shares = list(r["marginal_by_disturbance_set"].values())
    assert shares == sorted(shares) and shares[3] == r["verdicts"]["marginal"]  # the verdict's own set
    assert set(r["stable_by_class"]) == set(CLASSES) and len(r["score_auc"]) == 3
