"""``gaitdeck bench --fidelity``: how well the analytic verdict predicts what the physics robot
does, on random gaits drawn from a seed.

Two families, half each:

- perturbed presets, the way a user tunes: every amplitude x U(0.6, 1.4), every phase
  + U(-0.3, 0.3) rad, the frequency x U(0.8, 1.25), hip height +/- 2 cm, stance width
  +/- 2 cm, ground offset +/- 3 mm, x offset +/- 1 cm;
- one-harmonic gaits: stride 1-2 s, step 0-0.10 m, sway 0-0.11 m, lift 0.02-0.06 m, hip
  height 0.55-0.62 m; a third each with no double support (ground offset 0), with some
  (2-12 mm), or with a flight (-1 to -4 mm); a quarter turn (yaw 0-0.15 rad), a quarter side
  step (0-3 cm anti-phase y), a quarter has a second z harmonic.

Each gait is analysed (the analytic verdict: ``summary.ok``) and judged in physics
(``physics_verdict.judge``: the nominal walk from stand, then the disturbance set), and its
nominal walk is repeated with 1 % more / less mass and friction (does so little flip it?).
The report: the confusion matrix of the analytic verdict against the physics outcome (walked
the nominal 10 s or fell), by support class; balanced accuracy; the AUC of the multi-mass
margin as a walking score; the share of marginal physics verdicts; the COP-vs-ZMP RMS of the
walkers; the physics verdict's flips under the 1 % perturbations.
"""

from __future__ import annotations

import math
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ...gait.params import GaitParams
from ...gait.presets import all_presets

CLASSES = ("double support >= 10 %", "double support < 10 %", "no double support", "flight")


# --- the gaits -------------------------------------------------------------------------------
def perturbed_preset(rng: np.random.Generator) -> tuple[str, dict]:
    presets = all_presets()
    name = sorted(presets)[int(rng.integers(len(presets)))]
    doc = presets[name].model_dump(mode="json")
    for axis in ("x", "y", "z", "yaw"):
        for t in doc[axis]["terms"]:
            t["amplitude"] = float(t["amplitude"] * rng.uniform(0.6, 1.4))
            t["phase"] = float(t["phase"] + rng.uniform(-0.3, 0.3))
    doc["frequency"] = float(doc["frequency"] * rng.uniform(0.8, 1.25))
    doc["hip_height"] = float(doc["hip_height"] + rng.uniform(-0.02, 0.02))
    doc["stance_width"] = float(doc["stance_width"] + rng.uniform(-0.02, 0.02))
    doc["z_ground_offset"] = float(doc["z_ground_offset"] + rng.uniform(-0.003, 0.003))
    doc["x_offset"] = float(doc["x_offset"] + rng.uniform(-0.01, 0.01))
    return f"perturbed {name}", doc


def one_harmonic(rng: np.random.Generator) -> tuple[str, dict]:
    period = rng.uniform(1.0, 2.0)
    step, sway, lift, hip = rng.uniform(0, 0.10), rng.uniform(0, 0.11), rng.uniform(0.02, 0.06), rng.uniform(0.55, 0.62)
    kind = int(rng.integers(3))
    offset = (0.0, rng.uniform(0.002, 0.012), -rng.uniform(0.001, 0.004))[kind]
    z = [{"amplitude": lift + max(offset, 0.0), "multiple": 1, "phase": -math.pi / 2}]
    extra = []
    if rng.random() < 0.25:
        z.append({"amplitude": rng.uniform(0.002, 0.01), "multiple": 2, "phase": math.pi / 2})
        extra.append("z harmonic")
    yaw, y_side = [], []
    if rng.random() < 0.25:
        yaw = [{"amplitude": rng.uniform(0.0, 0.15), "multiple": 1, "phase": 0.0}]
        extra.append("turn")
    if rng.random() < 0.25:
        y_side = [{"amplitude": rng.uniform(0.0, 0.03), "multiple": 1, "phase": 0.0, "legs": "anti_phase"}]
        extra.append("side step")
    doc = {
        "frequency": 1.0 / period,
        "x": {"legs": "anti_phase", "terms": [{"amplitude": step / 2, "multiple": 1, "phase": 0.0}]},
        "y": {"legs": "in_phase", "terms": [{"amplitude": sway / 2, "multiple": 1, "phase": math.pi / 2}, *y_side]},
        "z": {"legs": "anti_phase", "terms": z},
        "yaw": {"legs": "anti_phase", "terms": yaw},
        "stance_width": 0.18, "x_offset": 0.0, "z_ground_offset": offset, "hip_height": hip, "torso_pitch": 0.0,
    }
    return "one-harmonic" + (f" ({', '.join(extra)})" if extra else ""), doc


