"""``gaitdeck bench --physics``: physics in the loop, timed.

* ``rollout``: forward_walk from stand through the entry then 10 s alone (16 s simulated),
  rolled out with ``mujoco.rollout`` (``hardware/physics_rollout.py``) against the engine's
  own tick-by-tick loop on the physics backend (``Engine.tick`` on ``PhysicsBackend``: what a
  physics bridge runs), medians of alternating runs in the same process, and the real-time
  factor of one rollout on one core;
* ``timestep``: the physics step's effect on the verdict: the presets and random gaits of the
  fidelity benchmark walked at 1, 2 (the default) and 5 ms steps; how many outcomes (walked /
  fell) differ from the 2 ms one, and the time each step costs;
* ``cop``: where forward_walk's measured COP parts from the predicted ZMP: the RMS in single
  and double support, what is left below the step frequency (the measured COP low-passed),
  and the same with the servos 2 and 4 times stiffer (a compliance slope of 8 and 4);
* ``page``: the real app with its physics worker, one headless Chromium page: from a key on
  a slider to the page showing the new version's physics outcome (stage 1: walked or fell)
  and its three-valued verdict (stage 2), and the worker's own latencies;
* ``dashboard_with_physics``: the dashboard latency benchmark's one-page and robot-walking
  cases (``bench/dashboard.py``) with the physics worker off and on, in the same run.
"""

from __future__ import annotations

import statistics
import time

from .dashboard import INPUT_GAP_S, SLIDER_LABEL, VIEWPORT, _App, _browser, _machine, _stats, _walking

TARGET_PAGE_P95_MS = 500.0
TARGET_REALTIME_PER_CORE = 25.0
#: "no worse" within this ratio of the p95s: two runs minutes apart differ by more here
NO_WORSE = 1.10
#: Records every change of the physics line (version, what it shows, when) as the DOM changes.
JS_PHYSICS_PROBE = """() => {
  const now = () => performance.timeOrigin + performance.now();
  const seen = []; let last = '';
  window.__gdPhysics = seen;
  const look = () => { const e = document.querySelector('.gd-physics'); if (!e) return;
    const key = e.dataset.version + ' ' + e.dataset.physics;
    if (key !== last) { last = key; seen.push([Number(e.dataset.version), e.dataset.physics, now()]); } };
  new MutationObserver(look).observe(document.body, {subtree: true, childList: true, characterData: true,
                                                     attributes: true});
  look();
  return true;
}"""
SHOWN_VERDICTS = ("walks_robustly", "marginal", "falls", "error")


def time_rollouts(runs: int) -> dict:
    """mujoco.rollout against the engine's tick loop, alternating, medians [s]."""
    from ...gait.presets import get_preset
    from ...hardware.backends.physics import PhysicsBackend
    from ...hardware.engine import Engine, EngineConfig, StagedSet
    from ...hardware.physics_rollout import PhysicsRobot
    from ...hardware.physics_verdict import SimulationOptions, play
    from ...kinematics.profile import default_profile

    profile = default_profile()
    params = get_preset("forward_walk")
    robot = PhysicsRobot(profile)
    played = play(robot, params, SimulationOptions(walk_s=10.0))
    simulated = played.time_s[-1]
    fast, loop, goals = [], [], []
    robot.rollout(played)  # the model built, the data allocated
    for _ in range(runs):
        t0 = time.perf_counter()
        play(robot, params, SimulationOptions(walk_s=10.0))
        goals.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        robot.rollout(played)
        fast.append(time.perf_counter() - t0)
        staged = StagedSet.of(params, "bench")
        backend = PhysicsBackend(profile)
        engine = Engine(backend, profile, staged, EngineConfig(), clock=lambda: 0.0)
        engine.open()
        engine.submit("stage", staged=staged)
        engine.submit("start")
        t0 = time.perf_counter()
        for _ in range(played.goal_rad.shape[0] - 1):
            engine.heartbeat()
            engine.tick()
        loop.append(time.perf_counter() - t0)
    f, lp = statistics.median(fast), statistics.median(loop)
    return {"simulated_s": float(simulated), "runs": runs, "goals_s": statistics.median(goals), "rollout_s": f,
            "tick_loop_s": lp, "speedup": lp / f, "realtime_factor_per_core": simulated / f,
            "tick_loop_realtime_factor": simulated / lp}


