"""The robot panel in a real headless Chromium, against the real server with the built-in
simulated robot (the MuJoCo bridge in its child process, as ``gaitdeck serve --robot builtin``
starts it), and the panel's HTML builders: what the bridge says (reasons, versions, fault
messages) is shown as text, never as markup.

The browser test walks the panel as an operator does: the left "Robot" tab, the status
(connected, standing), the pre-flight (ZMP margin), push, start, e-stop, reset; each step is
checked in the page and under ``/api/robot``. Every wait is bounded and says what it waited
for.
"""

from __future__ import annotations

import time

import httpx
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.presets import get_preset
from gaitdeck.server.bench import browser as br
from gaitdeck.server.dashboard import robot_html as rh
from gaitdeck.server.dashboard import robot_panel as rp
from tests.support.waiting import wait_until

from .conftest import served_with_robot


VIEWPORT = (1400, 860)
INJECTION = '<img src=x onerror="window.__gdInjected=1">'
LEGS_NODE = "/gaitdeck/robot_measured/legs"


# --- the HTML builders ------------------------------------------------------------------------------
def _connected(**bridge) -> dict:
    return {"connected": True, "builtin": False, "backend": "physics", "url": "ws://robot:8765", "rtt_ms": 1.5,
            "bridge": {"state": "standing", "applied_version": "v1", "staged_version": None, "operator": None,
                       "clients": 1, "faults": [], **bridge}, "loop": {}}


def test_bridge_text_is_escaped_in_every_panel(profile):
    st = _connected(state="fault", reason=INJECTION, applied_version="<b>v2</b>", operator="<i>op</i>",
                    faults=[{"code": "<u>hw</u>", "message": INJECTION}],
                    ramp={"kind": "<s>apply</s>", "progress": 0.5})
    st["url"] = 'ws://x"><script>alert(1)</script>'
    out = rh.status_html(st)
    assert "<img" not in out and "<script" not in out and "<b>v2" not in out and "<i>op" not in out
    assert "&lt;img src=x onerror=&quot;window.__gdInjected=1&quot;&gt;" in out
    assert "&lt;b&gt;v2&lt;/b&gt;" in out and "&lt;u&gt;hw&lt;/u&gt;" in out
    assert "ramp &lt;s&gt;apply&lt;/s&gt; 50 %" in out
    assert 'data-state="fault"' in out
    # a state that is itself markup cannot break out of its attribute
    odd = rh.status_html(_connected(state='"><img src=x>'))
    assert 'data-state="&quot;&gt;&lt;img src=x&gt;">' in odd and "<img" not in odd
    assert "&lt;img" in rh.status_html({"connected": False, "error": f"link lost: {INJECTION}"})
    for html_ in (rh.message_html(f"the bridge refused {INJECTION}", [INJECTION, "ok reason"]),
                  rh.verdict_html({"type": "refused", "version": "<b>v</b>", "reasons": [INJECTION]}),
                  rh.verdict_html({"type": "accepted", "version": "v3", "applies": INJECTION})):
        assert "<img" not in html_ and "<b>v</b>" not in html_ and "&lt;img" in html_, html_
    # the pre-flight shows the last verdict with its (escaped) reasons
    state = type("S", (), {"result": analyze(get_preset("forward_walk"), profile), "error": None,
                           "params": get_preset("forward_walk")})()
    pre = rh.preflight_html(state, None, {"applied_version": "<b>x</b>"},
                            {"type": "refused", "version": "v4", "reasons": [INJECTION]})
    assert "<img" not in pre and "<b>x</b>" not in pre and "&lt;img" in pre and "refused" in pre
    assert "13.8 mm" in pre and "**" not in pre


def test_malformed_numbers_from_a_bridge_do_not_break_the_status():
    st = _connected(ramp={"kind": "apply", "progress": "half"}, rate_hz=None)
    st["rtt_ms"], st["loop"] = float("nan"), {"ticks": 3, "late_p99_ms": "x"}
    out = rh.status_html(st)
    assert "ramp apply ? %" in out and "link ? ms" in out and "late p99 ? ms" in out


