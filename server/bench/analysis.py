"""``gaitdeck bench``: how fast one gait cycle is analysed, next to a plain pinocchio loop.

What is timed (wall clock, ``time.perf_counter``, median over repeats after a warm-up):

* ``analyze`` of the ``forward_walk`` preset at 100 samples/s (one cycle, "1x"), and at
  10x and 100x more samples (1000 and 10000 samples/s);
* a baseline written the way a user without gaitdeck would write it, on the same foot
  targets: a per-sample Python loop doing, for each leg, numerical inverse kinematics with
  pinocchio (damped least squares on the foot frame, warm-started from the previous
  sample's solution, iterated to a 1e-9 pose error) with the pelvis fixed at its pose,
  then ``pin.centerOfMass`` and ``pin.rnea`` with finite-difference velocities and
  accelerations from the previous samples.

The baseline's joint angles are checked against gaitdeck's (closed-form IK): the two must
agree to well under a micro-radian, or the comparison would not be like for like.

It prints the medians, the cost per sample, the speed-up against the baseline, how flat the
cost per sample is from 1x to 100x, the machine, and whether each target is met. It is a
report, not a test: a missed target is printed as MISSED and the exit status stays 0.
"""

from __future__ import annotations

import gc
import math
import os
import platform
import statistics
import time
from dataclasses import dataclass
from datetime import datetime, timezone

import numpy as np

PRESET = "forward_walk"
BASE_RATE_HZ = 100.0
SCALES = (1, 10, 100)

# Targets (from the issue). Reported, never enforced.
TARGET_1X_MEDIAN_MS = 2.0
TARGET_SPEEDUP = 20.0
TARGET_FLATNESS = 2.0

# Baseline IK settings.
IK_TOLERANCE = 1e-9  # norm of the log6 pose error (m and rad mixed, as usual)
IK_MAX_ITERATIONS = 100
IK_DAMPING = 1e-6  # lambda in J^T (J J^T + lambda^2 I)^-1 e
AGREEMENT_TOLERANCE_RAD = 1e-6

DEFAULT_REPEAT = 100
QUICK_REPEAT = 1


def _case_name(scale: int) -> str:
    return f"{scale}x"


# --------------------------------------------------------------------------------------
# Timing helpers
# --------------------------------------------------------------------------------------


