"""``gaitdeck push`` (hardware/bridge_main.run_push) against a bridge in this process.

The bridge runs its engine in real time at 100 Hz over the ideal backend with short ramps, as
in test_bridge.py. Each test calls ``run_push`` as the CLI does and checks its exit code, what
it printed and what the bridge did.
"""

import json
import threading
import time

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.bridge import Bridge
from gaitdeck.hardware.bridge_main import (EXIT_BAD_INPUT, EXIT_LINK, EXIT_OK, EXIT_REFUSED, EXIT_ROBOT, PushCommand,
                                           parse_inject, run_push)
from gaitdeck.hardware.client import BridgeClient
from gaitdeck.hardware.engine import EngineConfig
from gaitdeck.kinematics.errors import InputError

from tests.support.ideal_backend import IdealBackend
from tests.support.waiting import wait_until

TOKEN = "T0ken-for-the-push-tests-0123456789abcdef0"
RAMP = 0.5


def started_bridge(profile, stand_ramp_cycles: float = 0.5) -> Bridge:
    backend = IdealBackend()
    backend.simulated_time = False
    b = Bridge(backend, profile, TOKEN, get_preset("march_in_place"), port=0,
               engine_config=EngineConfig(ramp_cycles=RAMP, stand_ramp_cycles=stand_ramp_cycles, entry_cycles=0.0))
    b.start()
    return b


@pytest.fixture
def bridge(profile):
    b = started_bridge(profile)
    yield b
    b.engine.submit("estop")
    deadline = time.monotonic() + 2
    while b.engine.state == "walking" and time.monotonic() < deadline:
        time.sleep(0.01)
    b.stop()


@pytest.fixture
def token_file(tmp_path):
    p = tmp_path / "bridge-token"
    p.write_text(TOKEN + "\n")
    p.chmod(0o600)
    return str(p)


def push(bridge, token_file, params="forward_walk", version="cli-1", start=False, wait=0.0, force=False, hold=0.0):
    return run_push(PushCommand(params, bridge.url, token_file, version, start, wait, force, hold))


def test_an_accepted_push_exits_0_and_with_wait_reports_it_applied(bridge, token_file, capsys):
    assert push(bridge, token_file, start=True, wait=10.0) == EXIT_OK
    out = capsys.readouterr().out
    assert "cli-1 accepted" in out and "cli-1 applied" in out
    assert json.loads(out.strip().splitlines()[-1]) == {"version": "cli-1", "accepted": True}
    assert bridge.engine.applied_version == "cli-1"


def test_a_push_while_walking_is_waited_for_until_applied(bridge, token_file, capsys):
    # The second push lands on a walking robot: applied at a cycle boundary plus the ramp,
    # and the command's event log (kept from connect on) sees the acknowledgement.
    assert push(bridge, token_file, version="first", start=True, wait=10.0) == EXIT_OK
    assert push(bridge, token_file, params="march_in_place", version="second", wait=10.0) == EXIT_OK
    assert bridge.engine.applied_version == "second"


def test_a_refused_set_exits_1_and_prints_the_reasons(bridge, token_file, capsys):
    assert push(bridge, token_file, params="han_figs_4_9_to_4_11", version="bad-1") == EXIT_REFUSED
    err = capsys.readouterr().err
    assert "bad-1 REFUSED" in err
    assert err.count("  - ") >= 1  # one line a reason
    assert bridge.engine.staged is None


def test_bad_input_exits_2_naming_what(bridge, token_file, tmp_path, capsys):
    assert push(bridge, token_file, params=str(tmp_path / "missing.yaml")) == EXIT_BAD_INPUT
    assert "bad input" in capsys.readouterr().err
    assert push(bridge, str(tmp_path / "no-token")) == EXIT_BAD_INPUT
    assert push(bridge, token_file, wait=float("nan")) == EXIT_BAD_INPUT
    assert "wait" in capsys.readouterr().err
    assert push(bridge, token_file, hold=-1.0) == EXIT_BAD_INPUT
    assert "hold" in capsys.readouterr().err


def test_a_file_with_a_huge_integer_exits_2_naming_the_field(bridge, token_file, tmp_path, capsys):
    """It raised ValueError (Python's 4300-digit limit) with a traceback and exit 1."""
    path = tmp_path / "big.json"
    path.write_text('{"frequency": ' + "9" * 4301 + "}")
    assert push(bridge, token_file, params=str(path)) == EXIT_BAD_INPUT
    assert capsys.readouterr().err.strip() == "gaitdeck push: bad input: frequency: an integer of 4301 digits (at most 30)"