def test_energy_comparison_is_an_html_table(profile):
    r = analyze(get_preset("forward_walk"), profile)
    assert rh.energy_comparison_html(None, None) == ""
    empty = rh.energy_comparison_html(r, None)
    assert empty.count("<tr>") == 1 + 6 + 1 and empty.count("—") == 2 * 7 and "|" not in empty
    measured = {"rows": [{"joint": j, "current_a": 0.5, "energy_j": 66.6} for j in ("knee", "hip_yaw")],
                "total_current_a": 1.0, "total_energy_j": 133.2}
    out = rh.energy_comparison_html(r, measured)
    assert "0.500" in out and "66.6" in out and "<b>133.2</b>" in out and out.count("—") == 2 * 4


def _state(profile, name="forward_walk"):
    params = get_preset(name)
    return type("S", (), {"result": analyze(params, profile), "error": None, "params": params})()


def _margin_note(pre: str) -> str:
    """The text right after the margin's number, in its list item."""
    item = pre[pre.index('class="gd-zmp-margin"'):]
    return item[item.index("</span>") + len("</span>"):item.index("</li>")]


def test_the_preflight_shows_the_bridges_minimum_margin(profile):
    """The bridge takes --min-margin; the panel said "the bridge needs ≥ 5 mm" whatever it was."""
    state = _state(profile)  # forward_walk: 13.8 mm
    pre = rh.preflight_html(state, None, {"applied_version": "v1", "safety": {"min_zmp_margin_m": 0.008}})
    assert _margin_note(pre) == " (the bridge needs ≥ 8 mm)" and 'data-ok="true"' in pre
    pre = rh.preflight_html(state, None, {"safety": {"min_zmp_margin_m": 0.0125}})
    assert "the bridge needs ≥ 12.5 mm" in pre


def test_a_margin_below_the_bridges_minimum_is_a_refusal(profile):
    state = _state(profile)  # 13.8 mm, ok for the session's 5 mm: not for a bridge that needs 20
    assert state.result.summary.ok
    pre = rh.preflight_html(state, None, {"safety": {"min_zmp_margin_m": 0.02}})
    assert "the bridge needs ≥ 20 mm" in pre and "below the bridge's minimum" in pre
    assert 'data-ok="false"' in pre and "the bridge will refuse it" in pre


@pytest.mark.parametrize("bridge", [None, {}, {"safety": None}, {"safety": "5 mm"}, {"safety": {}},
                                    {"safety": {"min_zmp_margin_m": "0.005"}}, {"safety": {"min_zmp_margin_m": True}},
                                    {"safety": {"min_zmp_margin_m": float("nan")}},
                                    {"safety": {"min_zmp_margin_m": INJECTION}}])
def test_without_a_usable_minimum_from_the_bridge_no_number_is_shown(profile, bridge):
    """Not connected, an older bridge that does not send it, or a value that is not a number."""
    pre = rh.preflight_html(_state(profile), None, bridge)
    assert _margin_note(pre) == " (needs at least the bridge's minimum)", pre
    assert "<img" not in pre and 'data-ok="true"' in pre


def test_a_push_without_a_verdict_is_not_shown_as_refused(profile):
    """The link went during the push (RobotLink's verdict "unknown"): the set may be staged on
    the bridge, so "refused" would tell the operator the wrong thing."""
    unknown = {"type": "unknown", "accepted": None, "version": "<b>v9</b>",
               "reasons": [f"no verdict on v9 ({INJECTION})"]}
    pre = rh.preflight_html(_state(profile), None, {"applied_version": "v1"}, unknown)
    assert "refused" not in pre and "no verdict" in pre and "may be staged" in pre
    assert "&lt;b&gt;v9&lt;/b&gt;" in pre and "<img" not in pre
    out = rh.verdict_html(unknown)
    assert 'data-verdict="unknown"' in out and "refused" not in out and "may be staged" in out
    assert "&lt;img" in out and "<img" not in out and "<b>v9" not in out


