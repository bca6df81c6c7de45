"""``gaitdeck serve``: FastAPI (uvicorn) and the viser dashboard in one process, one URL.

Processes: this one (API, viser, analysis); the physics worker (:mod:`.physics_service`:
every analysed set walked on the bridge's MuJoCo robot, at a lower priority); the link process of the robot connection
(:mod:`gaitdeck.hardware.link`: the operator's heartbeats); the built-in robot's bridge
(:mod:`.builtin_bridge`). Ctrl-C (SIGINT) or SIGTERM stops the server, stands the built-in
robot and exits 0 without a traceback.
"""

from __future__ import annotations

import errno
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

from ..hardware.user_dirs import user_dir
from ..kinematics.errors import GaitdeckError, InputError


def port_is_free(host: str, port: int) -> tuple[bool, str]:
    """Try to bind the port; a busy port is an error for the user, never silently moved."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            return False, (e.strerror or str(e)) if e.errno != errno.EADDRINUSE else "address already in use"
    return True, ""


def build(host: str, profile_path: str | None, data_dir: str | None, dashboard: bool = True, policy=None,
          physics: bool = False):
    """The app and its context (also used by the tests). ``policy``: who may talk to it
    (``server.security.Policy``); default: port 8080 with a fresh token. ``physics``: start the
    physics worker (``server/physics_service.py``) that walks every set the session analyses."""
    from ..kinematics.profile import default_profile, load_profile
    from .app import create_app
    from .context import AppContext
    from .session import TuningSession

    profile = default_profile() if profile_path is None else load_profile(profile_path)
    ddir = Path(data_dir) if data_dir else user_dir("data")
    from .security import serve_policy

    ctx = AppContext(profile=profile, session=TuningSession(profile), data_dir=ddir,
                     security=policy if policy is not None else serve_policy(host, 8080))
    from .store import PresetStore

    ctx.store = PresetStore(ddir, profile)
    if physics:
        from .physics_service import PhysicsService

        ctx.physics = PhysicsService(profile)
        ctx.physics.follow_session(ctx.session)
    if dashboard:
        from .dashboard import Dashboard

        ctx.dashboard = Dashboard(ctx, host=host)
    return create_app(ctx), ctx


def attach_robot(ctx, robot: str | None, token_file: str | None) -> str:
    """Give the context its robot link: ``builtin`` (in-process MuJoCo bridge), ``none``, or a
    ws:// URL. Returns a line for the user; a robot that cannot start leaves the dashboard up."""
    from .robot_link import RobotLinkError

    ctx.robot_link()
    if robot in (None, "none"):
        return "no robot connected (connect one from the robot panel or POST /api/robot/connect)"
    try:
        if robot == "builtin":
            ctx.robot.start_builtin("physics")
            return f"built-in simulated robot (MuJoCo, process {ctx.robot.builtin.pid}) at {ctx.robot.url}"
        from ..hardware.auth import default_token_file, read_token

        ctx.robot.connect(robot, read_token(token_file or default_token_file()))
        return f"robot bridge at {robot}"
    except (RobotLinkError, InputError) as e:
        return f"robot not connected: {e}"
    except Exception as e:  # noqa: BLE001 - the dashboard still serves without a robot
        return f"robot not connected: the built-in robot failed to start: {e!r}"


class _Terminated(GaitdeckError):
    """SIGTERM, re-raised by uvicorn after its shutdown (or during start-up)."""


@dataclass(frozen=True)
class ServeCommand:
    """``gaitdeck serve``'s choices: where to listen, the profile and data directory, the robot
    (builtin, none or a bridge URL, with its token file), the door's security flags
    (``server.security.serve_policy``) and whether the physics worker runs."""

    host: str
    port: int
    profile_path: str | None = None
    data_dir: str | None = None
    robot: str | None = "builtin"
    robot_token_file: str | None = None
    security: dict | None = None
    physics: bool = True


def run_server(command: ServeCommand) -> int:
    """Serve until Ctrl-C / SIGTERM; 0 after a clean stop (also when it comes during start-up)."""
    import signal

    held: dict = {}

    def terminated(*_):
        raise _Terminated()

    signal.signal(signal.SIGTERM, terminated)  # uvicorn restores this handler and calls it once it has shut down
    try:
        return _serve(command, held)
    except (KeyboardInterrupt, _Terminated):
        return 0
    finally:
        _shutdown(held.get("ctx"))


def _serve(command: ServeCommand, held: dict) -> int:
    import uvicorn

    host, port = command.host, command.port
    free, why = port_is_free(host, port)
    if not free:
        print(f"gaitdeck: cannot serve on {host}:{port}: {why}; choose another with --port", file=sys.stderr)
        return 1
    try:
        from .security import serve_policy

        policy = serve_policy(host, port, **(command.security or {}))  # flags of server.security: token, origins, hosts
        app, ctx = build(host, command.profile_path, command.data_dir, policy=policy, physics=command.physics)
    except InputError as e:
        print(f"gaitdeck: bad input: {e.describe()}", file=sys.stderr)
        return 2
    held["ctx"] = ctx
    robot_line = attach_robot(ctx, command.robot, command.robot_token_file)
    config = uvicorn.Config(app, host=host, port=port, log_level="warning")
    server = uvicorn.Server(config)
    print(f"gaitdeck: dashboard at {policy.url}  (API at /api, OpenAPI at /openapi.json; Ctrl-C stops)", flush=True)
    print(f"gaitdeck: {robot_line}", flush=True)
    server.run()  # returns after SIGINT / SIGTERM, re-raising the signal it caught (see run_server)
    return 0


def _shutdown(ctx) -> None:
    """Stand the built-in robot, close the link and the session. A Ctrl-C meanwhile does not cut
    it short (it is bounded: the child's stand and close, ``builtin_bridge.STOP_TIMEOUT_S``)."""
    import signal

    if ctx is None:
        return
    signal.signal(signal.SIGINT, lambda *_: print("gaitdeck: standing the robot first (a few seconds)", flush=True))
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    robot = getattr(ctx, "robot", None)
    if robot is not None:
        builtin = robot.builtin is not None
        if builtin:
            print("gaitdeck: stopping; standing the built-in robot", flush=True)
        last = robot.close()
        if builtin:
            print(f"gaitdeck: built-in robot closed ({last or 'no word from it'})", flush=True)
    if ctx.physics is not None:
        ctx.physics.close()
    ctx.session.close()
    print("gaitdeck: stopped", flush=True)