def timestep_effect(n_random: int) -> dict:
    """Outcomes at 1, 2 and 5 ms physics steps: presets and random gaits (fidelity's)."""
    from ...gait.analysis import analyze
    from ...gait.params import GaitParams
    from ...gait.presets import all_presets
    from ...hardware.backends.mujoco_model import ModelOptions
    from ...hardware.bench.fidelity import draw_gaits
    from ...hardware.physics_rollout import PhysicsRobot, RolloutSettings
    from ...hardware.physics_verdict import SimulationOptions, simulate
    from ...kinematics.errors import GaitdeckError
    from ...kinematics.profile import default_profile

    profile = default_profile()
    sets = [(n, p) for n, p in sorted(all_presets().items())]
    sets += [(f"{fam} #{i}", GaitParams.model_validate(doc)) for i, (fam, doc) in enumerate(draw_gaits(n_random, 7))]
    steps = (0.001, 0.002, 0.005)
    out = {"sets": len(sets), "steps_s": list(steps), "outcomes": {}, "seconds": {}}
    robots = {dt: PhysicsRobot(profile, RolloutSettings(model=ModelOptions(timestep_s=dt))) for dt in steps}
    for dt in steps:
        outcomes, t0 = [], time.perf_counter()
        for name, params in sets:
            try:
                r = simulate(robots[dt], params, analyze(params, profile), SimulationOptions(walk_s=10.0))
                outcomes.append((name, r.walked, r.fell_at_s))
            except GaitdeckError:
                outcomes.append((name, None, None))
        out["outcomes"][str(dt)] = outcomes
        out["seconds"][str(dt)] = time.perf_counter() - t0
    ref = out["outcomes"]["0.002"]
    out["differ_from_2ms"] = {str(dt): [name for (name, w, _), (_, w2, _) in zip(out["outcomes"][str(dt)], ref)
                                        if w != w2] for dt in steps if dt != 0.002}
    return out


#: compliance slopes compared: the EX-106+'s default 16 (the profile's), 2x and 4x stiffer
COP_SLOPES = (16.0, 8.0, 4.0)


def cop_sources(preset: str = "forward_walk") -> dict:
    """The measured COP against the multi-mass ZMP (Eq. 4.3) over the last 3 cycles of a
    10 s walk, at each of :data:`COP_SLOPES`: all, single and double support, and with the
    measured COP low-passed at the step frequency (2 / period) and at 1.5x it [m]."""
    from dataclasses import replace

    from ...gait.analysis import analyze
    from ...gait.presets import get_preset
    from ...hardware.backends.mujoco_model import ModelOptions, servo_joint_model
    from ...hardware.physics_rollout import PhysicsRobot, RolloutSettings
    from ...hardware.physics_verdict import SimulationOptions, compare_with_plan, play
    from ...kinematics.profile import default_profile

    profile = default_profile()
    params = get_preset(preset)
    plan = analyze(params, profile)
    step_hz = 2.0 / plan.summary.period_s
    options = SimulationOptions(walk_s=10.0)
    out = {"preset": preset, "step_hz": step_hz, "by_slope": []}
    for slope in COP_SLOPES:
        model = replace(ModelOptions(), compliance_slope_ticks=slope)
        robot = PhysicsRobot(profile, RolloutSettings(model=model))
        played = play(robot, params, options)
        trace = robot.rollout(played)[0]
        row = {"slope": slope, "walked": trace.walked,
               "ankle_kp_nm_per_rad": float(servo_joint_model(profile, model).kp_nm_per_rad[4])}
        if trace.walked:
            c = compare_with_plan(played, trace, plan, options.compare_cycles)
            row.update(cop_rms_m=c.cop_rms_m["multimass"], com_rms_m=c.com_rms_m,
                       single_m=c.cop_rms_by_support_m["single"], double_m=c.cop_rms_by_support_m["double"])
            for key, factor in (("below_step_m", 1.0), ("below_1_5_step_m", 1.5)):
                row[key] = compare_with_plan(played, trace, plan, options.compare_cycles,
                                             cop_cutoff_hz=factor * step_hz).cop_rms_m["multimass"]
        out["by_slope"].append(row)
    return out