# --- the panel in the browser -----------------------------------------------------------------------
def _robot(srv) -> dict:
    r = httpx.get(f"{srv.base_url}/api/robot", headers=srv.auth, timeout=10)
    assert r.status_code == 200, r.text
    return r.json()


def _wait_api(srv, predicate, what: str, timeout: float = 20.0) -> dict:
    last = {}

    def robot():
        last["doc"] = doc = _robot(srv)
        return doc if predicate(doc) else None

    def explain():
        doc = last["doc"]
        b = doc.get("bridge") or {}
        return (f"the bridge says state {b.get('state')!r} ({b.get('reason')!r}), applied {b.get('applied_version')!r}, "
                f"staged {b.get('staged_version')!r}, link error {doc.get('error')!r}")

    return wait_until(robot, timeout, what, poll_s=0.1, explain=explain)


def _wait_panel(page, selector: str, what: str, timeout: float = 20.0):
    try:
        page.wait_for_selector(selector, timeout=timeout * 1000)
    except Exception as e:  # playwright's TimeoutError: say what the panel showed instead
        shown = page.evaluate("() => [...document.querySelectorAll('.gd-robot-status, .gd-preflight, "
                              ".gd-robot-verdict, .gd-robot-message')].map(e => e.innerText).join(' | ')")
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what} ({selector}); the panel shows: "
                             f"{shown!r}") from e
    return page.locator(selector).first


def _tab(page, panel_tab: str, name: str):
    """A tab by name in the tab group that also holds ``panel_tab`` (the left and the right
    panel both have a "Robot" tab)."""
    group = page.get_by_role("tablist").filter(has=page.get_by_role("tab", name=panel_tab, exact=True))
    return group.get_by_role("tab", name=name, exact=True)


def _click(page, name: str) -> None:
    br.pause()
    page.get_by_role("button", name=name, exact=True).click()


def test_push_start_estop_reset_from_the_robot_panel(robot_server, browser):
    srv = robot_server
    page = br.open_dashboard(browser, srv.url, viewport=VIEWPORT)
    try:
        page.evaluate("() => { window.__gdInjected = 0; }")
        _tab(page, "Gait", "Robot").click()
        _wait_panel(page, ".gd-robot-status[data-connected=true][data-state=standing]", "connected and standing")
        assert "built-in physics" in page.locator(".gd-robot-status").inner_text()
        margin = srv.session.state().result.summary.min_zmp_margin_m * 1000
        zmp = _wait_panel(page, ".gd-preflight .gd-zmp-margin", "the pre-flight's ZMP margin")
        assert zmp.inner_text() == f"{margin:.1f} mm"
        # the minimum is the bridge's own (its status' safety), not a number written in the panel
        minimum = _robot(srv)["bridge"]["safety"]["min_zmp_margin_m"] * 1000  # the child bridge's own setting
        assert f"the bridge needs ≥ {minimum:.3g} mm" in page.locator(".gd-preflight").inner_text()

        # push: accepted in the panel, staged on the bridge under the version the panel names
        _click(page, "Push this set to the robot")
        verdict = _wait_panel(page, ".gd-robot-verdict[data-verdict=accepted]", "the push accepted")
        version = verdict.locator("code").inner_text()
        assert version.startswith("v") and "applies on start" in verdict.inner_text()
        doc = _robot(srv)
        assert version in (doc["bridge"]["staged_version"], doc["bridge"]["applied_version"]), doc["bridge"]
        assert doc["last_verdict"]["type"] == "accepted" and doc["last_verdict"]["version"] == version
        _wait_panel(page, f".gd-robot-status code:text-is('{version}')", "the staged version in the status")
        _wait_panel(page, ".gd-preflight:has-text('accepted')", "the verdict in the pre-flight")

        # start: walking on the bridge and in the panel; the measured legs appear and move in the scene
        visible = f"() => {{ const n = window.__viserSceneTree.getState()[{LEGS_NODE!r}]; return !!n && n.visibility !== false; }}"
        assert not page.evaluate(visible)  # standing: no measured legs hung on the walking animation
        _click(page, "Start")
        _wait_api(srv, lambda d: d["bridge"]["state"] == "walking", "state walking")
        _wait_panel(page, ".gd-robot-status[data-state=walking]", "walking in the panel")
        page.wait_for_function(visible, timeout=20000)
        legs = br.signature(page, LEGS_NODE)
        assert br.wait_signature_change(page, LEGS_NODE, legs, timeout_s=20) != legs
        moved = br.signature(page, LEGS_NODE)
        assert br.wait_signature_change(page, LEGS_NODE, moved, timeout_s=20) != moved  # and keeps updating
        assert page.locator(".gd-robot-message").count() == 0  # no error from the clicks

        # e-stop: held in estop, the panel says so; reset: standing again
        _click(page, "E-STOP")
        _wait_api(srv, lambda d: d["bridge"]["state"] == "estop", "state estop")
        _wait_panel(page, ".gd-robot-status[data-state=estop]", "estop in the panel")
        assert "estop" in page.locator(".gd-robot-status .gd-robot-state").inner_text()
        page.wait_for_function(f"() => !({visible})()", timeout=10000)  # the overlay goes with the gait
        _click(page, "Reset (after e-stop, fault or fall)")
        _wait_api(srv, lambda d: d["bridge"]["state"] == "standing", "state standing after the reset")
        _wait_panel(page, ".gd-robot-status[data-state=standing]", "standing in the panel")
        assert page.evaluate("() => window.__gdInjected") == 0
    finally:
        page.close()


