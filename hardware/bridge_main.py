"""``gaitdeck bridge`` and ``gaitdeck push``: the bridge process and the scripting client."""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

EXIT_OK, EXIT_REFUSED, EXIT_BAD_INPUT, EXIT_LINK, EXIT_ROBOT = 0, 1, 2, 3, 4
#: the line a started bridge prints; a parent (the dashboard) reads the URL from it
READY = re.compile(r" robot at (ws://\S+)")
#: the last line of a bridge that closed, followed by the robot's last state (standing, estop, ...)
CLOSED_PREFIX = "gaitdeck bridge: closed; the robot's last state: "


def read_handover(stream) -> dict:
    """A child bridge's first line of stdin: ``{"token": str, "profile": profile file doc or
    null}`` (the token never appears on a command line or in a file)."""
    from ..kinematics.errors import InputError

    line = stream.readline()
    try:
        doc = json.loads(line)
    except ValueError:
        doc = None
    if not isinstance(doc, dict) or not isinstance(doc.get("token"), str) or len(doc["token"]) < 16:
        raise InputError("child", "stdin's first line is not {\"token\": TOKEN (16+ characters), \"profile\": ...}")
    return doc


def _watch_parent(stream, parent_pid: int, gone: threading.Event) -> None:
    """Set ``gone`` when the parent closes our stdin (its end of the pipe) or dies."""
    def eof():
        while stream.readline():
            pass
        gone.set()

    def pid():
        while not gone.wait(0.2):
            if os.getppid() != parent_pid:  # re-parented: the parent died (a copy of the pipe may live on)
                gone.set()

    threading.Thread(target=eof, name="gaitdeck-parent-eof", daemon=True).start()
    threading.Thread(target=pid, name="gaitdeck-parent-pid", daemon=True).start()


def parse_inject(spec: str) -> tuple[str, int, float]:
    """``FAULT:ID@SECONDS`` (e.g. ``drop_reply:5@3``) -> (fault, servo id, delay [s])."""
    from ..kinematics.errors import InputError
    from .dynamixel.emulator import Fault

    try:
        what, when = spec.split("@")
        fault, sid = what.split(":")
        fault = Fault(fault).value
        return fault, int(sid), float(when)
    except ValueError:
        raise InputError("inject", f"{spec!r} is not FAULT:ID@SECONDS with FAULT one of "
                                   f"{', '.join(f.value for f in Fault)}") from None


@dataclass(frozen=True)
class DrilledBackend:
    """A backend spec whose emulated chain gets fault drills: each fault injected SECONDS
    after the backend is built (in the engine's process, where the chain lives)."""

    spec: Callable
    drills: tuple[tuple[str, int, float], ...]

    def __call__(self):
        from .dynamixel.packets import P1ErrorBit

        bk = self.spec()
        for fault, sid, delay in self.drills:
            kw = {"error_bits": int(P1ErrorBit.OVERLOAD)} if fault == "error_bit" else {}
            t = threading.Timer(delay, lambda f=fault, i=sid, k=kw: bk.chain.inject(i, f, **k))
            t.daemon = True
            t.start()
        return bk


@dataclass(frozen=True)
class BridgeCommand:
    """What ``gaitdeck bridge`` is asked to do (its options; see ``gaitdeck bridge --help``).

    backend: ``dynamixel``, ``servo-sim`` or ``physics``; device, baud, protocol: the bus (None:
    the profile's); host, port: where to listen (port 0: a free one); token_file: None, the
    default path; rate_hz: the control loop [Hz]; profile_path: None, CHARLI-2; params: the set
    whose stand pose the robot holds at start (None: march_in_place, fitted to the profile); min_margin_m: the smallest
    ZMP margin a pushed set must keep [m] (None: the safety default); inject: servo-sim fault
    drills ``FAULT:ID@SECONDS``; child: the bridge of a dashboard (see :func:`run_bridge`);
    gate: the push gate's policy, "physics" or "analytic" (None: physics when a MuJoCo model of
    the profile can be built, else analytic; ``hardware/push_gate.py``).
    """

    backend: str
    device: str | None = None
    baud: int | None = None
    protocol: int | None = None
    host: str = "127.0.0.1"
    port: int = 8765
    token_file: str | None = None
    rate_hz: float = 100.0
    profile_path: str | None = None
    params: str | None = None
    min_margin_m: float | None = None
    inject: tuple[str, ...] = ()
    child: bool = False
    gate: str | None = None


