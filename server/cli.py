"""The ``gaitdeck`` command line.

    gaitdeck serve [--host H] [--port P] [--profile FILE] [--data-dir DIR] [--robot builtin|none|ws://HOST:PORT] [--no-physics]
                   [--token T | --token-file F | --no-token] [--allow-origin O] [--allow-host H]
    gaitdeck bridge --backend dynamixel|servo-sim|physics [--device DEV --baud B --protocol 1|2]
                    [--host H --port P] [--token-file FILE] [--rate HZ] [--gate physics|analytic]
    gaitdeck push PARAMS --bridge ws://HOST:PORT [--token-file FILE] [--start] [--wait S] [--hold S]
    gaitdeck analyze PARAMS.json|yaml|PRESET [--profile FILE] [--rate HZ] [--json] [--physics [--walk S]]
    gaitdeck presets [NAME] [--format json|yaml] [--profile FILE]
    gaitdeck urdf [--profile FILE] [-o FILE]
    gaitdeck profile import ROBOT.urdf [-o robot.yaml] [--map MAP.yaml] [--servo MODEL] [--stance JOINT=DEG ...]
    gaitdeck calibrate --joint LEG.JOINT [--device DEV] [--degrees D] [--torque-limit F] [--at-zero] [--answer y|n]
    gaitdeck bench [--repeat N] [--json] [--quick]

``analyze`` exits 0 when the gait is stable and feasible, 1 when it is not (reasons
printed), 2 on bad input (the field and the reason printed). With ``--physics`` the set is
also walked on the bridge's MuJoCo robot (``hardware/physics_verdict.py``: the nominal walk,
then the disturbance set) and the exit code is the bridge's gate (``hardware/push_gate.py``):
0 accepted, 1 refused.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

EXIT_OK, EXIT_NOT_OK, EXIT_BAD_INPUT = 0, 1, 2


def _load_profile(path):
    from ..kinematics.profile import default_profile, load_profile

    return default_profile() if path is None else load_profile(path)


def _fmt_mm(v: float) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v * 1000:.1f} mm"


def format_summary(result) -> str:
    """The human summary printed by ``gaitdeck analyze``."""
    s = result.summary
    verdict = "OK: stable and feasible" if s.ok else "NOT OK: " + ", ".join(
        w for w, flag in (("unstable", not s.stable), ("infeasible", not s.feasible)) if flag)
    lines = [
        f"gaitdeck analysis, profile {result.profile_name}: {verdict}",
        f"  cycle            {s.period_s:.3f} s, {s.samples} samples; double support {s.double_support_fraction * 100:.0f} %"
        + (f", flight {s.flight_fraction * 100:.0f} %" if s.flight_fraction else "")
        + ("; the feet swap at one instant (no double support)" if s.support_exchange == "instant" else ""),
        f"  motion           {s.forward_speed_m_s:.3f} m/s forward, {s.lateral_speed_m_s:.3f} m/s left, "
        f"{s.turn_rate_rad_s:.3f} rad/s turning; stride {s.stride_length_m:.3f} m",
        f"  COM height       {s.com_height_m:.3f} m",
        f"  ZMP margin       multi-mass (Eq. 4.3) {_fmt_mm(s.min_zmp_margin_m)} at t = {s.min_zmp_margin_time_s:.3f} s; "
        f"LIPM (Eq. 4.5) {_fmt_mm(s.min_zmp_margin_lipm_m)}; exact (Eq. 4.1) {_fmt_mm(s.min_zmp_margin_exact_m)}",
        f"  worst speed      {s.worst_joint_speed['leg']} {s.worst_joint_speed['joint']} "
        f"{s.worst_joint_speed['value_rad_s']:.2f} / {s.worst_joint_speed['limit_rad_s']:.2f} rad/s "
        f"({s.worst_joint_speed['ratio'] * 100:.0f} %) at t = {s.worst_joint_speed['time_s']:.3f} s",
        f"  worst torque     {s.worst_joint_torque['leg']} {s.worst_joint_torque['joint']} "
        f"{s.worst_joint_torque['value_nm']:.1f} / {s.worst_joint_torque['available_nm']:.1f} N m available "
        f"({s.worst_joint_torque['ratio'] * 100:.0f} % of the torque-speed line) at t = {s.worst_joint_torque['time_s']:.3f} s",
        f"  double support   max slip {_fmt_mm(s.max_double_support_slip_m)}"
        + (" (CONFLICT: the legs fight)" if s.double_support_conflict else ""),
        f"  feet             swing clearance {_fmt_mm(s.min_swing_clearance_m)}, closest soles {_fmt_mm(s.min_foot_distance_m)}"
        + (" (COLLISION)" if s.foot_collision else "") + f", touchdown {s.max_touchdown_speed_m_s:.2f} m/s",
        f"  power            {s.total_power_w:.1f} W electrical (both legs), {s.energy_per_cycle_j:.1f} J per cycle",
        "",
        f"  Energy, one leg (Table 7.1 layout, {result.energy.window_s:g} s at {result.energy.supply_voltage_v:g} V):",
        f"    {'joint':<12} {'current (A)':>12} {'power (W)':>10} {'energy (J)':>11}",
    ]
    for row in result.energy.rows:
        lines.append(f"    {row.joint:<12} {row.current_a:>12.3f} {row.power_w:>10.3f} {row.energy_j:>11.3f}")
    e = result.energy
    lines.append(f"    {'total':<12} {e.total_current_a:>12.3f} {e.total_power_w:>10.3f} {e.total_energy_j:>11.3f}")
    if result.warnings:
        lines.append("")
        lines.append("  Warnings:")
        for w in result.warnings:
            lines.append(f"    [{w.severity}] {w.code}: {w.message}")
    return "\n".join(lines)


def format_physics(judgement) -> str:
    """The physics section ``gaitdeck analyze --physics`` prints."""
    result, robust, verdict, decision = judgement.result, judgement.robust, judgement.verdict, judgement.gate
    lines = ["", f"  Physics (the bridge's MuJoCo robot, from stand through the entry): {verdict.value}"]
    lines += [f"    {r}" for r in verdict.reasons]
    if result.walked:
        lines.append(f"    walk             {result.distance_m:.3f} m forward (plan {result.planned_distance_m:.3f}), "
                     f"{result.lateral_m:.3f} m left (plan {result.planned_lateral_m:.3f}), heading drift "
                     f"{math.degrees(result.heading_drift_rad):.1f} deg over "
                     f"{result.simulated_s - result.walk_started_s:.1f} s")
    c = result.comparison
    if c is not None:
        rms = ", ".join(f"{k} {_fmt_mm(v)}" for k, v in c.cop_rms_m.items())
        lines.append(f"    COP vs ZMP       RMS {rms} (closest: {c.closest_zmp}); COM vs plan {_fmt_mm(c.com_rms_m)}")
        split = c.cop_rms_by_support_m
        lines.append(f"                     multi-mass in single support {_fmt_mm(split.get('single'))}, "
                     f"in double support {_fmt_mm(split.get('double'))}")
    if result.predicted_peak_torque_nm is not None:
        worst = result.peak_torque_nm.max(axis=0)
        pred = result.predicted_peak_torque_nm.max(axis=0)
        from ..kinematics.profile import JOINTS

        lines.append("    peak torque      " + ", ".join(f"{j} {m:.1f}/{p:.1f}" for j, m, p in zip(JOINTS, worst, pred))
                     + " N m (measured/predicted)")
    lines.append(f"    disturbances     survives {robust.survived} of {robust.total}"
                 + (f"; broken by {', '.join(robust.broken_by())}" if robust.broken_by() else ""))
    lines.append(f"  Bridge gate ({decision.policy}): {'ACCEPTED' if decision.accepted else 'REFUSED'}")
    lines += [f"    {r}" for r in decision.reasons] + [f"    warning: {w}" for w in decision.warnings]
    return "\n".join(lines)


def run_physics(params, profile, result, walk_s: float):
    """Both physics stages and the gate, for ``analyze --physics``."""
    from ..hardware.physics_rollout import PhysicsRobot, RolloutSettings, default_threads
    from ..hardware.physics_verdict import SimulationOptions, judge

    robot = PhysicsRobot(profile, RolloutSettings(threads=default_threads()))
    return judge(robot, params, result, SimulationOptions(walk_s=walk_s))


def bad_input(e, prog: str = "gaitdeck") -> int:
    """Print every field error of an InputError (the field and the reason) and give exit 2."""
    print(f"{prog}: bad input: {e.describe()}", file=sys.stderr)
    return EXIT_BAD_INPUT


def cmd_analyze(args) -> int:
    from pydantic import ValidationError

    from ..gait.analysis import AnalysisOptions, analyze
    from ..gait.errors import params_error_from_validation
    from ..gait.params_io import load_params_or_preset
    from ..kinematics.errors import InputError, UnreachablePoseError

    try:
        profile = _load_profile(args.profile)
        params = load_params_or_preset(args.params, profile)
        try:
            options = AnalysisOptions(sample_rate_hz=args.rate)
        except ValidationError as e:
            raise params_error_from_validation(e) from None
    except InputError as e:
        if getattr(e, "field", "") == "sample_rate_hz":
            e = type(e)("--rate", e.reason)
        return bad_input(e)
    if not (math.isfinite(args.walk) and 0 < args.walk <= 120):
        return bad_input(InputError("--walk", f"{args.walk!r} s: give a walk of more than 0 and at most 120 s"))
    try:
        result = analyze(params, profile, options)
    except InputError as e:
        return bad_input(e)
    except UnreachablePoseError as e:
        if args.json:
            print(json.dumps({"ok": False, "error": "unreachable_pose", **e.to_dict()}))
        else:
            print(f"gaitdeck analysis: NOT OK: {e}")
        return EXIT_NOT_OK
    physics = run_physics(params, profile, result, args.walk) if args.physics else None
    if args.json:
        doc = result.to_dict(arrays=True)
        if physics is not None:
            doc["physics"] = physics.to_dict()
        print(json.dumps(doc, allow_nan=False))
    else:
        print(format_summary(result) + ("" if physics is None else format_physics(physics)))
    if physics is not None:
        return EXIT_OK if physics.gate.accepted else EXIT_NOT_OK
    return EXIT_OK if result.summary.ok else EXIT_NOT_OK


def cmd_presets(args) -> int:
    from ..gait.errors import ParamsError
    from ..gait.params_io import dump_params
    from ..gait.presets import PRESET_DESCRIPTIONS, get_preset, preset_names
    from ..gait.scaled_presets import fitted_preset
    from ..kinematics.errors import InputError

    if args.name is None:
        width = max(len(n) for n in preset_names())
        for name in preset_names():
            print(f"{name:<{width}}  {PRESET_DESCRIPTIONS.get(name, '')}")
        return EXIT_OK
    try:
        get_preset(args.name)  # an unknown name: the presets' error
        params = get_preset(args.name) if args.profile is None else fitted_preset(args.name, _load_profile(args.profile))
    except (ParamsError, InputError) as e:
        return bad_input(e)
    sys.stdout.write(dump_params(params, args.format, args.name))
    return EXIT_OK


def cmd_urdf(args) -> int:
    from ..kinematics.errors import InputError
    from ..kinematics.robot_model import urdf_from_profile

    try:
        text = urdf_from_profile(_load_profile(args.profile))
    except InputError as e:
        return bad_input(e)
    if args.output:
        Path(args.output).write_text(text)
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _stance(items) -> dict[str, float]:
    from ..kinematics.urdf_file import UrdfError

    out = {}
    for item in items or ():
        name, sep, deg = item.partition("=")
        try:
            out[name] = float(deg)
        except ValueError:
            raise UrdfError(f"stance.{name[:80]}", f"expected JOINT=DEGREES, got {item[:80]!r}") from None
        if not sep or not name or not math.isfinite(out[name]):
            raise UrdfError(f"stance.{name[:80]}", f"expected JOINT=DEGREES, got {item[:80]!r}")
    return out


def _servo_choice(name):
    """``--servo MODEL``: the Dynamixel model's e-manual data for every leg joint (or None)."""
    if name is None:
        return None
    from ..hardware.dynamixel.models import UnknownModelError, get_model, profile_entry
    from ..kinematics.errors import InputError
    from ..kinematics.urdf_import import ServoChoice

    try:
        model = get_model(name)
    except UnknownModelError as e:
        raise InputError("--servo", str(e)[:200]) from None
    return ServoChoice(model.name, profile_entry(model), int(model.protocol))