def test_a_refusal_with_markup_in_its_reason_is_shown_as_text(robot_server, browser, monkeypatch):
    """A bridge that refuses a push with markup in its reason (as a remote bridge could):
    the click goes through the panel's real path (button, link error, message), and the page
    shows the reason literally and runs nothing."""
    from gaitdeck.server.robot_link import RobotLinkError

    srv = robot_server

    def refuse(params, version=None):
        raise RobotLinkError("refused", f"the bridge refused {INJECTION}", [INJECTION, "ZMP margin 1.0 mm < 5 mm"])

    monkeypatch.setattr(srv.ctx.robot, "push", refuse)
    page = br.open_dashboard(browser, srv.url, viewport=VIEWPORT)
    try:
        page.evaluate("() => { window.__gdInjected = 0; }")
        _tab(page, "Gait", "Robot").click()
        _wait_panel(page, ".gd-robot-status[data-connected=true]", "connected")
        _click(page, "Push this set to the robot")
        msg = _wait_panel(page, ".gd-robot-message", "the refusal")
        text = msg.inner_text()
        assert text.count(INJECTION) == 2 and "ZMP margin 1.0 mm" in text, text
        assert page.locator(".gd-robot-message img").count() == 0
        time.sleep(0.3)  # an onerror would have fired by now
        assert page.evaluate("() => window.__gdInjected") == 0
        assert _robot(srv)["bridge"]["state"] == "standing"  # nothing reached the robot
    finally:
        page.close()


# --- the plots ----------------------------------------------------------------------------------------
def _servo_sim_samples(profile, ticks: int = 120) -> list[dict]:
    """Telemetry of the emulated Dynamixel bus (the real bus backend on a pty) as it reaches the
    dashboard: through the protocol's JSON, so a joint not read on a tick is null."""
    import json

    from gaitdeck.hardware import protocol as P
    from gaitdeck.hardware.backends.servo_sim import ServoSimBackend
    from gaitdeck.hardware.engine import Engine, StagedSet

    # reads limited by the bus budget (wire time) only, not by the host's speed: the rotation of an
    # idle host, the same on a loaded one (there the step time limit leaves fewer reads a tick)
    backend = ServoSimBackend(profile, manual_clock=True, step_time_limit_s=None)
    engine = Engine(backend, profile, StagedSet.of(get_preset("forward_walk"), "v1"))
    try:
        engine.open()
        for _ in range(ticks):
            engine.tick()
    finally:
        backend.close()
    return json.loads(P.dumps({"samples": list(engine.telemetry)}))["samples"]