def choose_gate(asked: str | None, profile) -> tuple[str, str]:
    """The push gate's policy and why: the one asked for, or physics when a MuJoCo model of the
    profile builds (a real robot's bridge judges pushes on its model too), else analytic.
    Raises InputError for an unknown policy or a physics gate without a model."""
    from ..kinematics.errors import InputError
    from .push_gate import POLICIES

    if asked is not None and asked not in POLICIES:
        raise InputError("gate", f"{asked!r} is not one of {', '.join(POLICIES)}")
    if asked == "analytic":
        return "analytic", "asked for: every analytic error refuses"
    try:
        from .backends.mujoco_model import build_model

        build_model(profile)
    except Exception as e:  # noqa: BLE001 - no MuJoCo, or a profile it cannot model
        if asked == "physics":
            raise InputError("gate", f"the physics gate needs a MuJoCo model of {profile.name}: {e}") from e
        return "analytic", f"no physics model of {profile.name} ({e}): every analytic error refuses"
    return "physics", ("asked for" if asked else "a MuJoCo model of the profile is available") + \
        ": a set that falls in physics is refused; an analytic ZMP error is excused when it walks robustly"


def run_bridge(cmd: BridgeCommand) -> int:
    """Run the bridge until SIGINT / SIGTERM, then stand the robot and exit.

    ``cmd.child``: the bridge of a dashboard (``gaitdeck serve``'s built-in robot). The token (and
    the dashboard's robot profile) come on the first line of stdin; when stdin closes or the
    parent dies (even killed with -9) the robot stands and the bridge exits: no orphan walks on.
    """
    backend, rate_hz, child = cmd.backend, cmd.rate_hz, cmd.child
    from ..gait.params_io import load_params_or_preset
    from ..kinematics.errors import InputError
    from ..kinematics.profile import default_profile, load_profile
    from .auth import default_token_file, load_or_create_token
    from .backends import BackendSpec
    from .backends.base import BackendError
    from .bridge import Bridge
    from .engine import EngineConfig
    from .safety import SafetyConfig

    try:
        handover = read_handover(sys.stdin) if child else None
        if handover is not None and handover.get("profile") is not None:
            from ..kinematics.profile import profile_from_dict

            profile = profile_from_dict(handover["profile"])
        else:
            profile = default_profile() if cmd.profile_path is None else load_profile(cmd.profile_path)
        initial = load_params_or_preset(cmd.params or "march_in_place", profile)  # fitted to the robot
        if not 10.0 <= rate_hz <= 1000.0:
            raise InputError("rate", f"{rate_hz:g} Hz is outside 10-1000 Hz")
        drills = [parse_inject(x) for x in cmd.inject]
        if drills and backend != "servo-sim":
            raise InputError("inject", "fault drills are for the servo-sim backend only")
        if handover is not None:
            path, token, created = None, handover["token"], False
        else:
            path = Path(cmd.token_file) if cmd.token_file else default_token_file()
            token, created = load_or_create_token(path)
        opts = {}
        if backend == "dynamixel":
            opts = {"device": cmd.device or "/dev/ttyUSB0", "baud": cmd.baud, "protocol": cmd.protocol}
        elif backend == "servo-sim":
            opts = {"baud": cmd.baud, "protocol": cmd.protocol}
        bk = BackendSpec(backend, profile, opts)  # built and run in the engine's own process
        if drills:
            bk = DrilledBackend(bk, tuple(drills))
        gate, why = choose_gate(cmd.gate, profile)
        safety = SafetyConfig(**({} if cmd.min_margin_m is None else {"min_zmp_margin_m": cmd.min_margin_m}),
                              gate=gate)
        bridge = Bridge(bk, profile, token, initial, host=cmd.host, port=cmd.port, engine_config=EngineConfig(rate_hz=rate_hz),
                        safety=safety)
    except InputError as e:
        print(f"gaitdeck bridge: bad input: {e.describe()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (BackendError, OSError) as e:
        print(f"gaitdeck bridge: cannot open the {backend} backend: {e}", file=sys.stderr)
        return EXIT_LINK
    if created:
        print(f"gaitdeck bridge: new token written to {path} (mode 0600); give it to the dashboard:\n  {token}",
              flush=True)
    try:
        bridge.start()
    except BackendError as e:  # told by the engine's process
        print(f"gaitdeck bridge: cannot open the {backend} backend: {e}", file=sys.stderr)
        bridge.stop()
        return EXIT_LINK
    except (OSError, RuntimeError) as e:
        print(f"gaitdeck bridge: {e}", file=sys.stderr)
        try:
            bridge.engine.stop_loop()
        except Exception:  # noqa: BLE001
            pass
        return EXIT_LINK
    except Exception as e:  # noqa: BLE001 - the backend failed to open
        print(f"gaitdeck bridge: cannot start the {backend} backend: {e}", file=sys.stderr)
        return EXIT_LINK
    done, parent_gone = threading.Event(), threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    if child:
        _watch_parent(sys.stdin, os.getppid(), parent_gone)
        threading.Thread(target=lambda: (parent_gone.wait(), done.set()), daemon=True).start()
    where = "token from the dashboard" if child else f"token in {path}"
    priority = getattr(bridge.engine, "priority", "in the bridge's process")
    print(f"gaitdeck bridge: {backend} robot at {bridge.url} ({rate_hz:g} Hz, engine at {priority}; {where}; "
          "Ctrl-C stands the robot and exits)", flush=True)
    print(f"gaitdeck bridge: push gate {gate} ({why})", flush=True)
    done.wait()
    if parent_gone.is_set():  # nobody reads our output any more: a write would fail (EPIPE)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
    print("gaitdeck bridge: standing the robot and closing", flush=True)
    bridge.stop()
    last = bridge.engine.telemetry[-1]["state"] if bridge.engine.telemetry else "never started"
    print(f"{CLOSED_PREFIX}{last}", flush=True)
    return EXIT_OK


@dataclass(frozen=True)
class PushCommand:
    """What ``gaitdeck push`` is asked to do (its options; see ``gaitdeck push --help``).

    params: a parameter file or a preset name; bridge_url: ``ws://HOST:PORT``; token_file: None,
    the default path; version: the id the bridge acknowledges (None: ``push-<unix time>``);
    start: start walking after the push; wait_applied_s: wait this long for the set to be
    applied [s] (0: no wait); force: take the operator lease; hold_s: stay the operator this
    long [s]; stop_at_end: stop the robot (finish the cycle, stand) at the end of a hold.
    """

    params: str
    bridge_url: str
    token_file: str | None = None
    version: str | None = None
    start: bool = False
    wait_applied_s: float = 0.0
    force: bool = False
    hold_s: float = 0.0
    stop_at_end: bool = True


def run_push(cmd: PushCommand) -> int:
    """Push one set; exit 0 accepted (and applied if waited for), 1 refused, 2 bad input, 3 link,
    4 the robot left walking during ``--hold`` (e-stop, fault, fall, or the lease taken).

    ``hold_s`` keeps this process the operator (lease + heartbeats) for that long after the
    push, printing the robot's state, so a script can walk the robot without the bridge's
    watchdog standing it when the script exits; Ctrl-C ends the hold early. At the end of a
    hold the robot is stopped (finish the cycle, stand) and the command waits for "standing".
    """
    import json
    import math
    import time

    from ..gait.params_io import load_params_or_preset
    from ..kinematics.errors import InputError
    from .auth import default_token_file, read_token
    from .client import BridgeClient, BridgeError

    wait_applied_s, hold_s = cmd.wait_applied_s, cmd.hold_s
    try:
        if not (math.isfinite(wait_applied_s) and wait_applied_s >= 0):
            raise InputError("wait", f"{wait_applied_s!r} s is not a finite time >= 0")
        if not (math.isfinite(hold_s) and hold_s >= 0):
            raise InputError("hold", f"{hold_s!r} s is not a finite time >= 0")
        p = load_params_or_preset(cmd.params)
        token = read_token(Path(cmd.token_file) if cmd.token_file else default_token_file())
    except InputError as e:
        print(f"gaitdeck push: bad input: {e.describe()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    version = cmd.version or f"push-{int(time.time())}"
    try:
        with BridgeClient(cmd.bridge_url, token, name="gaitdeck-push") as client:
            mark = client.mark()  # the events from here on count, even those before a wait begins
            client.acquire_lease(force=cmd.force)
            verdict = client.push(p.model_dump(mode="json"), version)
            if verdict["type"] != "accepted":
                print(f"gaitdeck push: {version} REFUSED by the bridge:", file=sys.stderr)
                for r in verdict.get("reasons", []):
                    print(f"  - {r}", file=sys.stderr)
                return EXIT_REFUSED
            s = verdict.get("summary") or {}
            print(f"gaitdeck push: {version} accepted ({verdict.get('applies')}); min ZMP margin "
                  f"{s.get('min_zmp_margin_m', float('nan')) * 1000:.1f} mm; {len(verdict.get('changes', []))} fields change",
                  flush=True)
            moving = client.mark()  # the hold counts what happens from the start on, not from its own first wait
            if cmd.start:
                client.start()
            if wait_applied_s > 0:
                applied = lambda e: e.get("event") == "applied" and e.get("version") == version  # noqa: E731
                if client.status().get("applied_version") != version \
                        and _first_event(client, applied, wait_applied_s, mark) is None:
                    print(f"gaitdeck push: {version} accepted but not applied within {wait_applied_s:g} s "
                          f"(state {client.status().get('state')})", file=sys.stderr)
                    return EXIT_LINK
                print(f"gaitdeck push: {version} applied", flush=True)
            if hold_s > 0:
                code = _hold(client, hold_s, moving)
                if code != EXIT_OK:
                    return code
                if cmd.stop_at_end and client.status().get("state") == "walking":
                    stopping = client.mark()
                    client.stop()
                    stood = _first_event(client, lambda e: e.get("event") == "standing", 30.0, stopping)
                    print("gaitdeck push: stopped, the robot stands" if stood else
                          "gaitdeck push: stop sent; no 'standing' within 30 s", flush=True)
            print(json.dumps({"version": version, "accepted": True}))
    except BridgeError as e:
        print(f"gaitdeck push: {e}", file=sys.stderr)
        # refused: the robot did not start (e-stop, fault, fall, stopping): what the exit code 1 says
        return EXIT_BAD_INPUT if e.code == "auth" else (
            EXIT_REFUSED if e.code.startswith("lease") or e.code == "refused" else EXIT_LINK)
    return EXIT_OK


def _first_event(client, pred, timeout_s: float, since: int) -> dict | None:
    """The first message after ``since`` (a ``client.mark()``) that satisfies ``pred``, or None
    when none comes within ``timeout_s`` [s]."""
    from .client import BridgeError

    try:
        return client.wait_for(pred, timeout_s, since=since)
    except BridgeError as e:
        if e.code == "timeout":
            return None
        raise


def _hold(client, hold_s: float, since: int) -> int:
    """Stay the operator for ``hold_s`` [s] (the client's heartbeats keep the watchdog quiet),
    printing the state every 2 s; Ctrl-C ends it early. Exit 4 if the robot stops walking on
    its own account (e-stop, fault, fall) or the lease is taken."""
    import time

    from .client import BridgeError

    bad = ("estop", "fault", "fallen", "lease_lost", "watchdog")
    deadline = time.monotonic() + hold_s
    print(f"gaitdeck push: holding the lease for {hold_s:g} s (Ctrl-C to stop the robot now)", flush=True)
    try:
        while (left := deadline - time.monotonic()) > 0:
            # the next mark is taken before the wait: whatever came during it is looked at again,
            # nothing is skipped, and the client's bounded history never runs past the mark
            following = client.mark()
            hit = _first_event(client, lambda e: e.get("event") in bad, min(left, 2.0), since)
            since = following
            if hit is not None:
                print(f"gaitdeck push: the robot left the gait: {hit.get('event')}: {hit.get('reason', hit.get('by', ''))}",
                      file=sys.stderr)
                return EXIT_ROBOT
            try:
                st = client.status()
            except BridgeError as e:
                print(f"gaitdeck push: {e}", file=sys.stderr)
                return EXIT_LINK
            print(f"  state {st.get('state')}, applied {st.get('applied_version')}, phase {st.get('phase', 0):.2f}",
                  flush=True)
    except KeyboardInterrupt:
        print("gaitdeck push: interrupted, stopping the robot", flush=True)
    return EXIT_OK
