"""The dashboard in a real headless Chromium, against the real server (FastAPI + viser in
one process, uvicorn on a free port, the page through ``/`` and the websocket through the
app's ``/viser`` proxy).

Inputs go through the page as a user makes them: keys on a slider's handle, typing in its
number box, clicking buttons. The page's viser client sends GUI changes through a 50 ms
throttle, so the tests pause between inputs.
"""

from __future__ import annotations

import functools
import io
import time

import httpx
import numpy as np
import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.server.bench import browser as br
from tests.support.waiting import wait_until

VIEWPORT = (1100, 680)


@pytest.fixture
def fresh(live_server):
    """The forward-walk preset, drawn, no comparison."""
    s = live_server.session
    s.set_compare(None)
    v = s.set_params(get_preset("forward_walk"), "test reset")
    v = max(v, s.state().version)
    s.wait_for(v)
    live_server.dashboard.wait_drawn(v, timeout=10)
    return live_server


@pytest.fixture
def open_page(browser, live_server):
    """Open dashboard pages (closed after the test)."""
    opened = []

    def open_():
        page = br.open_dashboard(browser, live_server.url, viewport=VIEWPORT)
        opened.append(page)
        return page

    yield open_
    for page in opened:
        page.close()


def _api(srv):
    return httpx.get(f"{srv.base_url}/api/params", headers=srv.auth, timeout=10).json()


#: waits on the page: a browser round trip per poll
_wait = functools.partial(wait_until, timeout_s=10.0, poll_s=0.03)


def test_page_loads_with_the_robot_and_footprints(fresh, open_page):
    from PIL import Image

    page = open_page()
    # the client connected over the app's one port and got the scene
    assert f"websocket=ws://127.0.0.1:{fresh.port}/viser" in page.url
    _wait(lambda: len(fresh.dashboard.server.get_clients()) >= 1, what="a viser client")
    nodes = page.evaluate("Object.keys(window.__viserSceneTree.getState())")
    for name in ("/gaitdeck/robot/body", "/gaitdeck/robot/right_leg", "/gaitdeck/robot/left_sole",
                 "/gaitdeck/footprints/outline_right", "/gaitdeck/footprints/left", "/gaitdeck/paths/feet_left",
                 "/gaitdeck/paths/zmp_multimass", "/gaitdeck/now/support_polygon"):
        assert name in nodes
    n_verts = page.evaluate("window.__viserSceneTree.getState()['/gaitdeck/robot/body'].message.props.vertices.length")
    assert n_verts == 3 * 8 * 7  # seven boxes: pelvis, torso, head, arms
    n_fp = page.evaluate("window.__viserSceneTree.getState()['/gaitdeck/footprints/right'].message.props.faces.length")
    assert n_fp == 3 * 2 * sum(fp.leg == "right" for fp in fresh.session.state().result.footprints)
    assert page.locator(".gd-verdict").first.inner_text().startswith("✓ stable")
    assert page.title() == "gaitdeck"
    # the picture is not blank: the legs' red and blue are on screen
    time.sleep(0.5)
    img = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    red = np.sum((r - g > 60) & (r - b > 60))  # the right leg and its footprints
    blue = np.sum((b - r > 60) & (b - g > 30))  # the left leg and its footprints
    assert img.std() > 20 and red > 300 and blue > 300, (img.std(), red, blue)


def test_moving_a_slider_changes_the_session_and_redraws(fresh, open_page):
    page = open_page()
    feet = br.signature(page, "/gaitdeck/paths/feet_right")
    outline = br.signature(page, "/gaitdeck/footprints/outline_left")
    server_feet = fresh.dashboard.scene.feet["right"].vertices.copy()
    slider = br.Slider(page, "stance width [m]")
    assert slider.value() == pytest.approx(0.18)
    for _ in range(5):  # five steps of 1 mm, from the keyboard on the slider's handle
        slider.press("ArrowRight")
        br.pause()
    _wait(lambda: _api(fresh)["params"]["stance_width"] == pytest.approx(0.185), what="the API to follow",
          explain=lambda: f"the API has {_api(fresh)['params']['stance_width']}, the page's slider {slider.value()}")
    assert slider.value() == pytest.approx(0.185) and slider.number_text() == "0.185"
    assert br.wait_signature_change(page, "/gaitdeck/paths/feet_right", feet) != feet
    assert br.signature(page, "/gaitdeck/footprints/outline_left") != outline
    fresh.dashboard.wait_drawn(_api(fresh)["version"])
    assert not np.allclose(fresh.dashboard.scene.feet["right"].vertices, server_feet)
    # the number box drives it too
    br.Slider(page, "hip height [m]").type_number(0.61)
    _wait(lambda: _api(fresh)["params"]["hip_height"] == pytest.approx(0.61), what="hip height")


JS_CAMERA = "() => { const c = window.__viserMutable.camera; return [...c.position.toArray(), ...c.quaternion.toArray()]; }"


