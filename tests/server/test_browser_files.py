"""The dashboard's Files tab in a real headless Chromium, against the real server: export
as a browser download, upload of that file again (apply and save as), save-as and delete of
saved sets, and the refusals shown in the page in words.

The page sends GUI changes through viser's 50 ms throttle, so the tests pause between
inputs and wait for the server to hold a typed value before clicking; the server is the
source of truth, so the outcomes are read from the session and the store as well as the page.
"""

from __future__ import annotations

import functools
import json

import pytest
import yaml

from gaitdeck.gait.params_io import parse_params_document
from gaitdeck.gait.presets import get_preset
from gaitdeck.server.bench import browser as br

from tests.support.waiting import wait_until

from .test_export import read_mcap

VIEWPORT = (1100, 760)


@pytest.fixture
def page(browser, live_server):
    """A dashboard page that accepts downloads, on the Files tab, the forward walk live."""
    s = live_server.session
    v = s.set_params(get_preset("forward_walk"), "test reset", name="forward_walk")
    live_server.dashboard.wait_drawn(max(v, s.state().version), timeout=10)
    live_server.dashboard.files_panel.message.content = ""  # the tab's message is shared: no stale outcome
    context = browser.new_context(accept_downloads=True, viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
    p = context.new_page()
    p.goto(live_server.url)
    p.wait_for_function(br.JS_READY, timeout=60_000)
    p.get_by_role("tab", name="Files", exact=True).click()
    p.get_by_role("button", name="Export live set", exact=True).wait_for(timeout=10_000)
    yield p
    context.close()


#: waits on the page: a browser round trip per poll
_wait = functools.partial(wait_until, timeout_s=15.0, poll_s=0.03)


def _input(page, label: str):
    """The control of a labelled viser input: ``id=UUID`` for a dropdown; a text input has a
    Mantine id of its own, so it is the input in the label's row."""
    uuid = page.locator("label").filter(has_text=label).first.get_attribute("for")
    by_id = page.locator(f"[id='{uuid}']")
    if by_id.count():
        return by_id
    return page.locator(f"label[for='{uuid}']").locator(
        "xpath=ancestor::div[contains(@class, 'mantine-Flex-root')][1]").locator("input")


def _choose(page, label: str, option: str) -> None:
    """Pick an option of a viser dropdown (a Mantine select) as a user does."""
    _input(page, label).click()
    page.get_by_role("option", name=option, exact=True).click()
    br.pause()


def _type_name(page, srv, name: str) -> None:
    box = _input(page, "set name")
    box.fill(name)
    _wait(lambda: srv.dashboard.files_panel.name.value == name, what=f"the server to hold the name {name!r}")
    br.pause()


def _click(page, name: str) -> None:
    br.pause()
    page.get_by_role("button", name=name, exact=True).click()


def _message(page, contains: str) -> str:
    """The Files tab's message once it contains ``contains`` (the outcome of the last action)."""
    page.wait_for_function("(t) => { const e = document.querySelector('.gd-files-message');"
                           " return e && e.innerText.includes(t); }", arg=contains, timeout=15_000)
    return page.locator(".gd-files-message").inner_text()


def _export(page, srv, fmt: str):
    _choose(page, "file format", fmt)
    _wait(lambda: srv.dashboard.files_panel.format.value == fmt, what=f"format {fmt}")
    with page.expect_download(timeout=20_000) as info:
        _click(page, "Export live set")
    download = info.value
    with open(download.path(), "rb") as f:
        return download.suggested_filename, f.read()


def _upload(page, filename: str, content: bytes, mime: str = "application/yaml", which: int = 0) -> None:
    """Upload through the tab's ``which``-th upload button (0: a parameter file, 1: a robot's URDF)."""
    br.pause()
    page.locator("input[type=file][id^=file_upload_]").nth(which).set_input_files(
        files=[{"name": filename, "mimeType": mime, "buffer": content}])


def _edited(srv, amplitude_m: float = 0.031):
    """Make the live set a set of its own (not a preset): one amplitude changed, as a slider does."""
    def change(doc):
        doc["x"]["terms"][0]["amplitude"] = amplitude_m
        return doc
    v = srv.session.update("test edit", change)
    srv.session.wait_for(v)
    srv.dashboard.wait_drawn(v, timeout=10)
    return srv.session.state()


@pytest.mark.parametrize("fmt", ["yaml", "json"])
def test_export_downloads_the_live_set_named_for_it_and_its_version(page, live_server, fmt):
    state = _edited(live_server)
    filename, content = _export(page, live_server, fmt)
    assert filename == f"forward_walk-v{state.version}.{fmt}"
    doc = yaml.safe_load(content) if fmt == "yaml" else json.loads(content)
    assert doc["name"] == "forward_walk"
    assert parse_params_document(doc) == state.params == live_server.session.params
    _message(page, f"exported {filename}")
    assert filename in page.locator(".gd-files-filename").inner_text()


def test_export_as_mcap_downloads_the_analysed_cycle(page, live_server):
    state = _edited(live_server, 0.027)
    filename, content = _export(page, live_server, "mcap")
    assert filename == f"forward_walk-v{state.version}.mcap"
    messages, _, _, _ = read_mcap(content)
    (_, _, params), = messages["/gaitdeck/params"]
    assert parse_params_document(params) == state.params
    assert len(messages["/gaitdeck/joints"]) == len(state.result.time_s)


@pytest.mark.parametrize("fmt", ["yaml", "json"])
def test_a_downloaded_file_uploaded_and_applied_is_the_same_set(page, live_server, fmt):
    exported = _edited(live_server, 0.033)
    filename, content = _export(page, live_server, fmt)
    v = live_server.session.set_params(get_preset("turn_left"), "test: another set", name="turn_left")
    live_server.session.wait_for(v)
    _upload(page, filename, content, "application/json" if fmt == "json" else "application/yaml")
    _message(page, f"read {filename}")
    assert "a valid set named forward_walk" in page.locator(".gd-files-imported").inner_text()
    _click(page, "Apply imported set")
    _message(page, f"applied {filename}")
    state = live_server.session.state()
    assert state.params == exported.params  # exactly: every float back as it went out
    assert state.name == "forward_walk"
    # and the page says the new version's file name
    page.wait_for_function("(t) => document.querySelector('.gd-files-filename').innerText === t",
                           arg=f"forward_walk-v{state.version}.{fmt}", timeout=10_000)


def test_save_imported_set_as_a_name_then_delete_it(page, live_server):
    store = live_server.ctx.store
    content = get_preset("march_in_place").model_dump_json().encode()
    _upload(page, "march.json", content, "application/json")
    _message(page, "read march.json")
    _wait(lambda: live_server.dashboard.files_panel.name.value == "march", what="the name field to show the file's name")
    _type_name(page, live_server, "my_march")
    _click(page, "Save imported set as name")
    _message(page, "saved my_march (from march.json)")
    assert store.params("my_march") == get_preset("march_in_place")
    assert live_server.session.params == get_preset("forward_walk")  # saving did not apply it
    _choose(page, "saved set", "my_march")
    _click(page, "Delete saved set")
    _message(page, "deleted the saved set my_march")
    assert "my_march" not in store.names()


def test_save_the_live_set_as_a_name_then_delete_it(page, live_server):
    state = _edited(live_server, 0.029)
    store = live_server.ctx.store
    _type_name(page, live_server, "tuned_walk")
    _click(page, "Save live set as name")
    _message(page, "saved the live set as tuned_walk")
    assert store.params("tuned_walk") == state.params
    # the live set bears its new name: the next export is named for it
    _wait(lambda: live_server.session.name == "tuned_walk", what="the live set to be named tuned_walk")
    filename, content = _export(page, live_server, "yaml")
    assert filename == f"tuned_walk-v{live_server.session.state().version}.yaml"
    # the preset picker of the Gait tab offers it too (the same store)
    _wait(lambda: "saved: tuned_walk" in live_server.dashboard.session_controls.preset.options, what="the preset picker")
    _choose(page, "saved set", "tuned_walk")
    _click(page, "Delete saved set")
    _message(page, "deleted the saved set tuned_walk")
    assert "tuned_walk" not in store.names()
    _wait(lambda: "saved: tuned_walk" not in live_server.dashboard.session_controls.preset.options,
          what="the preset picker to drop it")


def test_refusals_are_shown_in_the_page_with_the_field_and_the_reason(page, live_server):
    store = live_server.ctx.store
    before = store.names()
    _type_name(page, live_server, "forward_walk")
    _click(page, "Save live set as name")
    text = _message(page, "built-in preset and read-only")
    assert "Save refused" in text and "name" in text

    _type_name(page, live_server, "../escape")
    _click(page, "Save live set as name")
    text = _message(page, "invalid preset name")
    assert "Save refused" in text and "'../escape'" in text
    assert store.names() == before

    bad = get_preset("forward_walk").model_dump(mode="json")
    bad["frequency"] = 9.0
    _upload(page, "too_fast.yaml", yaml.safe_dump(bad).encode())
    text = _message(page, "Import of too_fast.yaml refused")
    assert "frequency" in text and "less than or equal to 2" in text
    assert page.get_by_role("button", name="Apply imported set", exact=True).is_disabled()

    _upload(page, "notes.yaml", b"just: [some, notes")
    text = _message(page, "Import of notes.yaml refused")
    assert "not valid YAML" in text
    assert live_server.session.params == get_preset("forward_walk")  # nothing was applied


def test_a_robot_urdf_uploaded_gives_its_profile_to_download(page, live_server):
    """Another robot from its URDF in the page: what was found shown, the profile downloaded
    loads; a bad file is refused in words naming the joint, and nothing is offered."""
    from gaitdeck.kinematics.profile import profile_from_dict

    from ..kinematics.urdf_robots import Variant, humanoid_urdf

    panel = live_server.dashboard.files_panel
    _upload(page, "bot.urdf", humanoid_urdf(Variant(seed=2, arms_and_head=True)).encode(), "application/xml", which=1)
    _message(page, "read bot.urdf: a profile for testbot")
    report = page.locator(".gd-robot-import").inner_text()
    assert "right leg: hip_yaw r_hip_yaw" in report and "kinematics closed_form" in report
    assert "gaitdeck serve --profile bot.yaml" in report
    with page.expect_download(timeout=20_000) as info:
        _click(page, "Download robot profile")
    download = info.value
    with open(download.path(), "rb") as f:
        profile = profile_from_dict(yaml.safe_load(f.read()))
    assert download.suggested_filename == "bot.yaml" and profile.name == "testbot"
    assert live_server.ctx.profile.name == "CHARLI-2"  # the page stays on its robot
    _upload(page, "bad.urdf", humanoid_urdf(Variant(continuous=("knee",))).encode(), "application/xml", which=1)
    text = _message(page, "refused")
    assert "joint r_knee.limit" in text and "lower and upper" in text
    _wait(lambda: panel.robot_download.disabled, what="the download to be withdrawn")
