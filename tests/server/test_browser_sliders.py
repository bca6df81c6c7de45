"""The sliders in a real headless Chromium: the robot's range on the hip-height slider, the
reason for a typed value out of range written under its control, and the drag resolution of
the fine sliders (mm of amplitude per pixel of mouse drag), measured with the mouse."""

from __future__ import annotations

import time

import httpx
import pytest

from gaitdeck.server.bench import browser as br

from .test_browser_dashboard import _api, fresh, open_page  # noqa: F401 (fixtures)


def _note_under(page, slider: br.Slider):
    """The line the dashboard writes under a slider (its range or a refusal)."""
    return slider.root.locator("xpath=ancestor::*[.//label][1]/following-sibling::*[1]")


def _fine(page, on: bool) -> None:
    box = page.get_by_label("fine sliders")
    if box.is_checked() != on:
        box.click()
        br.pause(0.3)


def _drag(page, slider: br.Slider, dx_px: float) -> None:
    """Press the mouse on the slider's handle and move it ``dx_px`` to the right in small steps."""
    slider.thumb.scroll_into_view_if_needed()
    b = slider.thumb.bounding_box()
    x, y = b["x"] + b["width"] / 2, b["y"] + b["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, 11):
        page.mouse.move(x + dx_px * k / 10, y)
        time.sleep(0.06)
    page.mouse.up()


def test_the_hip_height_slider_offers_the_robots_reach_and_says_why_a_typed_value_is_refused(fresh, open_page):
    page = open_page()
    bounds = httpx.get(f"{fresh.base_url}/api/bounds", headers=fresh.auth, timeout=10).json()["bounds"]["hip_height"]
    assert bounds["maximum"] < 0.68 and bounds["schema_maximum"] == 1.5
    hip = br.Slider(page, "hip height [m]")
    try:
        _fine(page, False)  # the whole range: the robot's, not the schema's 0.2 - 1.5 m
        page.wait_for_function(
            "sel => document.querySelector(sel)?.getAttribute('aria-valuemax') === '0.679'",
            arg=f"[id='{hip.uuid}'] [role=slider]", timeout=10000)
        assert float(hip.thumb.get_attribute("aria-valuemin")) == pytest.approx(0.532)
        assert page.get_by_text("robot range 0.532 – 0.679 m").is_visible()
        _fine(page, True)  # fine: a window inside that range
        page.wait_for_function("sel => parseFloat(document.querySelector(sel)?.getAttribute('aria-valuemax')) < 0.679",
                               arg=f"[id='{hip.uuid}'] [role=slider]", timeout=10000)
        assert 0.532 <= float(hip.thumb.get_attribute("aria-valuemin")) < 0.59

        hip.type_number(0.7)  # past the slider's end, within the schema
        refused = page.locator(".gd-refused").filter(has_text="hip_height: 0.7 m")
        refused.wait_for(timeout=10000)
        assert refused.is_visible()
        assert "above the robot's 0.679 m: the leg is straight" in refused.inner_text()
        assert _api(fresh)["params"]["hip_height"] == pytest.approx(0.59)
        # the number box clamps on blur; the reason stays in the page
        hip.number.press("Tab")
        br.pause(0.4)
        assert refused.is_visible()

        amp = br.Slider(page, "x1 amplitude [m]")
        amp.type_number(0.2)  # past the schema's x bound
        refused = page.locator(".gd-refused").filter(has_text="x.terms.0.amplitude: 0.2 m exceeds the x bound of 0.15")
        refused.wait_for(timeout=10000)
        assert refused.is_visible() and _api(fresh)["params"]["x"]["terms"][0]["amplitude"] == pytest.approx(0.0555)
    finally:
        _fine(page, True)


def test_a_fine_slider_moves_an_amplitude_a_fraction_of_a_millimetre_per_pixel(fresh, open_page):
    page = open_page()
    amp = br.Slider(page, "x1 amplitude [m]")
    resolution = {}
    try:
        for fine in (False, True):
            _fine(page, fine)
            v0 = _api(fresh)["params"]["x"]["terms"][0]["amplitude"]
            span = float(amp.thumb.get_attribute("aria-valuemax")) - float(amp.thumb.get_attribute("aria-valuemin"))
            _drag(page, amp, 30)
            br.pause(0.4)
            v1 = _api(fresh)["params"]["x"]["terms"][0]["amplitude"]
            resolution[fine] = (v1 - v0) / 30 * 1000  # mm per pixel
            print(f"fine={fine}: span {span * 1000:.1f} mm, 30 px drag moved x1 by {(v1 - v0) * 1000:.1f} mm "
                  f"= {resolution[fine]:.2f} mm/px")
            httpx.post(f"{fresh.base_url}/api/params/reset", json={"preset": "forward_walk"}, headers=fresh.auth, timeout=10)
            br.pause(0.6)
    finally:
        _fine(page, True)
    assert 1.2 < resolution[False] < 2.5  # the whole +/-0.15 m over the track
    assert 0.1 < resolution[True] < 0.45  # a sixth of it