def draw_gaits(n: int, seed: int) -> list[tuple[str, dict]]:
    """``n`` gaits from ``seed``: perturbed presets and one-harmonic gaits, alternating."""
    rng = np.random.default_rng(seed)
    return [(perturbed_preset if i % 2 == 0 else one_harmonic)(rng) for i in range(n)]


def support_class(double_support: float, flight: float) -> str:
    if flight > 0:
        return "flight"
    if double_support >= 0.10:
        return CLASSES[0]
    return CLASSES[1] if double_support > 0 else CLASSES[2]


#: samples this close to a contact change are the support exchange [s]
EXCHANGE_WINDOW_S = 0.06


def margin_away_from_exchanges(plan) -> float:
    """The least multi-mass margin [m] over the samples more than EXCHANGE_WINDOW_S from any
    lift-off or touchdown (NaN when none is): the margin without the excursion at the support
    exchange that the physics robot walks through. A score compared with the verdict's own
    margin, not a verdict."""
    from ...gait.contact_events import contact_schedule

    period = plan.summary.period_s
    events = np.array([t for t, _, _ in contact_schedule(plan.params).events()])
    if not events.size:
        return float(np.min(plan.margin_multimass))
    gap = np.abs((plan.time_s[:, None] - events[None, :] + period / 2) % period - period / 2).min(axis=1)
    far = gap > EXCHANGE_WINDOW_S
    return float(np.min(plan.margin_multimass[far])) if far.any() else float("nan")


# --- one gait (in a worker process) ------------------------------------------------------------
_ROBOT: dict = {}


def judge_one(item: tuple[int, str, dict], walk_s: float) -> dict:
    """Analyse and judge one gait; never raises (an unanalysable gait is reported as such)."""
    from ...gait.analysis import analyze
    from ...kinematics.errors import GaitdeckError
    from ...kinematics.profile import default_profile
    from ..physics_rollout import PhysicsRobot, Variant
    from ..physics_verdict import SimulationOptions, judge, play

    index, family, doc = item
    if "robot" not in _ROBOT:
        _ROBOT["robot"] = PhysicsRobot(default_profile())
    robot = _ROBOT["robot"]
    out = {"index": index, "family": family}
    try:
        params = GaitParams.model_validate(doc)
        plan = analyze(params, robot.profile)
    except (GaitdeckError, ValueError) as e:
        out["error"] = f"{type(e).__name__}: {str(e)[:160]}"
        return out
    s = plan.summary
    out.update(analytic_ok=s.ok, analytic_stable=s.stable, margin_m=s.min_zmp_margin_m,
               margin_away_m=margin_away_from_exchanges(plan), margin_mean_m=float(np.mean(plan.margin_multimass)),
               support=support_class(s.double_support_fraction, s.flight_fraction),
               double_support=s.double_support_fraction, codes=sorted({w.code for w in plan.warnings
                                                                      if w.severity == "error"}))
    options = SimulationOptions(walk_s=walk_s)
    try:
        j = judge(robot, params, plan, options)
        played = play(robot, params, options)
        nudged = robot.rollout(played, (Variant("mass +1 %", mass_scale=1.01), Variant("mass -1 %", mass_scale=0.99),
                                        Variant("friction +1 %", friction_scale=1.01),
                                        Variant("friction -1 %", friction_scale=0.99)))
    except GaitdeckError as e:  # an IK fault in a ramp, a model error
        out["error"] = f"{type(e).__name__}: {str(e)[:160]}"
        return out
    c = j.result.comparison
    out.update(walked=j.result.walked, verdict=j.verdict.value, survived=j.robust.survived, total=j.robust.total,
               fell_at_s=j.result.fell_at_s, gate=j.gate.accepted,
               cop_rms_m=None if c is None else c.cop_rms_m, com_rms_m=None if c is None else c.com_rms_m,
               flips_1pct=sum(t.walked != j.result.walked for t in nudged),
               outcomes=[[o.name, o.kind, o.walked] for o in j.robust.outcomes])
    return out