def _lone_points(y) -> int:
    """Finite values with no finite neighbour: what uPlot draws as a dot, not a line."""
    import numpy as np

    ok = np.isfinite(np.asarray(y, dtype=float))
    left, right = np.r_[False, ok[:-1]], np.r_[ok[1:], False]
    return int(np.sum(ok & ~left & ~right))


def test_the_plots_of_a_bus_backend_are_lines_not_dots(profile):
    """A bus backend reads the joints in rotation (each every 4-5 ticks here): the current plot of
    an external servo-sim bridge was a row of lone dots, as was the measured angle."""
    import numpy as np

    samples = _servo_sim_samples(profile)
    raw = np.array([[np.nan if c is None else c for c in s["current_a"][1]] for s in samples], dtype=float)
    # what the plot was given before: each joint's current read alone, on 1 tick in 4 or 5
    assert all(_lone_points(raw[:, j]) > 10 for j in range(6)), [_lone_points(raw[:, j]) for j in range(6)]
    (t, goal, meas), current = rp.plot_data(samples, 1, 3)  # right knee
    assert t[-1] == 0.0 and np.all(np.diff(t) > 0)
    for y in (meas, *current[1:]):
        assert _lone_points(y) == 0
        finite = np.flatnonzero(np.isfinite(y))
        assert np.all(np.isfinite(y[finite[0]:finite[-1] + 1]))  # one line from the first reading to the last
    # every real reading is kept as it was; the points between lie on the line between two readings
    read = np.isfinite(raw[:, 3])
    np.testing.assert_array_equal(current[4][read], raw[read, 3])
    k = np.flatnonzero(read)[:2]
    mid = (k[0] + k[1]) // 2
    ts = np.array([s["t"] for s in samples])
    expected = raw[k[0], 3] + (raw[k[1], 3] - raw[k[0], 3]) * (ts[mid] - ts[k[0]]) / (ts[k[1]] - ts[k[0]])
    assert current[4][mid] == pytest.approx(expected, rel=1e-12)


def test_a_long_gap_in_the_readings_stays_a_gap():
    import numpy as np

    t = np.arange(0.0, 2.0, 0.01)
    y = np.where(np.arange(t.size) % 4 == 0, np.sin(t), np.nan)
    y[50:150] = np.nan  # a servo silent for 1 s
    out = rp.through_readings(t, y)
    assert np.all(np.isnan(out[53:148])) and np.isfinite(out[1:47]).all() and np.isfinite(out[153:197]).all()
    assert np.isnan(out[-1]) or np.isfinite(y[-1])  # nothing is drawn past the last reading
    assert np.array_equal(rp.through_readings(t, np.full(t.size, np.nan)), np.full(t.size, np.nan), equal_nan=True)


# --- each refusal and each stand-down in the panel, in words ------------------------------------------
@pytest.fixture(scope="module")
def bridges_for_the_panel(tmp_path_factory):
    """Two ``gaitdeck bridge`` processes: MuJoCo physics, and the emulated servo bus with a servo
    error drill (``--inject error_bit:5@1``: servo 5 reports an overload from 1 s on, until cleared)."""
    from tests.support.processes import BridgeProcess

    servo = BridgeProcess(tmp_path_factory.mktemp("servo-bridge"), "servo-sim", ["--inject", "error_bit:5@1"])
    try:
        physics = BridgeProcess(tmp_path_factory.mktemp("physics-bridge"), "physics")
    except BaseException:
        servo.terminate()
        raise
    yield physics, servo
    for b in (physics, servo):
        assert b.terminate() == 0, "\n".join(b.lines)


@pytest.fixture(scope="module")
def panel_server(bridges_for_the_panel, tmp_path_factory):
    physics, _ = bridges_for_the_panel
    yield from served_with_robot(tmp_path_factory.mktemp("gaitdeck-panel"), physics.url, str(physics.token_file),
                                  "robot bridge at")


