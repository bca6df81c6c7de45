"""The physics verdict in the page (real server with its physics worker, real Chromium): it
appears under the analytic verdict, follows a slider change, says where the two verdicts
disagree, and draws the measured COP and COM paths."""

from __future__ import annotations

import functools

import httpx
import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.server.bench import browser as br
from tests.support.waiting import wait_until

from .conftest import LiveServer

_wait = functools.partial(wait_until, timeout_s=30.0, poll_s=0.05)
JS_COP_VERTS = ("() => { const n = window.__viserSceneTree.getState()['/gaitdeck/physics/cop'];"
                " return n ? n.message.props.vertices.length : -1; }")


@pytest.fixture(scope="module")
def physics_server(tmp_path_factory):
    with LiveServer(tmp_path_factory.mktemp("gaitdeck-physics"), physics=True) as srv:
        yield srv


def _physics_attr(page) -> str | None:
    loc = page.locator(".gd-physics")
    return loc.first.get_attribute("data-physics") if loc.count() else None


def test_the_physics_verdict_follows_a_slider_change(browser, physics_server):
    srv = physics_server
    s = srv.session
    v = s.set_params(get_preset("march_in_place"), "test reset")
    s.wait_for(v)
    srv.ctx.physics.wait_for(v)
    page = br.open_dashboard(browser, srv.url, viewport=(1100, 680))
    try:
        _wait(lambda: _physics_attr(page) in ("walks_robustly", "marginal", "falls"), what="the physics verdict")
        assert page.locator(".gd-physics").first.inner_text().startswith("physics: ")
        page.get_by_role("tab", name="Status").first.click()
        _wait(lambda: "Bridge gate (physics policy)" in page.locator(".gd-physics-panel").first.inner_text(),
              what="the physics section of the status panel")
        _wait(lambda: page.evaluate(JS_COP_VERTS) > 0, what="the measured COP path")
        before = srv.ctx.physics.state().version
        slider = br.Slider(page, "stance width [m]")
        for _ in range(3):
            slider.press("ArrowRight")
            br.pause()
        _wait(lambda: httpx.get(f"{srv.base_url}/api/params", headers=srv.auth).json()["version"] > before,
              what="the change to reach the session")
        version = httpx.get(f"{srv.base_url}/api/params", headers=srv.auth).json()["version"]
        state = srv.ctx.physics.wait_for(version, timeout=60)
        assert state.version == version and state.status == "done"
        value = state.report["verdict"]["value"]
        _wait(lambda: _physics_attr(page) == value, what=f"the page to show version {version}'s verdict {value}",
              explain=lambda: f"the page shows {_physics_attr(page)}")
        text = page.locator(".gd-physics-panel").first.inner_text()
        assert f"version {version}" in text and "disturbances" in text
        if state.report["agree"] == "disagree":
            assert "verdicts disagree" in text
    finally:
        page.close()