def page_latency(app: _App, browser, n_changes: int) -> dict:
    """Key on a slider -> the page shows the new version's physics (stage 1, stage 2)."""
    from . import browser as br

    page = br.open_dashboard(browser, app.url, viewport=VIEWPORT, timeout_s=120)
    try:
        page.evaluate(br.JS_PROBE, "/gaitdeck/paths/feet_right")
        page.evaluate(JS_PHYSICS_PROBE)
        slider = br.Slider(page, SLIDER_LABEL)
        svc = app.ctx.physics
        svc.wait_for(app.ctx.session.state().version, timeout=60)
        stage1, stage2, worker1, worker2, missing = [], [], [], [], 0
        for k in range(n_changes):
            before = app.ctx.session.state().version
            slider.press("ArrowRight" if k % 2 == 0 else "ArrowLeft")
            t_key = page.evaluate("window.__gdProbe.input")
            deadline = time.monotonic() + 20
            got1 = got2 = None
            while time.monotonic() < deadline and got2 is None:
                for version, shown, t in page.evaluate("window.__gdPhysics"):
                    if version > before and shown != "running":
                        got1 = t - t_key if got1 is None else got1
                        if shown in SHOWN_VERDICTS:
                            got2 = t - t_key
                            break
                time.sleep(0.05)  # polling cost only: the times are taken in the page
            page.evaluate("window.__gdPhysics.length = 0")
            if got1 is None or got2 is None:
                missing += 1
            else:
                stage1.append(got1)
                stage2.append(got2)
                lat = svc.state().latency_ms or {}
                worker1.append(lat.get("stage1", float("nan")))
                worker2.append(lat.get("stage2", float("nan")))
            time.sleep(INPUT_GAP_S)
        return {"changes": n_changes, "missing": missing, "key_to_stage1_shown": _stats(stage1),
                "key_to_verdict_shown": _stats(stage2), "worker_stage1": _stats(worker1),
                "worker_stage2": _stats(worker2)}
    finally:
        page.close()


def run_physics_benchmark(quick: bool, progress=None) -> dict:
    from playwright.sync_api import sync_playwright

    from . import browser as br

    say = progress or (lambda msg: None)
    report: dict = {"machine": _machine(), "date": time.strftime("%Y-%m-%d"), "quick": quick,
                    "targets": {"page_p95_ms": TARGET_PAGE_P95_MS, "realtime_per_core": TARGET_REALTIME_PER_CORE}}
    say("rollouts: mujoco.rollout against the engine's tick loop")
    report["rollout"] = time_rollouts(3 if quick else 7)
    say("the physics step's effect on the verdict")
    report["timestep"] = timestep_effect(6 if quick else 30)
    say("where the measured COP parts from the ZMP")
    report["cop"] = cop_sources()
    if br.chromium_executable() is None:
        report["browser_error"] = "chromium is not installed (apt install chromium)"
        return report
    n, rounds = (8, 2) if quick else (15, 4)
    pooled: dict = {}
    with sync_playwright() as p:
        browser = br.launch(p)
        try:
            # off and on alternate, rounds pooled: this machine's latency drifts by more than the
            # difference sought, between two runs minutes apart
            for k in range(rounds):
                for physics in (False, True):
                    key = "on" if physics else "off"
                    say(f"the dashboard latency benchmark, round {k + 1} of {rounds}, physics worker {key}")
                    with _App(physics=physics) as app:
                        if physics:  # the steady state a user tunes in: the worker warm, the first set walked
                            app.ctx.physics.wait_for(app.ctx.session.state().version, timeout=120)
                        for case, run in (("browser_1", _browser), ("browser_1_walking", _walking)):
                            got = run(app, browser, 1, n) if case == "browser_1" else run(app, browser, n)
                            pooled.setdefault(f"{case}_physics_{key}", []).extend(got["driven_ms"])
                        if physics and k == 0:
                            say("slider -> physics verdict in the page")
                            report["page"] = page_latency(app, browser, 3 * n)
        finally:
            browser.close()
    for name, xs in pooled.items():
        report[name] = {"driven_page": _stats(xs), "rounds": rounds}
    report["dashboard_rounds"] = rounds
    p95 = report["page"]["key_to_stage1_shown"]["p95_ms"]
    report["met"] = {"page_p95": p95 is not None and p95 <= TARGET_PAGE_P95_MS,
                     "realtime_per_core": report["rollout"]["realtime_factor_per_core"] >= TARGET_REALTIME_PER_CORE}
    for case in ("browser_1", "browser_1_walking"):
        off, on = (report[f"{case}_physics_{k}"]["driven_page"]["p95_ms"] for k in ("off", "on"))
        report[f"{case}_on_over_off_p95"] = on / off if on and off else None
        report["met"][f"{case}_no_worse"] = bool(on and off and on <= NO_WORSE * off)
    return report


def _ms(x) -> str:
    return "   n/a" if x is None else f"{x:7.1f}"