def _said(page, kind: str, words: str, cause: str | None = None, timeout: float = 30.0):
    """The panel's "What the robot did" list says ``words`` for an event ``kind``."""
    attr = f"[data-event={kind}]" + (f"[data-cause={cause}]" if cause else "")
    return _wait_panel(page, f".gd-robot-events li{attr}:has-text({words!r})", f"the {kind} event saying {words!r}",
                       timeout)


def _message(page, words: str):
    return _wait_panel(page, f".gd-robot-message:has-text({words!r})", f"the refusal saying {words!r}")


def test_each_refusal_and_each_stand_down_shows_in_the_panel_in_words(panel_server, bridges_for_the_panel,
                                                                      browser):
    from gaitdeck.hardware.client import BridgeClient

    srv = panel_server
    physics, servo = bridges_for_the_panel
    page = br.open_dashboard(browser, srv.url, viewport=VIEWPORT)
    try:
        _tab(page, "Gait", "Robot").click()
        _wait_panel(page, ".gd-robot-status[data-connected=true][data-state=standing]", "connected and standing")

        # a start with nothing pushed: refused, in the message and in the list, and a 409 from the API
        _click(page, "Start")
        _message(page, "no parameter set pushed yet")
        _said(page, "refused", "start refused: no parameter set pushed yet")
        r = httpx.post(f"{srv.base_url}/api/robot/start", headers=srv.auth, timeout=10)
        assert r.status_code == 409 and "no parameter set pushed yet" in r.json()["errors"][0]["reason"], r.text

        # during an e-stop: a start and a push are refused until reset
        _click(page, "E-STOP")
        _wait_panel(page, ".gd-robot-status[data-state=estop]", "estop in the panel")
        _said(page, "estop", "e-stop: goals move to the stand pose")
        _click(page, "Start")
        _message(page, "the robot is in estop")
        _click(page, "Push this set to the robot")
        _message(page, "reset first")
        _click(page, "Reset (after e-stop, fault or fall)")
        _said(page, "standing", "reset: standing again", cause="reset")
        _wait_panel(page, ".gd-robot-status[data-state=standing]", "standing after the reset")

        # the lease: taken by another client (the panel says so), then a push is refused for it
        with BridgeClient(physics.url, physics.token, name="other-operator") as other:
            other.acquire_lease(force=True)
            _said(page, "lease_lost", "the operator lease was taken by other-operator#")
            _click(page, "Push this set to the robot")
            _message(page, "held by other-operator#")
        _wait_api(srv, lambda d: d["bridge"]["operator"] is None, "the lease free again")

        # a stop during the start's entry ramp: the set's ramp is interrupted, the robot stands down
        # after the stop (sent right after the start: once stopping, the robot finishes the cycle)
        _click(page, "Push this set to the robot")
        _wait_panel(page, ".gd-robot-verdict[data-verdict=accepted]", "the push accepted")
        _click(page, "Start")
        _click(page, "Stop (finish the cycle, stand)")
        _said(page, "stopping", "stop: finishing the cycle, then standing")
        # in the entry ramp or, when the click lands more than the entry's 2 cycles after the
        # start (under 4 CPU hogs it did), in the apply ramp that follows it: both are the start's
        _said(page, "interrupted", "interrupted during its")
        said = page.locator(".gd-robot-events li[data-event=interrupted]").last.inner_text()
        assert "entry ramp" in said or "apply ramp" in said, said
        _said(page, "standing", "stood down after a stop", cause="stop")
        _wait_panel(page, ".gd-robot-status:has-text('stood down after a stop')", "the stand-down's cause in the status")

        # the watchdog: the operator's heartbeats stop (a client that holds the lease and sends none)
        _click(page, "Start")
        _wait_api(srv, lambda d: any(e.get("event") == "walking" for e in d["events"][-3:]), "walking again")
        silent = BridgeClient(physics.url, physics.token, name="silent-operator", heartbeat_period_s=3600.0).connect()
        try:
            silent.acquire_lease(force=True)
            _said(page, "watchdog", "watchdog (heartbeat lost): no heartbeat for 0.5 s")
            _said(page, "standing", "stood down: heartbeat lost (watchdog)", cause="watchdog")
            _wait_panel(page, ".gd-robot-status:has-text('heartbeat lost (watchdog)')", "the watchdog in the status")
        finally:
            silent.close()
        _wait_api(srv, lambda d: d["bridge"]["operator"] is None, "the silent client gone")

        # a pushed set dropped by an e-stop before it walked: abandoned, and a start says so
        _click(page, "Push this set to the robot")
        _wait_panel(page, ".gd-robot-verdict[data-verdict=accepted]", "a push staged")
        _click(page, "E-STOP")
        _said(page, "abandoned", "abandoned: dropped by the estop: push it again")
        _click(page, "Reset (after e-stop, fault or fall)")
        _wait_panel(page, ".gd-robot-status[data-state=standing]", "standing before the fall")

        # a fall: a large impulse on the simulated torso
        r = httpx.post(f"{srv.base_url}/api/robot/disturb", json={"impulse_n_s": [0.0, 120.0, 0.0]}, headers=srv.auth, timeout=10)
        assert r.status_code == 200, r.text
        _said(page, "fallen", "fell: the robot fell")
        _wait_panel(page, ".gd-robot-status[data-state=fallen]", "fallen in the status")
        _click(page, "Reset (after e-stop, fault or fall)")
        _wait_panel(page, ".gd-robot-status[data-state=standing]", "stood up again")

        # a fault: the servo-sim bridge whose servo 5 reports an overload; a reset meets it again
        r = httpx.post(f"{srv.base_url}/api/robot/connect", json={"url": servo.url, "token": servo.token}, headers=srv.auth, timeout=30)
        assert r.status_code == 200, r.text
        _wait_panel(page, ".gd-robot-status[data-state=fault]", "the servo fault in the status")
        _click(page, "Reset (after e-stop, fault or fall)")
        _said(page, "fault", "fault: servo_error")
        assert "servo_error" in page.locator(".gd-robot-status").inner_text()
    finally:
        page.close()