def _time_calls(fn, repeat: int) -> list[float]:
    """Wall times [s] of ``repeat`` calls of ``fn()``."""
    gc.collect()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def _repeats(repeat: int, scale: int, baseline: bool = False) -> int:
    """Fewer repeats for the larger cases, so the whole run stays around a minute here."""
    if baseline:
        # the baseline costs about 0.35 ms per sample here: 1x ~ 55 ms, 10x ~ 0.5 s, 100x ~ 5 s
        return max(1, {1: repeat // 2, 10: repeat // 10, 100: repeat // 33}[scale])
    return max(1, {1: repeat, 10: repeat // 2, 100: repeat // 8}[scale])


# --------------------------------------------------------------------------------------
# The baseline: what a user would write with pinocchio alone
# --------------------------------------------------------------------------------------


@dataclass
class BaselineRun:
    q_legs: np.ndarray  # (2, n, 6) joint angles [rad]
    com: np.ndarray  # (n, 3)
    tau: np.ndarray  # (n, nv) RNEA generalized forces
    iterations: int  # IK iterations (Jacobian solves) over all samples and legs
    solves: int  # IK problems (samples x legs)
    unconverged: int  # IK problems that hit IK_MAX_ITERATIONS


def baseline_inputs(result, robot) -> dict:
    """What the baseline is given: the foot targets and pelvis poses of one analysis.

    Foot targets are gaitdeck's foot poses in each hip frame 0, the pelvis poses are
    gaitdeck's pelvis in the world; the hip offsets (pelvis -> hip frame 0) are the
    robot's geometry. The seed of the first sample's IK is gaitdeck's sample-0 solution,
    so both pick the same IK branch (numerical IK follows whichever branch it starts on).
    """
    profile = robot.profile
    return {
        "pelvis_in_world": np.ascontiguousarray(result.pelvis_in_world),
        "foot_pose_in_hip": np.ascontiguousarray(result.foot_pose_in_hip),
        "hip_in_pelvis": [profile.hip_origin_in_pelvis(leg) for leg in ("right", "left")],
        "dt": float(result.dt_s),
        "seed": robot.configuration(result.pelvis_in_world[:1], result.joint_angles[:, :1])[0],
    }


def run_baseline(model, foot_frame_ids, leg_q_index, leg_v_index, inputs: dict) -> BaselineRun:
    """The per-sample pinocchio loop: DLS IK per leg, then COM and RNEA.

    ``model`` is the pinocchio free-flyer model (pelvis root, both legs); the pelvis joint
    is held at ``pelvis_in_world[i]`` while the leg joints are solved.
    """
    import pinocchio as pin

    data = model.createData()
    pelvis_in_world = inputs["pelvis_in_world"]
    foot_pose_in_hip = inputs["foot_pose_in_hip"]
    dt = inputs["dt"]
    hips = [pin.SE3(np.eye(3), np.asarray(p, dtype=float)) for p in inputs["hip_in_pelvis"]]
    n = pelvis_in_world.shape[0]
    nv = model.nv
    damp = IK_DAMPING * IK_DAMPING * np.eye(6)

    q = np.array(inputs["seed"], dtype=float)
    q_legs = np.empty((2, n, 6))
    com = np.empty((n, 3))
    tau = np.empty((n, nv))
    q_prev = v_prev = None
    iterations = unconverged = 0
    step = np.zeros(nv)
    for i in range(n):
        pelvis = pin.SE3(pelvis_in_world[i, :3, :3], pelvis_in_world[i, :3, 3])
        q[:7] = pin.SE3ToXYZQUAT(pelvis)  # pelvis fixed; legs start from the previous solution
        for leg in range(2):
            fid = foot_frame_ids[leg]
            cols = leg_v_index[leg]
            target = pelvis * hips[leg] * pin.SE3(foot_pose_in_hip[leg, i])
            for _ in range(IK_MAX_ITERATIONS):
                pin.forwardKinematics(model, data, q)
                foot = pin.updateFramePlacement(model, data, fid)
                err = pin.log6(foot.actInv(target)).vector  # in the foot frame (LOCAL)
                if np.linalg.norm(err) < IK_TOLERANCE:
                    break
                J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[:, cols]
                step[:] = 0.0
                step[cols] = J.T @ np.linalg.solve(J @ J.T + damp, err)
                q = pin.integrate(model, q, step)
                iterations += 1
            else:
                unconverged += 1
            q_legs[leg, i] = q[leg_q_index[leg]]
        # COM and inverse dynamics with backward differences (v = 0 / a = 0 until known).
        com[i] = pin.centerOfMass(model, data, q)
        if q_prev is None:
            v = np.zeros(nv)
            a = np.zeros(nv)
        else:
            v = pin.difference(model, q_prev, q) / dt
            a = np.zeros(nv) if v_prev is None else (v - v_prev) / dt
            v_prev = v
        tau[i] = pin.rnea(model, data, q, v, a)
        q_prev = q.copy()
    return BaselineRun(q_legs, com, tau, iterations, 2 * n, unconverged)


# --------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------


def _stats(times: list[float], samples: int) -> dict:
    med = statistics.median(times)
    return {
        "samples": samples,
        "repeats": len(times),
        "median_ms": med * 1e3,
        "min_ms": min(times) * 1e3,
        "max_ms": max(times) * 1e3,
        "us_per_sample": med * 1e6 / samples,
    }


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith(("model name", "hardware", "processor\t: ")) and ":" in line:
                    name = line.split(":", 1)[1].strip()
                    if name and not name.isdigit():
                        return name
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine_info() -> dict:
    import pinocchio as pin

    try:
        from importlib.metadata import version

        gaitdeck_version = version("gaitdeck")
    except Exception:  # pragma: no cover - not installed as a distribution
        gaitdeck_version = "unknown"
    return {
        "cpu_count": os.cpu_count(),
        "cpu": _cpu_model(),
        "processor": platform.processor(),
        "machine": platform.machine(),
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "gaitdeck": gaitdeck_version,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }


def run(repeat: int = DEFAULT_REPEAT, quick: bool = False, progress=None) -> dict:
    """Measure everything; returns the report as a JSON-ready dict."""
    from ...gait.analysis import AnalysisOptions, analyze, robot_model
    from ...gait.presets import get_preset
    from ...kinematics.profile import default_profile

    def say(msg: str) -> None:
        if progress is not None:
            progress(msg)

    params = get_preset(PRESET)
    profile = default_profile()
    robot = robot_model(profile)

    analysis, results = [], {}
    cached = False
    for scale in SCALES:
        rate = BASE_RATE_HZ * scale
        options = AnalysisOptions(sample_rate_hz=rate)
        say(f"warming up analyze at {rate:g} samples/s")
        first = analyze(params, profile, options)  # the first call builds the model
        second = analyze(params, profile, options)
        cached = cached or (second is first)
        results[scale] = second
        n = int(second.time_s.size)
        reps = _repeats(repeat, scale)
        say(f"timing analyze at {rate:g} samples/s ({n} samples) x {reps}")
        times = _time_calls(lambda: analyze(params, profile, options), reps)
        analysis.append({"case": _case_name(scale), "scale": scale, "sample_rate_hz": rate, **_stats(times, n)})

    base_scales = SCALES[:2] if quick else SCALES
    baseline = []
    model_args = (robot.model, robot.foot_frame_ids, robot.leg_q_index, robot.leg_v_index)
    worst_q = worst_com = 0.0
    for scale in base_scales:
        res = results[scale]
        inputs = baseline_inputs(res, robot)
        n = int(res.time_s.size)
        if scale == 1:
            say("warming up the baseline")
            run_baseline(*model_args, inputs)
        reps = _repeats(repeat, scale, baseline=True)
        say(f"timing the baseline at {n} samples x {reps}")
        out = []
        times = _time_calls(lambda: out.append(run_baseline(*model_args, inputs)), reps)
        b = out[-1]
        dq = float(np.max(np.abs(b.q_legs - res.joint_angles)))
        dcom = float(np.max(np.abs(b.com - res.com)))
        worst_q, worst_com = max(worst_q, dq), max(worst_com, dcom)
        baseline.append({
            "case": _case_name(scale), "scale": scale, "sample_rate_hz": BASE_RATE_HZ * scale, **_stats(times, n),
            "ik_iterations_per_solve": b.iterations / b.solves, "ik_unconverged": b.unconverged,
            "max_joint_angle_diff_rad": dq, "max_com_diff_m": dcom,
        })

    by_case = {row["case"]: row for row in baseline}
    speedup = {}
    for row in analysis:
        b = by_case.get(row["case"])
        row["speedup_vs_baseline"] = None if b is None else b["median_ms"] / row["median_ms"]
        speedup[row["case"]] = row["speedup_vs_baseline"]

    per_sample = {row["case"]: row["us_per_sample"] for row in analysis}
    ref = per_sample[_case_name(1)]
    vs_1x = {case: v / ref for case, v in per_sample.items()}
    flat = max(per_sample.values()) / min(per_sample.values())
    for row in analysis:
        row["per_sample_vs_1x"] = vs_1x[row["case"]]

    one = analysis[0]
    unconverged = sum(row["ik_unconverged"] for row in baseline)
    agreement_ok = worst_q < AGREEMENT_TOLERANCE_RAD and unconverged == 0
    targets = [
        {"name": "1x median <= 2 ms", "limit": TARGET_1X_MEDIAN_MS, "value": one["median_ms"], "unit": "ms",
         "met": one["median_ms"] <= TARGET_1X_MEDIAN_MS},
        {"name": "1x >= 20x faster than the baseline", "limit": TARGET_SPEEDUP, "value": one["speedup_vs_baseline"],
         "unit": "x", "met": one["speedup_vs_baseline"] >= TARGET_SPEEDUP},
        {"name": "cost per sample flat within 2x from 1x to 100x (max/min)", "limit": TARGET_FLATNESS, "value": flat,
         "unit": "", "met": flat <= TARGET_FLATNESS},
    ]
    from .imported import time_imported

    say("timing an imported robot against the shipped profile")
    imported = time_imported(10 if quick else 60)
    return {
        "preset": PRESET,
        "imported": imported,
        "period_s": float(results[1].params.period_s),
        "quick": quick,
        "analysis": analysis,
        "baseline": baseline,
        "baseline_method": (
            "per-sample Python loop; per leg pinocchio DLS IK on the foot frame (forwardKinematics, "
            "updateFramePlacement, computeFrameJacobian LOCAL, log6 error, dq = J^T (J J^T + lambda^2 I)^-1 e, "
            f"integrate; lambda {IK_DAMPING:g}, tolerance {IK_TOLERANCE:g}, at most {IK_MAX_ITERATIONS} iterations), "
            "warm-started from the previous sample (sample 0 from gaitdeck's solution, same IK branch), pelvis fixed; "
            "then centerOfMass and rnea with backward-difference v, a"
        ),
        "speedup_vs_baseline": speedup,
        "flatness": {"us_per_sample": per_sample, "vs_1x": vs_1x, "max_over_min": flat},
        "agreement": {
            "max_joint_angle_diff_rad": worst_q, "tolerance_rad": AGREEMENT_TOLERANCE_RAD,
            "max_com_diff_m": worst_com, "ik_unconverged": unconverged, "ok": agreement_ok,
        },
        "targets": targets,
        "analyze_returned_cached_result": cached,
        "machine": machine_info(),
    }


# --------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------


def _fmt_ratio(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.1f}x"


def format_report(report: dict) -> str:
    lines = []
    m = report["machine"]
    n1 = report["analysis"][0]["samples"]
    lines.append(f"gaitdeck bench: analyze({report['preset']!r}), one {report['period_s']:.3f} s cycle "
                 f"({n1} samples at {BASE_RATE_HZ:g} samples/s), 10x and 100x more samples")
    lines.append("")
    base = {row["case"]: row for row in report["baseline"]}
    header = (f"{'case':<6}{'code':<10}{'samples':>8}{'repeats':>8}{'median ms':>12}{'us/sample':>11}"
              f"{'vs baseline':>13}")
    lines.append(header)
    lines.append("-" * len(header))
    for row in report["analysis"]:
        lines.append(f"{row['case']:<6}{'gaitdeck':<10}{row['samples']:>8}{row['repeats']:>8}{row['median_ms']:>12.3f}"
                     f"{row['us_per_sample']:>11.2f}{_fmt_ratio(row['speedup_vs_baseline']):>13}")
        b = base.get(row["case"])
        if b is None:
            lines.append(f"{'':<6}{'baseline':<10}{row['samples']:>8}{'':>8}{'(skipped)':>12}")
        else:
            lines.append(f"{'':<6}{'baseline':<10}{b['samples']:>8}{b['repeats']:>8}{b['median_ms']:>12.3f}"
                         f"{b['us_per_sample']:>11.2f}{'1.0x':>13}")
    lines.append("")
    fl = report["flatness"]
    parts = ", ".join(f"{case} {v:.2f}" for case, v in fl["vs_1x"].items())
    lines.append(f"cost per sample against 1x: {parts}; max/min {fl['max_over_min']:.2f}")
    ag = report["agreement"]
    iters = ", ".join(f"{b['case']} {b['ik_iterations_per_solve']:.2f}" for b in report["baseline"])
    lines.append(f"baseline IK iterations per leg and sample: {iters}; unconverged solves: {ag['ik_unconverged']}")
    lines.append(f"baseline vs gaitdeck: max |joint angle diff| {ag['max_joint_angle_diff_rad']:.2e} rad "
                 f"(tolerance {ag['tolerance_rad']:.0e}): {'OK' if ag['ok'] else 'DISAGREE'}; "
                 f"max |COM diff| {ag['max_com_diff_m']:.2e} m")
    lines.append(f"baseline: {report['baseline_method']}")
    if report["analyze_returned_cached_result"]:
        lines.append("NOTE: analyze returned the same object for repeated calls (a result cache): the timings "
                     "above measure the cache, not the analysis")
    if "imported" in report:
        from .imported import format_imported

        lines.append(format_imported(report["imported"]))
    lines.append("")
    lines.append("targets:")
    for t in report["targets"]:
        val = t["value"]
        shown = f"{val:.3f} ms" if t["unit"] == "ms" else (f"{val:.1f}x" if t["unit"] == "x" else f"{val:.2f}")
        lines.append(f"  {t['name']}: {'met' if t['met'] else 'MISSED'} ({shown})")
    lines.append("")
    lines.append(f"machine: {m['cpu']}, {m['cpu_count']} CPUs ({m['machine']}, {m['system']}); "
                 f"OPENBLAS_CORETYPE={m['OPENBLAS_CORETYPE'] or '(unset)'}")
    lines.append(f"python {m['python']}, numpy {m['numpy']}, pinocchio {m['pinocchio']}, gaitdeck {m['gaitdeck']}; "
                 f"{m['date']}")
    if report["quick"]:
        lines.append("(--quick: few repeats, medians are rough; the 100x baseline is skipped)")
    return "\n".join(lines)