def test_a_wrong_token_exits_2_and_no_bridge_exits_3(bridge, tmp_path, capsys):
    wrong = tmp_path / "wrong"
    wrong.write_text("W" * 43 + "\n")
    wrong.chmod(0o600)
    assert push(bridge, str(wrong)) == EXIT_BAD_INPUT
    assert "wrong token" in capsys.readouterr().err
    assert run_push(PushCommand("forward_walk", "ws://127.0.0.1:9", str(wrong), "v")) == EXIT_LINK
    assert "cannot connect" in capsys.readouterr().err


def test_a_held_lease_refuses_unless_forced(bridge, token_file, capsys):
    with BridgeClient(bridge.url, TOKEN, name="other operator") as other:
        other.acquire_lease()
        assert push(bridge, token_file) == EXIT_REFUSED
        assert "lease" in capsys.readouterr().err
        assert push(bridge, token_file, force=True) == EXIT_OK


def test_hold_keeps_the_robot_walking_then_stops_it_at_the_cycle_end(bridge, token_file, capsys):
    seen = []
    with BridgeClient(bridge.url, TOKEN, name="observer") as observer:
        observer.add_listener(lambda m: seen.append(m) if m.get("type") == "event" else None)
        t0 = time.monotonic()
        assert push(bridge, token_file, start=True, hold=2.0) == EXIT_OK
        held = time.monotonic() - t0
    kinds = [m["event"] for m in seen]
    assert "watchdog" not in kinds  # heartbeats all through the hold
    assert "standing" in kinds[kinds.index("stopping"):]  # stopped by the command, not the watchdog
    assert held >= 2.0
    assert bridge.engine.state == "standing"
    assert "stopped, the robot stands" in capsys.readouterr().out


def test_an_estop_during_hold_exits_4(bridge, token_file, capsys):
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("code", push(bridge, token_file, start=True, hold=20.0)))
    t.start()
    wait_until(lambda: bridge.engine.state == "walking", 10.0, "walking")
    with BridgeClient(bridge.url, TOKEN, name="safety officer") as officer:
        officer.estop()
    t.join(10.0)
    assert not t.is_alive(), "the hold did not end on the e-stop"
    assert result["code"] == EXIT_ROBOT
    assert "estop" in capsys.readouterr().err


def test_an_estop_between_the_start_and_the_hold_still_ends_it(bridge, token_file, monkeypatch):
    """The e-stop's event arrives after the start was answered but before the hold began to
    wait: the hold counts from the start (it took its mark at its first wait, missed the event
    and held 20 s, exiting 0 as if the robot had walked)."""
    start = BridgeClient.start

    def start_then_estop(self):
        out = start(self)
        if self.name == "gaitdeck-push":
            mark = self.mark()  # the event may arrive before the wait begins
            with BridgeClient(bridge.url, TOKEN, name="safety officer") as officer:
                officer.estop()
            self.wait_for(lambda m: m.get("event") == "estop", 5.0, since=mark)  # here before the hold
        return out

    monkeypatch.setattr(BridgeClient, "start", start_then_estop)
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("code", push(bridge, token_file, start=True, hold=20.0)))
    t.start()
    t.join(10.0)
    assert not t.is_alive(), "the hold did not end on the e-stop"
    assert result["code"] == EXIT_ROBOT


def test_parse_inject_names_the_field():
    assert parse_inject("drop_reply:5@3") == ("drop_reply", 5, 3.0)
    for bad in ("drop_reply:5", "nosuch:5@3", "drop_reply:x@3", "drop_reply:5@soon"):
        with pytest.raises(InputError) as e:
            parse_inject(bad)
        assert e.value.field == "inject"


def test_a_start_the_robot_refuses_exits_1_and_says_why(profile, token_file, capsys):
    """push --start to a robot that stands down (a stand-down of 20 cycles: the watchdog trips when
    the first push command exits): the set is accepted for the next start, the start is refused,
    and the command says so (it exited 0 before: the start was answered ok and ignored)."""
    b = started_bridge(profile, stand_ramp_cycles=20.0)
    try:
        assert push(b, token_file, version="first", start=True, wait=10.0) == EXIT_OK
        wait_until(lambda: b.engine.stop_request == "watchdog", 5.0, "the watchdog once the command exited")
        capsys.readouterr()
        assert push(b, token_file, version="second", start=True) == EXIT_REFUSED
        out, err = capsys.readouterr()
        assert "second accepted (on start)" in out
        assert "start refused: the robot is stopping" in err and "start again once it stands" in err
        assert b.engine.state == "walking" and b.engine.staged.gait.version == "second"
    finally:
        b.engine.submit("estop")
        wait_until(lambda: b.engine.state == "estop", 2.0, "the e-stop")
        b.stop()