def test_an_arrow_key_held_on_a_slider_moves_the_slider_not_the_camera(fresh, open_page):
    """viser's camera keys (arrows, W A S D Q E) listen on the document and skip only form
    fields; the page's boot script keeps a slider's keys from them."""
    page = open_page()
    slider = br.Slider(page, "stance width [m]")
    camera = page.evaluate(JS_CAMERA)
    slider.thumb.focus()
    page.keyboard.down("ArrowRight")
    time.sleep(0.4)  # held: the camera would orbit at 50 deg/s
    page.keyboard.up("ArrowRight")
    _wait(lambda: _api(fresh)["params"]["stance_width"] == pytest.approx(0.181), what="the slider's step")
    time.sleep(0.3)
    assert page.evaluate(JS_CAMERA) == pytest.approx(camera, abs=1e-9)
    # the camera keys still work over the 3D view
    page.mouse.click(VIEWPORT[0] // 2, VIEWPORT[1] - 40)
    page.keyboard.down("ArrowRight")
    time.sleep(0.4)
    page.keyboard.up("ArrowRight")
    _wait(lambda: page.evaluate(JS_CAMERA) != pytest.approx(camera, abs=1e-6), what="the camera to orbit")


def test_put_params_moves_the_slider_in_an_open_page(fresh, open_page):
    page = open_page()
    hip = br.Slider(page, "hip height [m]")
    amp = br.Slider(page, "x1 amplitude [m]")
    doc = get_preset("forward_walk").model_dump(mode="json")
    doc["hip_height"] = 0.605
    doc["x"]["terms"][0]["amplitude"] = 0.05
    r = httpx.put(f"{fresh.base_url}/api/params", json=doc, headers=fresh.auth, timeout=10)
    assert r.status_code == 200 and r.json()["error"] is None
    hip.wait_value(0.605, tol=1e-6)
    amp.wait_value(0.05, tol=1e-6)
    assert hip.number_text() == "0.605" and amp.number_text() == "0.05"
    # adding a term over the API adds its sliders to the page
    doc["yaw"]["terms"] = [{"amplitude": 0.02, "multiple": 1, "phase": 0.0}]
    assert httpx.put(f"{fresh.base_url}/api/params", json=doc, headers=fresh.auth, timeout=10).status_code == 200
    br.Slider(page, "yaw1 amplitude [rad]").wait_value(0.02, tol=1e-6)


def test_two_pages_share_one_session(fresh, open_page):
    a = open_page()
    b = open_page()
    feet_b = br.signature(b, "/gaitdeck/paths/feet_left")
    br.Slider(a, "stance width [m]").type_number(0.2)
    br.Slider(b, "stance width [m]").wait_value(0.2, tol=1e-6)
    assert br.wait_signature_change(b, "/gaitdeck/paths/feet_left", feet_b) != feet_b
    assert _api(fresh)["params"]["stance_width"] == pytest.approx(0.2)
    # and back the other way, with a button: undo in page b shows in page a
    br.pause()
    b.get_by_role("button", name="undo").click()
    br.Slider(a, "stance width [m]").wait_value(0.18, tol=1e-6)
    assert _api(fresh)["params"]["stance_width"] == pytest.approx(0.18)


def test_an_invalid_value_shows_the_error_and_keeps_the_last_good_drawing(fresh, open_page):
    page = open_page()
    nodes = ("/gaitdeck/paths/feet_right", "/gaitdeck/robot/body", "/gaitdeck/footprints/outline_left")
    hip = br.Slider(page, "hip height [m]")
    hip.type_number(0.66)  # inside the robot's range standing ...
    _wait(lambda: _api(fresh)["params"]["hip_height"] == pytest.approx(0.66), what="the hip height")
    state = fresh.session.wait_for(fresh.session.state().version)
    assert state.error is None
    fresh.dashboard.wait_drawn(state.version, timeout=10)
    time.sleep(0.5)
    before = {n: br.signature(page, n) for n in nodes}
    br.pause()
    amp = br.Slider(page, "x1 amplitude [m]")
    amp.type_number(0.15)  # ... but this stride takes a foot out of the leg's reach
    page.wait_for_selector(".gd-verdict[data-verdict=error]", timeout=10000)
    state = _api(fresh)
    assert state["params"]["x"]["terms"][0]["amplitude"] == pytest.approx(0.15)
    assert state["error"]["kind"] == "unreachable_pose" and "reach" in state["error"]["message"]
    page.get_by_role("tab", name="Status", exact=True).click()
    page.get_by_text("This set cannot be analysed").wait_for(timeout=5000)
    time.sleep(0.3)
    assert {n: br.signature(page, n) for n in nodes} == before  # the last good drawing stays
    assert amp.value() == pytest.approx(0.15)  # and the slider shows what the server holds
    br.pause()
    amp.type_number(0.05)
    page.wait_for_selector(".gd-verdict:not([data-verdict=error])", timeout=10000)
    assert _api(fresh)["error"] is None


def test_terms_added_and_removed_from_the_page(fresh, open_page):
    page = open_page()
    page.get_by_role("button", name="add yaw term").click()
    br.Slider(page, "yaw1 multiple").wait_value(1)
    assert len(_api(fresh)["params"]["yaw"]["terms"]) == 1
    amp = br.Slider(page, "yaw1 amplitude [rad]")
    br.pause()
    amp.type_number(0.05)
    _wait(lambda: _api(fresh)["params"]["yaw"]["terms"][0]["amplitude"] == pytest.approx(0.05), what="yaw amplitude")
    br.pause()
    page.get_by_role("button", name="remove yaw1").click()
    _wait(lambda: _api(fresh)["params"]["yaw"]["terms"] == [], what="the term removed")
    page.get_by_role("button", name="remove yaw1").wait_for(state="detached", timeout=5000)