#: the disturbance set grown one kind at a time (name prefixes of the standard set's outcomes):
#: how the share of "marginal" grows with it; the standard verdict is the fourth (pushes are
#: counted in "survives k of n", not in the verdict)
DISTURBANCE_SETS = (("friction +/-30 %", ("friction",)),
                    ("+ mass +/-10 %", ("friction", "mass")),
                    ("+ latency 1-2 ticks", ("friction", "mass", "latency")),
                    ("+ joining mid-gait (the verdict's set)", ("friction", "mass", "latency", "joining")),
                    ("+ four 3 N s pushes", ("friction", "mass", "latency", "joining", "push")))


def marginal_by_disturbance_set(rows: list[dict]) -> dict[str, int]:
    """How many judged gaits are marginal (the nominal outcome flips under some disturbance)
    when the disturbance set is each of :data:`DISTURBANCE_SETS`."""
    out = {}
    for name, prefixes in DISTURBANCE_SETS:
        out[name] = sum(any(o[0].startswith(prefixes) and o[2] != r["walked"] for o in r["outcomes"])
                        for r in rows if "outcomes" in r)
    return out


# --- the report ----------------------------------------------------------------------------------
def auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve: P(score of a positive > score of a negative), ties half."""
    pos, neg = scores[positive], scores[~positive]
    if not pos.size or not neg.size:
        return float("nan")
    greater = (pos[:, None] > neg[None, :]).sum() + 0.5 * (pos[:, None] == neg[None, :]).sum()
    return float(greater / (pos.size * neg.size))


def confusion(rows: list[dict], key: str = "analytic_ok") -> dict:
    """Analytic ok / not ok (``key``: the verdict, or its stability part alone) against walked /
    fell, and the balanced accuracy (mean hit rate on walkers and on fallers)."""
    m = {"ok_walked": 0, "ok_fell": 0, "notok_walked": 0, "notok_fell": 0}
    for r in rows:
        m[("ok" if r[key] else "notok") + ("_walked" if r["walked"] else "_fell")] += 1
    walkers, fallers = m["ok_walked"] + m["notok_walked"], m["ok_fell"] + m["notok_fell"]
    hit_w = m["ok_walked"] / walkers if walkers else float("nan")
    hit_f = m["notok_fell"] / fallers if fallers else float("nan")
    m.update(n=len(rows), walkers=walkers, fallers=fallers, hit_rate_walkers=hit_w, hit_rate_fallers=hit_f,
             balanced_accuracy=float(np.nanmean([hit_w, hit_f])) if walkers or fallers else float("nan"))
    return m


def run_fidelity(n: int = 200, seed: int = 0, walk_s: float = 10.0, workers: int | None = None,
                 progress=None) -> dict:
    gaits = draw_gaits(n, seed)
    workers = workers or max(1, len(os.sched_getaffinity(0)))
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(workers) as pool:
        items = [(i, fam, doc) for i, (fam, doc) in enumerate(gaits)]
        for k, row in enumerate(pool.map(judge_one, items, [walk_s] * len(items), chunksize=2)):
            rows.append(row)
            if progress and (k + 1) % 20 == 0:
                progress(f"{k + 1} of {n} gaits judged")
    judged = [r for r in rows if "error" not in r]
    by_class = {c: confusion([r for r in judged if r["support"] == c]) for c in CLASSES}
    walked = np.array([r["walked"] for r in judged], dtype=bool)
    cop = [r["cop_rms_m"]["multimass"] for r in judged if r.get("cop_rms_m")]
    verdicts = [r["verdict"] for r in judged]
    return {
        "date": time.strftime("%Y-%m-%d"), "machine": f"{platform.machine()} {os.cpu_count()} cores, "
                                                      f"{platform.system()} {platform.release()}",
        "gaits": n, "seed": seed, "walk_s": walk_s, "seconds": time.perf_counter() - t0,
        "unanalysable": [r for r in rows if "error" in r],
        "all": confusion(judged), "by_class": by_class,
        "by_family": {f: confusion([r for r in judged if r["family"].startswith(f)])
                      for f in ("perturbed", "one-harmonic")},
        "stable_by_class": {c: confusion([r for r in judged if r["support"] == c], "analytic_stable")
                            for c in CLASSES},
        "score_auc": {name: {"all": auc(np.nan_to_num(np.array([r[key] for r in judged], dtype=float), nan=-1.0),
                                        walked),
                             "ds10": auc(np.nan_to_num(np.array([r[key] for r in judged if r["support"] == CLASSES[0]],
                                                                dtype=float), nan=-1.0),
                                         np.array([r["walked"] for r in judged if r["support"] == CLASSES[0]],
                                                  dtype=bool))}
                      for name, key in (("least margin (the verdict's)", "margin_m"),
                                        (f"least margin > {EXCHANGE_WINDOW_S * 1000:.0f} ms from an exchange",
                                         "margin_away_m"),
                                        ("mean margin", "margin_mean_m"))},
        "verdicts": {v: verdicts.count(v) for v in ("walks_robustly", "marginal", "falls")},
        "marginal_by_disturbance_set": marginal_by_disturbance_set(judged),
        "cop_rms_m_median": float(np.median(cop)) if cop else float("nan"),
        "cop_rms_m_range": [float(np.min(cop)), float(np.max(cop))] if cop else None,
        "flipped_by_1pct": sum(r["flips_1pct"] > 0 for r in judged),
        "gate_accepted": sum(bool(r["gate"]) for r in judged),
        "rows": rows,
    }


def _cm(m: dict) -> list[str]:
    def pct(x):
        return "n/a" if x != x else f"{x:.2f}"
    return [f"      {'':<14}{'walked':>8}{'fell':>8}",
            f"      {'analytic ok':<14}{m['ok_walked']:>8}{m['ok_fell']:>8}",
            f"      {'analytic not ok':<14}{m['notok_walked']:>8}{m['notok_fell']:>8}",
            f"      balanced accuracy {pct(m['balanced_accuracy'])} (walkers caught {pct(m['hit_rate_walkers'])}, "
            f"fallers caught {pct(m['hit_rate_fallers'])}; n = {m['n']})"]


def format_fidelity(r: dict) -> str:
    lines = [f"gaitdeck bench --fidelity: {r['gaits']} gaits from seed {r['seed']}, {r['walk_s']:g} s walks, "
             f"{r['date']}, {r['machine']}, {r['seconds']:.0f} s",
             "  the analytic verdict (summary.ok) against the physics outcome (the nominal walk):",
             "    all gaits:"] + _cm(r["all"])
    for c, m in r["by_class"].items():
        if m["n"]:
            lines += [f"    {c}:"] + _cm(m)
    for f, m in r["by_family"].items():
        if m["n"]:
            lines += [f"    {f}:"] + _cm(m)
    v = r["verdicts"]
    n = max(1, sum(v.values()))
    stable = r["stable_by_class"][CLASSES[0]]
    lines += ["  the verdict's stability part alone (summary.stable), double support >= 10 %:"] + _cm(stable)
    lines += ["  AUC of multi-mass margin scores as walking scores (all / double support >= 10 %): " + "; ".join(
                  f"{k} {v['all']:.2f} / {v['ds10']:.2f}" for k, v in r["score_auc"].items()),
              f"  physics verdicts: walks robustly {v['walks_robustly']}, marginal {v['marginal']} "
              f"({v['marginal'] / n * 100:.0f} %), falls {v['falls']}",
              "  marginal as the disturbance set grows: " + ", ".join(
                  f"{k} {c} ({c / n * 100:.0f} %)" for k, c in r["marginal_by_disturbance_set"].items()),
              f"  COP vs multi-mass ZMP, walkers: median RMS {r['cop_rms_m_median'] * 1000:.1f} mm"
              + (f" (range {r['cop_rms_m_range'][0] * 1000:.0f}-{r['cop_rms_m_range'][1] * 1000:.0f} mm)"
                 if r["cop_rms_m_range"] else ""),
              f"  flipped by 1 % of mass or friction: {r['flipped_by_1pct']} of {r['all']['n']}",
              f"  the bridge's physics gate accepts {r['gate_accepted']} of {r['all']['n']}",
              f"  not analysable (refused before physics): {len(r['unanalysable'])}"]
    return "\n".join(lines)


__all__ = ["run_fidelity", "format_fidelity", "draw_gaits", "auc", "confusion", "support_class", "CLASSES",
           "DISTURBANCE_SETS", "EXCHANGE_WINDOW_S", "margin_away_from_exchanges", "marginal_by_disturbance_set"]