def format_physics_benchmark(r: dict) -> str:
    m = r["machine"]
    ro = r["rollout"]
    lines = [f"physics in the loop, {r['date']}, {m['cpu']} x{m['cpu_count']}, {m['system']}, Python {m['python']}",
             f"  one rollout of forward_walk, {ro['simulated_s']:.1f} s simulated (entry + ramps + 10 s), medians of "
             f"{ro['runs']}:",
             f"    mujoco.rollout            {ro['rollout_s'] * 1000:8.1f} ms  ({ro['realtime_factor_per_core']:.0f}x real "
             f"time on one core; the goals {ro['goals_s'] * 1000:.1f} ms more)",
             f"    engine tick loop          {ro['tick_loop_s'] * 1000:8.1f} ms  ({ro['tick_loop_realtime_factor']:.0f}x "
             "real time)",
             f"    ratio                     {ro['speedup']:8.1f}x"]
    ts = r["timestep"]
    lines.append(f"  the physics step, {ts['sets']} sets (presets and random gaits):")
    for dt in ts["steps_s"]:
        key = str(dt)
        walked = sum(1 for _, w, _ in ts["outcomes"][key] if w)
        differ = ts["differ_from_2ms"].get(key)
        lines.append(f"    {dt * 1000:g} ms: {walked} walk, {ts['seconds'][key]:.1f} s for all"
                     + ("" if differ is None else f"; {len(differ)} outcome(s) differ from 2 ms"
                        + (f" ({', '.join(differ[:5])}{' …' if len(differ) > 5 else ''})" if differ else "")))
    cp = r.get("cop")
    if cp:
        lines.append(f"  {cp['preset']}: measured COP vs multi-mass ZMP, RMS [mm] (low-passed: both paths' frequencies "
                     f"above the step's {cp['step_hz']:.2f} Hz or 1.5x it removed):")
        for row in cp["by_slope"]:
            head = f"    compliance slope {row['slope']:g} (ankle {row['ankle_kp_nm_per_rad']:.0f} N m/rad): "
            lines.append(head + ("fell" if not row["walked"] else
                                 f"{row['cop_rms_m'] * 1e3:.1f} (single {row['single_m'] * 1e3:.1f}, double "
                                 f"{row['double_m'] * 1e3:.1f}); low-passed {row['below_step_m'] * 1e3:.1f} / "
                                 f"{row['below_1_5_step_m'] * 1e3:.1f}; COM {row['com_rms_m'] * 1e3:.1f}"))
    if "page" in r:
        pg = r["page"]
        lines.append(" " * 52 + "n     p50      p95      max  [ms]")

        def row(name, st):
            return f"  {name:48s}{st['n']:3d} {_ms(st['p50_ms'])}  {_ms(st['p95_ms'])}  {_ms(st['max_ms'])}"

        lines += [row("key -> page shows walked / fell (stage 1)", pg["key_to_stage1_shown"]),
                  row("key -> page shows the verdict (stage 2)", pg["key_to_verdict_shown"]),
                  row("  worker: analysis done -> stage 1", pg["worker_stage1"]),
                  row("  worker: analysis done -> stage 2", pg["worker_stage2"])]
        for case, title in (("browser_1", "1 page"), ("browser_1_walking", "1 page, robot walking")):
            for key in ("off", "on"):
                b = r.get(f"{case}_physics_{key}")
                if b:
                    lines.append(row(f"{title}, physics {key}: key -> drawn", b["driven_page"]))
            ratio = r.get(f"{case}_on_over_off_p95")
            if ratio:
                lines.append(f"    {title}: p95 with the physics worker / without = {ratio:.2f} "
                             f"({r['dashboard_rounds']} alternating rounds pooled)")
        if pg["missing"]:
            lines.append(f"  {pg['missing']} change(s) whose physics did not show within 20 s")
    if "met" in r:
        t = r["targets"]
        met = r["met"]
        lines.append(f"targets: page p95 <= {t['page_p95_ms']:g} ms: {'met' if met['page_p95'] else 'MISSED'}; "
                     f">= {t['realtime_per_core']:g}x real time per core: "
                     f"{'met' if met['realtime_per_core'] else 'MISSED'}; the dashboard no worse with the worker "
                     f"(p95 within {NO_WORSE:g}x): one page {'met' if met.get('browser_1_no_worse') else 'MISSED'}, "
                     f"robot walking {'met' if met.get('browser_1_walking_no_worse') else 'MISSED'}")
    if "browser_error" in r:
        lines.append(f"  browser: {r['browser_error']}")
    return "\n".join(lines)


__all__ = ["run_physics_benchmark", "format_physics_benchmark", "time_rollouts", "timestep_effect", "cop_sources"]