def cmd_profile_import(args) -> int:
    """A profile from a URDF: the guessed legs printed, the profile checked by loading it, then
    written whole (a temporary file renamed) or printed."""
    from ..kinematics.documents import DocumentError, parse_document
    from ..kinematics.errors import InputError
    from ..kinematics.profile import profile_from_dict
    from ..kinematics.urdf_import import import_urdf_file, profile_yaml
    from .store import atomic_write_text

    try:
        mapping = None
        if args.map:
            try:
                mapping = parse_document(Path(args.map).read_text(), what=f"map {args.map}")
            except OSError as e:
                raise DocumentError("map", f"cannot read {args.map}: {e.strerror or e}") from None
        result = import_urdf_file(args.urdf, mapping, _stance(args.stance), servo=_servo_choice(args.servo))
        profile = profile_from_dict(result.document)  # what is written loads
    except InputError as e:
        return bad_input(e)
    out = sys.stderr if not args.output else sys.stdout
    rec = profile.source_file.imported
    print(f"{args.urdf}: robot {rec.robot}, trunk link {rec.trunk_link}, {profile.total_mass_kg:.3f} kg", file=out)
    for side in ("right", "left"):
        leg = getattr(rec.legs, side)
        print(f"  {side} leg: " + ", ".join(f"{j} = {getattr(leg, j).joint}" for j in
                                            ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")),
              file=out)
    print(f"  l3 {profile.l3:.4f} m, l4 {profile.l4:.4f} m, l6 {profile.l6:.4f} m, hips {profile.hip_spacing_m:.4f} m "
          f"apart; sole {profile.sole_length_m:.3f} x {profile.sole_width_m:.3f} m", file=out)
    print(f"  kinematics: {rec.kinematics}: {rec.kinematics_reason}", file=out)
    for key in ("assumed", "warnings"):
        for item in getattr(rec, key):
            print(f"  {key[:-1] if key == 'warnings' else key}: {item}", file=out)
    text = profile_yaml(result)
    if args.output:
        atomic_write_text(Path(args.output), text)
        print(f"  written to {args.output}", file=out)
    else:
        sys.stdout.write(text)
    return EXIT_OK


def cmd_serve(args) -> int:
    from .main import ServeCommand, run_server

    return run_server(ServeCommand(
        args.host, args.port, args.profile, args.data_dir, args.robot, args.robot_token_file,
        security=dict(token=args.token, token_file=args.token_file, no_token=args.no_token,
                      allow_origins=args.allow_origin or (), allow_hosts=args.allow_host or ()),
        physics=not args.no_physics))


def cmd_bridge(args) -> int:
    from ..hardware.bridge_main import BridgeCommand, run_bridge

    return run_bridge(BridgeCommand(args.backend, args.device, args.baud, args.protocol, args.host, args.port,
                                    args.token_file, args.rate, args.profile, args.params, args.min_margin,
                                    tuple(args.inject or ()), args.child, args.gate))


def cmd_push(args) -> int:
    from ..hardware.bridge_main import PushCommand, run_push

    return run_push(PushCommand(args.params, args.bridge, args.token_file, args.version, args.start, args.wait,
                                args.force, args.hold))


def cmd_calibrate(args) -> int:
    from ..hardware.backends.base import BackendError
    from ..hardware.backends.bus_options import BusOptions
    from ..hardware.calibrate import CalibrationMove, calibrate_joint
    from ..kinematics.errors import InputError

    def confirm(question: str) -> bool:
        if args.answer:
            print(f"{question} [y/n] {args.answer} (--answer)")
            return args.answer == "y"
        return input(f"{question} [y/n] ").strip().lower().startswith("y")

    try:
        move = CalibrationMove(args.joint, args.degrees, args.torque_limit, args.at_zero)
        calibrate_joint(_load_profile(args.profile), args.device, move, confirm=confirm,
                        bus_options=BusOptions(baud=args.baud, protocol=args.protocol))
    except InputError as e:
        return bad_input(e)
    except BackendError as e:
        print(f"gaitdeck calibrate: {e}", file=sys.stderr)
        return EXIT_NOT_OK
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gaitdeck", description="Tune sinusoidal humanoid gaits (J. Han's method, CHARLI-2).")
    sub = p.add_subparsers(dest="command", required=True)

    a = sub.add_parser("analyze", help="analyse one cycle of a parameter set (file or preset name)")
    a.add_argument("params", help="parameter file (.json / .yaml) or a preset name")
    a.add_argument("--profile", help="robot profile file (default: CHARLI-2)")
    a.add_argument("--rate", type=float, default=100.0, help="samples per second over the cycle [Hz] (default 100)")
    a.add_argument("--json", action="store_true", help="print the full result as JSON")
    a.add_argument("--physics", action="store_true",
                   help="also walk it on the bridge's MuJoCo robot (nominal and the disturbance set); exit code = the "
                        "bridge's gate")
    a.add_argument("--walk", type=float, default=10.0, metavar="S",
                   help="with --physics: seconds of the set alone after its ramps (default 10)")
    a.set_defaults(func=cmd_analyze)

    pr = sub.add_parser("presets", help="list the built-in presets, or print one as a parameter file")
    pr.add_argument("name", nargs="?")
    pr.add_argument("--format", choices=("json", "yaml"), default="json")
    pr.add_argument("--profile", help="robot profile: the preset scaled and fitted to it (default: CHARLI-2's own)")
    pr.set_defaults(func=cmd_presets)

    s = sub.add_parser("serve", help="run the dashboard (3D view, sliders, API) and print its URL")
    s.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    s.add_argument("--port", type=int, default=8080, help="port of the dashboard URL (default 8080)")
    s.add_argument("--profile", help="robot profile file (default: CHARLI-2)")
    s.add_argument("--data-dir", help="where saved parameter sets live (default $XDG_DATA_HOME/gaitdeck)")
    s.add_argument("--robot", default="builtin",
                   help="builtin (an in-process simulated robot, MuJoCo; the default), none, or ws://HOST:PORT of a bridge")
    s.add_argument("--robot-token-file", help="token file of the remote bridge (default ~/.config/gaitdeck/bridge-token)")
    s.add_argument("--token", help="the secret of the dashboard's URL (default: a new random one, printed in the URL)")
    s.add_argument("--token-file", help="read the token from this file (created 0600 with a random one if missing)")
    s.add_argument("--no-physics", action="store_true",
                   help="do not walk every set in physics (no physics worker process, no physics verdict in the page)")
    s.add_argument("--no-token", action="store_true", help="no token (loopback only; Host and Origin are still checked)")
    s.add_argument("--allow-origin", action="append", metavar="ORIGIN",
                   help="another origin (scheme://host[:port]) whose pages may change state, e.g. a reverse proxy's")
    s.add_argument("--allow-host", action="append", metavar="NAME", help="another name the server answers to "
                   "(the Host header), e.g. a DNS name of a wide bind; * for any")
    s.set_defaults(func=cmd_serve)

    b = sub.add_parser("bridge", help="run the robot bridge (real Dynamixel bus, emulated bus or MuJoCo robot)")
    b.add_argument("--backend", choices=("dynamixel", "servo-sim", "physics"), required=True)
    b.add_argument("--device", help="serial device of the Dynamixel bus (default /dev/ttyUSB0)")
    b.add_argument("--baud", type=int, help="bus baud rate (default: the profile's, 1000000)")
    b.add_argument("--protocol", type=int, choices=(1, 2), help="Dynamixel protocol (default: the profile's)")
    b.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    b.add_argument("--port", type=int, default=8765, help="port to listen on (default 8765; 0 picks a free one)")
    b.add_argument("--token-file", help="token file (created 0600 on first start; default ~/.config/gaitdeck/bridge-token)")
    b.add_argument("--rate", type=float, default=100.0, help="control loop rate [Hz] (default 100)")
    b.add_argument("--profile", help="robot profile file (default: CHARLI-2)")
    b.add_argument("--params", help="the set whose stand pose the robot holds at start (file or preset; default march_in_place)")
    b.add_argument("--min-margin", type=float, help="minimum multi-mass ZMP margin a pushed set must keep [m] (default 0.005)")
    b.add_argument("--gate", choices=("physics", "analytic"),
                   help="the push gate: physics (refuse what falls in this robot's MuJoCo model; excuse an analytic "
                        "ZMP error that walks robustly) or analytic (refuse every analytic error); default physics "
                        "when a MuJoCo model of the profile builds")
    b.add_argument("--inject", action="append", metavar="FAULT:ID@SECONDS",
                   help="servo-sim fault drill: e.g. drop_reply:5@3 makes servo 5 stop answering 3 s after start "
                        "(drop_reply, corrupt_checksum, error_bit, disappear, ...); repeatable")
    b.add_argument("--child", action="store_true",
                   help="run as a dashboard's built-in robot: the token (and profile) come as JSON on the first line "
                        "of stdin; when stdin closes or the parent dies, the robot stands and the bridge exits")
    b.set_defaults(func=cmd_bridge)

    pu = sub.add_parser("push", help="push a parameter set to a bridge (exit 0 accepted, 1 refused, 2 bad input, 3 link, "
                                     "4 the robot left the gait during --hold)")
    pu.add_argument("params", help="parameter file (.json / .yaml) or a preset name")
    pu.add_argument("--bridge", required=True, help="ws://HOST:PORT of the bridge")
    pu.add_argument("--token-file", help="the bridge's token file (default ~/.config/gaitdeck/bridge-token)")
    pu.add_argument("--version", help="version id the bridge acknowledges (default push-<unix time>)")
    pu.add_argument("--start", action="store_true", help="start walking after the push")
    pu.add_argument("--wait", type=float, default=0.0, help="wait up to this many seconds for the set to be applied")
    pu.add_argument("--force", action="store_true", help="take the operator lease from whoever holds it")
    pu.add_argument("--hold", type=float, default=0.0, metavar="S",
                    help="stay the operator for S seconds after the push (heartbeats keep the robot walking), then "
                         "stop it (finish the cycle, stand); Ctrl-C stops it early. Without it the bridge's watchdog "
                         "stands a walking robot 0.5 s after this command exits")
    pu.set_defaults(func=cmd_push)

    c = sub.add_parser("calibrate", help="move one joint a few degrees at low torque, ask whether it went the positive "
                                         "way, print its servo-map line (docs/bringup.md); exit 1 on a bus error")
    c.add_argument("--device", default="/dev/ttyUSB0", help="serial device of the Dynamixel bus (default /dev/ttyUSB0)")
    c.add_argument("--joint", required=True, help="LEG.JOINT, e.g. right.knee")
    c.add_argument("--degrees", type=float, default=5.0, help="how far to move the joint [deg] (default 5, at most 15)")
    c.add_argument("--torque-limit", type=float, default=0.3, help="Torque Limit meanwhile, fraction of stall (default 0.3)")
    c.add_argument("--at-zero", action="store_true", help="the joint is held at its zero pose now: print measured offsets")
    c.add_argument("--answer", choices=("y", "n"), help="answer the direction question without asking (scripts)")
    c.add_argument("--profile", help="robot profile file (default: CHARLI-2)")
    c.add_argument("--baud", type=int, help="bus baud rate (default: the profile's)")
    c.add_argument("--protocol", type=int, choices=(1, 2), help="Dynamixel protocol (default: the profile's)")
    c.set_defaults(func=cmd_calibrate)

    u = sub.add_parser("urdf", help="print the URDF of the robot profile")
    u.add_argument("--profile", help="robot profile file (default: CHARLI-2)")
    u.add_argument("-o", "--output", help="write to this file instead of stdout")
    u.set_defaults(func=cmd_urdf)

    pf = sub.add_parser("profile", help="robot profiles: import one from a URDF")
    pf_sub = pf.add_subparsers(dest="profile_command", required=True)
    pi = pf_sub.add_parser("import", help="write a profile from a URDF: the legs found whatever their joint names, "
                                          "masses, inertias, limits and the sole from the file, the rest marked "
                                          "assumed")
    pi.add_argument("urdf", help="the robot's URDF (meshes are looked up next to it)")
    pi.add_argument("-o", "--output", help="write the profile here (YAML) instead of stdout")
    pi.add_argument("--map", help="YAML/JSON {right: {hip_yaw: JOINT, ...}, left: {...}} naming each leg's joints "
                                  "instead of the guess")
    pi.add_argument("--servo", metavar="MODEL",
                    help="the Dynamixel on every leg joint (EX-106+, RX-64, RX-28, MX-106(2.0)): its e-manual motor "
                         "data, and an assumed servo map (IDs 1-6 right, 11-16 left) for the bridge")
    pi.add_argument("--stance", action="append", metavar="JOINT=DEG",
                    help="angle of a joint outside the legs (arms, head, waist) while walking; repeatable; default 0")
    pi.set_defaults(func=cmd_profile_import)

    sub.add_parser("bench", help="benchmark the analysis against a per-sample pinocchio baseline "
                                 "(gaitdeck bench --help for its options)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["bench"]:  # the benchmark parses its own options
        from .bench.cli import main as bench_main

        return bench_main(argv[1:])
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
