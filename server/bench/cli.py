"""``gaitdeck bench``'s options: which benchmark runs (the analysis by default; ``--dashboard``,
``--bridge``, ``--load``, ``--flood``, ``--physics``, ``--fidelity``) and how its report prints."""

from __future__ import annotations

import argparse
import json
import sys

from .analysis import DEFAULT_REPEAT, QUICK_REPEAT, format_report, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="gaitdeck bench",
        description="Time the analysis of the forward_walk preset (1x, 10x, 100x samples) against a plain "
                    "pinocchio per-sample loop. A report, not a test: the exit status is 0 even if a target is missed.",
    )
    parser.add_argument("--repeat", type=int, default=None, metavar="N",
                        help=f"timed calls of the 1x analysis (larger cases use fewer; default {DEFAULT_REPEAT})")
    parser.add_argument("--json", action="store_true", help="print the report as JSON only")
    parser.add_argument("--quick", action="store_true",
                        help="one timed call per case and no 100x baseline (a smoke run, medians are rough)")
    parser.add_argument("--dashboard", action="store_true",
                        help="also time slider change -> new drawing in headless Chromium (1 and 10 pages) and "
                             "the server side of it (needs Debian chromium; ~3 min, ~1.5 with --quick)")
    parser.add_argument("--bridge", action="store_true",
                        help="only the robot bridge: the 100 Hz loop on the emulated servo bus (60 s, 10 s with "
                             "--quick) against a sleep(dt) baseline, and push-to-applied latency")
    parser.add_argument("--bridge-seconds", type=float, default=None, help="length of the bridge run [s]")
    parser.add_argument("--load", action="store_true",
                        help="only walking under load: CPU hogs, gaitdeck serve with its built-in robot, Chromium on "
                             "the page; a walk started from the page for 60 s (15 with --quick): watchdog trips, "
                             "missed ticks, sim lag, heartbeat round trip (needs Debian chromium)")
    parser.add_argument("--hogs", type=int, default=4, help="CPU hogs of --load (default 4)")
    parser.add_argument("--load-seconds", type=float, default=None, help="length of the --load walk [s]")
    parser.add_argument("--flood", action="store_true",
                        help="only the bridge under a network flood: a servo-sim bridge walking for the operator while "
                             "attacker processes send 1 MB frames unauthenticated, hold up to 1000 idle connections "
                             "and flood status requests (60 s, 15 with --quick): watchdog trips, missed ticks, "
                             "heartbeat round trip, the bridge's memory")
    parser.add_argument("--attacker-nice", type=int, default=0,
                        help="run --flood's attackers at this niceness (e.g. 19): a model of attackers on other "
                             "machines, whose CPU is not the robot's (default 0: they share the cores)")
    parser.add_argument("--fidelity", action="store_true",
                        help="only the verdict against physics: N random gaits (perturbed presets and one-harmonic "
                             "gaits) analysed and walked on the bridge's MuJoCo robot with the disturbance set: the "
                             "confusion matrix, balanced accuracy, the margin's AUC (~1 s per gait per core)")
    parser.add_argument("--gaits", type=int, default=200, help="gaits of --fidelity (default 200; 20 with --quick)")
    parser.add_argument("--seed", type=int, default=0, help="the seed --fidelity draws its gaits from (default 0)")
    parser.add_argument("--physics", action="store_true",
                        help="only physics in the loop: mujoco.rollout against the engine's tick loop, the physics "
                             "step's effect on the verdict, slider -> physics verdict in headless Chromium, and the "
                             "dashboard latency with the physics worker off and on (~4 min, ~2 with --quick)")
    args = parser.parse_args(argv)
    if args.physics:
        from .physics import format_physics_benchmark, run_physics_benchmark

        progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True))
        r = run_physics_benchmark(args.quick, progress=progress)
        print(json.dumps(r, indent=2, default=float) if args.json else format_physics_benchmark(r))
        return 0
    if args.fidelity:
        from ...hardware.bench.fidelity import format_fidelity, run_fidelity

        if args.gaits < 1:
            parser.error("--gaits must be at least 1")
        progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True))
        r = run_fidelity(20 if args.quick and args.gaits == 200 else args.gaits, args.seed, progress=progress)
        print(json.dumps(r, indent=2, default=float) if args.json else format_fidelity(r))
        return 0
    if args.flood:
        from ...hardware.bench.flood import format_flood, run_flood

        if not 0 <= args.attacker_nice <= 19:
            parser.error("--attacker-nice must be 0-19")
        r = run_flood(15.0 if args.quick else 60.0, attacker_nice=args.attacker_nice,
                      log=(lambda *a: None) if args.json else
                      (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True)))
        print(json.dumps(r, indent=2) if args.json else format_flood(r))
        return 0
    if args.load:
        from .load import format_load_benchmark, run_load_benchmark

        if args.hogs < 0:
            parser.error("--hogs must be 0 or more")
        progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True))
        r = run_load_benchmark(args.load_seconds or (15.0 if args.quick else 60.0), args.hogs, progress=progress)
        print(json.dumps(r, indent=2) if args.json else format_load_benchmark(r))
        return 0
    if args.bridge:
        from ...hardware.bench.bridge import format_bridge_benchmark, run_bridge_benchmark

        progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True))
        seconds = args.bridge_seconds or (10.0 if args.quick else 60.0)
        r = run_bridge_benchmark(seconds, baseline_seconds=min(10.0, seconds), pushes=1 if args.quick else 3,
                                 progress=progress)
        print(json.dumps(r, indent=2) if args.json else format_bridge_benchmark(r))
        return 0
    if args.repeat is not None and args.repeat < 1:
        parser.error("--repeat must be at least 1")
    repeat = args.repeat if args.repeat is not None else (QUICK_REPEAT if args.quick else DEFAULT_REPEAT)

    progress = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True))
    report = run(repeat=repeat, quick=args.quick, progress=progress)
    if args.dashboard:
        from .dashboard import format_dashboard_benchmark, run_dashboard_benchmark

        if progress:
            progress("timing the dashboard in headless Chromium")
        report = {"analysis": report, "dashboard": run_dashboard_benchmark(args.quick)}
    if args.json:
        print(json.dumps(report, indent=2))
    elif args.dashboard:
        print(format_report(report["analysis"]))
        print()
        print(format_dashboard_benchmark(report["dashboard"]))
    else:
        print(format_report(report))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