def _no_double_support_state(profile):
    from tests.support.gaits import WALKS
    from gaitdeck.gait.params import GaitParams

    params = GaitParams.model_validate(WALKS)
    return type("S", (), {"result": analyze(params, profile), "error": None, "params": params})()


def test_under_the_physics_gate_an_excusable_analytic_error_is_left_to_physics(profile):
    state = _no_double_support_state(profile)  # no double support: the ZMP at the exchange, a torque peak
    assert not state.result.summary.ok
    physics_bridge = {"safety": {"min_zmp_margin_m": 0.005, "gate": "physics"}}
    pre = rh.preflight_html(state, None, {"safety": {"min_zmp_margin_m": 0.005, "gate": "analytic"}})
    assert "the bridge will refuse it" in pre and 'data-ok="false"' in pre
    pre = rh.preflight_html(state, None, physics_bridge)
    assert "the bridge's physics gate decides" in pre and 'data-ok="false"' in pre
    pre = rh.preflight_html(state, None, physics_bridge, None, {"gate": {"accepted": True}})
    assert "accepted by the physics gate" in pre and 'data-ok="true"' in pre
    pre = rh.preflight_html(state, None, physics_bridge, None, {"gate": {"accepted": False}})
    assert "physics gate will refuse it" in pre and 'data-ok="false"' in pre
    # an error physics cannot excuse refuses under either gate
    han = _state(profile, "han_figs_4_9_to_4_11")  # the legs fight in double support
    pre = rh.preflight_html(han, None, physics_bridge, None, {"gate": {"accepted": True}})
    assert "the bridge will refuse it" in pre


def test_an_accepted_push_shows_the_gates_warnings():
    out = rh.verdict_html({"type": "accepted", "version": "v1", "applies": "on start",
                           "warnings": [f"the analysis finds ZMP {INJECTION}; accepted: it walks robustly in physics"]})
    assert 'data-verdict="accepted"' in out and "with warnings" in out and "walks robustly" in out
    assert "<img" not in out
