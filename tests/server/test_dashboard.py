"""The dashboard without a browser: geometry, schema-driven controls, text panels, and the
real Dashboard (viser on port 0) bound to a real session: redraw, write-back, coalescing,
the error path, the page routes and the websocket proxy."""

from __future__ import annotations

import asyncio
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.params import AMPLITUDE_BOUND, GaitParams
from gaitdeck.gait.presets import get_preset
from gaitdeck.kinematics.robot_model import quaternion_wxyz
from gaitdeck.server.dashboard import geometry as geo
from gaitdeck.server.dashboard.param_fields import (get_path, needs_recentre, scalar_specs, set_path, slider_window,
                                                     term_specs)
from gaitdeck.server.dashboard.panels import energy_html, status_html, summary_rows, top_view_svg, verdict_line
from tests.support.waiting import wait_until


@pytest.fixture(scope="module")
def walk(profile):
    return analyze(get_preset("forward_walk"), profile)


# --- geometry -------------------------------------------------------------------------------
def test_quaternions_round_trip(rng):
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    r = geo.wxyz_to_rotation(q)
    q2 = quaternion_wxyz(r)
    assert np.allclose(geo.wxyz_to_rotation(q2), r, atol=1e-12)
    assert np.all(q2[:, 0] >= 0)
    assert np.allclose(np.abs(np.sum(q * q2, axis=1)), 1.0)  # same rotation, up to sign


def test_leg_frames_of_some_samples_are_those_samples_of_the_whole_cycle(walk):
    every = walk.link_frames_in_world()
    np.testing.assert_array_equal(walk.link_frames_in_world(slice(3, 9)), every[:, 3:9])
    np.testing.assert_array_equal(walk.link_frames_in_world([7]), every[:, [7]])


def test_robot_poses_follow_fk(walk, profile):
    poses = geo.robot_poses(walk, profile)
    n = len(walk.time_s)
    k = len(poses.names)
    assert poses.positions.shape == (n, k, 3) and poses.wxyzs.shape == (n, k, 4) and poses.scales.shape == (k, 3)
    frames = walk.link_frames_in_world()
    for li, leg in enumerate(("right", "left")):
        thigh = poses.names.index(f"{leg}_thigh")
        hip, knee = frames[li, :, geo.HIP_FRAME, :3, 3], frames[li, :, geo.KNEE_FRAME, :3, 3]
        assert np.allclose(poses.positions[:, thigh], (hip + knee) / 2, atol=1e-6)  # between the D-H origins
        assert math.isclose(poses.scales[thigh, 2], profile.l3, rel_tol=1e-6)
        # the thigh box's z axis runs from the hip to the knee
        axis = geo.wxyz_to_rotation(poses.wxyzs[:, thigh])[:, :, 2]
        d = (knee - hip) / np.linalg.norm(knee - hip, axis=1, keepdims=True)
        assert np.allclose(axis, d, atol=1e-5)
        # a sole on the ground sits on the ground
        sole = poses.names.index(f"{leg}_sole")
        down = walk.contact[li]
        assert np.allclose(poses.positions[down, sole, 2], geo.SOLE_THICKNESS / 2, atol=2e-3)
    one = geo.robot_poses(walk, profile, [17])
    assert np.allclose(one.positions[0], poses.positions[17]) and np.allclose(one.wxyzs[0], poses.wxyzs[17])
    # the box corners drawn per frame (rotation matrices, no quaternion round trip) are the same boxes
    parts = geo.robot_parts(walk, profile, [17])
    corners = geo.box_vertices(parts)  # (K, 8, 3)
    rot = geo.wxyz_to_rotation(one.wxyzs[0])
    expected = np.einsum("kij,kvj->kvi", rot, geo.CUBE_VERTICES[None] * one.scales[:, None]) + one.positions[0][:, None]
    assert corners.shape == (k, 8, 3) and np.allclose(corners, expected, atol=1e-5)


def test_mesh_buffers(walk):
    seg = geo.path_segments(walk.com)
    assert seg.shape[1:] == (2, 3) and len(seg) <= geo.MAX_PATH_POINTS - 1
    assert np.allclose(seg[0, 0], walk.com[0], atol=1e-6) and np.allclose(seg[-1, 1], walk.com[-1], atol=1e-6)
    verts, faces = geo.ribbon(seg, 0.01)
    assert verts.shape == (4 * len(seg), 3) and faces.shape == (2 * len(seg), 3) and faces.max() < len(verts)
    # the ribbon is as wide as asked, across each segment
    assert np.allclose(np.linalg.norm(verts[1, :2] - verts[0, :2]), 0.01, atol=1e-6)
    # a path as a strip: two vertices per point, as wide as asked, centred on the path
    pts = geo.path_points(walk.com)
    verts, faces = geo.strip(pts, 0.01)
    assert verts.shape == (2 * len(pts), 3) and faces.shape == (2 * (len(pts) - 1), 3) and faces.max() < len(verts)
    assert np.allclose(np.linalg.norm(verts[1::2, :2] - verts[0::2, :2], axis=1), 0.01, atol=1e-6)
    assert np.allclose((verts[0::2] + verts[1::2]) / 2, pts, atol=1e-6)
    two_v, two_f = geo.strip([pts, pts[:10]], 0.01)  # two paths in one mesh
    assert len(two_v) == 2 * (len(pts) + 10) and len(two_f) == 2 * (len(pts) - 1) + 2 * 9 and two_f.max() < len(two_v)
    loop = geo.hull_loop(walk.support_hull[0])
    assert loop.shape == (8, 2, 3) and np.all(np.isfinite(loop))
    assert np.allclose(loop[:, 1], np.roll(loop[:, 0], -1, axis=0))  # closed
    outlines = geo.footprint_outlines(walk, "right")
    assert len(outlines) == 4 * sum(fp.leg == "right" for fp in walk.footprints)
    v, f = geo.footprint_mesh(walk, "left")
    assert len(f) == 2 * sum(fp.leg == "left" for fp in walk.footprints)
    # the ground grid: a dot at every 0.1 m crossing, a cross of two short arms every 0.5 m
    dots = geo.ground_dots()
    nx = round((geo.GRID_X[1] - geo.GRID_X[0]) / geo.GRID_MINOR_M) + 1
    ny = round((geo.GRID_Y[1] - geo.GRID_Y[0]) / geo.GRID_MINOR_M) + 1
    assert dots.shape == (nx * ny, 3) and np.all(dots[:, 2] == 0)
    crosses = geo.ground_crosses()
    assert crosses.shape[1:] == (2, 3) and np.allclose(np.linalg.norm(crosses[:, 1] - crosses[:, 0], axis=1), 0.06)


def _label_boxes(placed, line_m):
    """(x, y, bottom z, top z) of each placed label."""
    return [(p[0], p[1], p[2], p[2] + (t.count("\n") + 1) * line_m) for p, t in placed]


def test_warnings_at_one_place_share_one_label_with_a_line_each():
    from gaitdeck.server.dashboard.scene import layout_labels

    here = np.array([0.1, -0.09, 0.12])
    placed = layout_labels([(here, "✗ joint limit"), (here + [0.02, 0.01, 0.0], "⚠ hard touchdown")])
    assert len(placed) == 1
    assert placed[0][1] == "✗ joint limit\n⚠ hard touchdown" and np.allclose(placed[0][0], here)
    many = layout_labels([(here, f"⚠ warning {k}") for k in range(7)], max_lines=4)
    assert len(many) == 1 and many[0][1].split("\n") == ["⚠ warning 0", "⚠ warning 1", "⚠ warning 2", "+4 more here"]


def test_labels_near_each_other_stack_and_far_ones_stay_put():
    from gaitdeck.server.dashboard.scene import layout_labels

    a, b = np.array([0.0, -0.09, 0.12]), np.array([0.0, 0.09, 0.12])  # the two feet
    placed = layout_labels([(a, "✗ one"), (a, "⚠ two"), (b, "⚠ three")], line_m=0.05)
    (pa, ta), (pb, tb) = placed
    assert ta == "✗ one\n⚠ two" and np.allclose(pa, a)
    assert pb[2] == pytest.approx(a[2] + 2 * 0.05) and np.allclose(pb[:2], b[:2])  # above the two lines
    far = layout_labels([(a, "x"), (a + [1.0, 0, 0], "y")], line_m=0.05)
    assert np.allclose(far[0][0], a) and np.allclose(far[1][0], a + [1.0, 0, 0])


def test_label_layout_never_covers_a_nearby_label_and_counts_what_it_drops(rng):
    from gaitdeck.server.dashboard.scene import STACK_RADIUS_M, layout_labels

    for _ in range(200):
        n = int(rng.integers(1, 25))
        items = [(rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.15]), f"w{k}") for k in range(n)]
        placed = layout_labels(items, max_labels=8, line_m=0.04)
        assert 1 <= len(placed) <= 8
        boxes = _label_boxes(placed, 0.04)
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                xi, yi, bi, ti = boxes[i]
                xj, yj, bj, tj = boxes[j]
                if math.hypot(xi - xj, yi - yj) <= STACK_RADIUS_M:
                    assert ti <= bj + 1e-12 or tj <= bi + 1e-12
        lines = [line for _, t in placed for line in t.split("\n")]
        shown = sum(1 for line in lines if line.startswith("w"))
        counted = sum(int(line.split()[0][1:]) for line in lines if line.startswith("+") and "here" in line)
        dropped_places = [line for line in lines if "more place" in line]
        assert shown + counted <= n and (shown + counted == n or dropped_places)


# --- controls from the schema ------------------------------------------------------------------
def test_every_number_field_gets_a_slider_with_schema_bounds():
    schema = GaitParams.model_json_schema()
    specs = {s.path: s for s in scalar_specs()}
    numeric = [k for k, p in schema["properties"].items() if p.get("type") in ("number", "integer") and k != "schema_version"]
    assert set(specs) == set(numeric)
    for name, spec in specs.items():
        prop = schema["properties"][name]
        assert (spec.minimum, spec.maximum, spec.step) == (prop["minimum"], prop["maximum"], prop["step"])
        assert f"[{prop['unit']}]" in spec.label and spec.group == prop["group"]
    assert specs["hip_height"].label == "hip height [m]" and specs["frequency"].label == "frequency [Hz]"
    for axis, bound in AMPLITUDE_BOUND.items():
        amp, mult, phase = term_specs(axis, 1)
        assert amp.path == f"{axis}.terms.1.amplitude" and (amp.minimum, amp.maximum) == (-bound, bound)
        assert amp.label == f"{axis}2 amplitude [{'rad' if axis == 'yaw' else 'm'}]"
        assert mult.integer and (mult.minimum, mult.maximum, mult.step) == (1, 8, 1)
        assert math.isclose(phase.maximum, 2 * math.pi)


def test_paths_in_the_parameter_document():
    doc = get_preset("forward_walk").model_dump(mode="json")
    assert get_path(doc, "x.terms.1.multiple") == 2
    set_path(doc, "x.terms.1.amplitude", 0.01)
    assert doc["x"]["terms"][1]["amplitude"] == 0.01
    before = dict(doc)
    set_path(doc, "yaw.terms.3.phase", 1.0)  # a term removed meanwhile: nothing happens
    assert doc == before


def test_a_slider_window_holds_the_value_inside_the_allowed_range():
    assert slider_window(0.05, -0.15, 0.15, 0.05, 0.001) == (0.025, 0.075)
    assert slider_window(0.149, -0.15, 0.15, 0.05, 0.001) == (0.1, 0.15)  # pushed inside at the top
    assert slider_window(-0.15, -0.15, 0.15, 0.05, 0.001) == (-0.15, -0.1)
    assert slider_window(0.6, 0.532, 0.679, 0.2, 0.001) == (0.532, 0.679)  # wider than the range: the range
    assert slider_window(0.7, 0.532, 0.679, 0.5, 0.001) == (0.532, 0.7)  # a value from elsewhere is shown as it is
    lo, hi = slider_window(0.0123, -0.15, 0.15, 0.05, 0.001)
    assert lo <= 0.0123 <= hi and hi - lo == pytest.approx(0.05) and round(lo / 0.001) * 0.001 == pytest.approx(lo)


def test_a_window_moves_at_once_for_an_outside_value_and_at_an_edge_only_at_rest():
    window = (0.0, 0.05)
    assert needs_recentre(0.06, window, 0.0) and needs_recentre(-0.01, window, 0.0)
    assert not needs_recentre(0.025, window, 10.0)  # the middle: never
    assert not needs_recentre(0.049, window, 0.1) and needs_recentre(0.049, window, 1.0)
    assert needs_recentre(0.001, window, 1.0)


# --- text panels ------------------------------------------------------------------------------------
def test_status_texts(walk):
    assert "stable" in verdict_line(walk.summary, None) and "13.8 mm" in verdict_line(walk.summary, None)
    err = {"kind": "invalid_params", "message": "hip_height: too high", "field": "hip_height"}
    assert 'data-verdict="error"' in verdict_line(None, err) and "hip_height" in verdict_line(walk.summary, err)
    st = status_html(walk, err, result_version=3)
    assert "cannot be analysed" in st and "hip_height: too high" in st and "version 3" in st
    st = status_html(walk, None, walk, "forward_walk")
    assert "<th></th><th>current</th><th>forward_walk</th>" in st and "worst joint torque" in st and "N·m" in st
    assert "**" not in st and st.count("<tr>") == 1 + len(summary_rows(walk.summary))  # HTML, not markdown
    e = energy_html(walk)
    assert e.count("<tr>") == 1 + 6 + 1 and "<b>total</b>" in e  # header, six joints, total
    assert status_html(None, None).count("No analysis yet") == 1
    svg = top_view_svg(walk)
    assert svg.startswith("<svg") and svg.count("<polygon") == len(walk.footprints) and svg.count("<polyline") == 3


# --- the dashboard with a real viser server and session ----------------------------------------
class _Client:
    def __init__(self):
        self.notes = []

    def add_notification(self, title, body, **kw):
        self.notes.append((title, body))


def _browser_edit(handle, value):
    """What viser does when a browser changes an input: the value, then the callbacks with
    a client."""
    handle._impl.value = type(handle._impl.value)(value)
    client = _Client()
    for cb in list(handle._impl.update_cb):
        cb(SimpleNamespace(client=client, client_id=0, target=handle))
    return client


@pytest.fixture
def dash(tmp_path):
    from gaitdeck.server.main import build

    app, ctx = build("127.0.0.1", None, str(tmp_path), dashboard=True)
    d = ctx.dashboard
    d.autoplay = False
    d.start()
    try:
        yield d
    finally:
        d.stop()
        ctx.session.close()


def _drawn(d, version):
    d.wait_drawn(version, timeout=10)


def test_start_draws_the_current_state_on_a_free_port(dash):
    assert dash.viser_port and dash.viser_port > 0 and dash.url.endswith(f":{dash.viser_port}/")
    sc = dash.scene
    assert sc.result is not None and len(sc.robot["body"].vertices) == 8 * 7
    assert len(sc.outlines["right"].vertices) > 0 and len(sc.feet["left"].vertices) > 0
    assert "stable" in dash.verdict.content
    assert dash.controls.handles["hip_height"].value == pytest.approx(0.59)
    assert len(dash.controls._term_folders["x"]) == 5 and len(dash.controls._term_folders["yaw"]) == 0


def test_session_changes_redraw_and_write_back_without_feedback(dash):
    s = dash.session
    feet_before = dash.scene.feet["right"].vertices.copy()
    v = s.update("test", lambda d: {**d, "stance_width": 0.22, "hip_height": 0.6})
    _drawn(dash, v)
    assert dash.controls.handles["stance_width"].value == pytest.approx(0.22)
    assert dash.controls.handles["hip_height"].value == pytest.approx(0.6)
    assert not np.allclose(dash.scene.feet["right"].vertices, feet_before)
    time.sleep(0.2)
    assert s.state().version == v  # the write-back (callbacks with client None) changed nothing


def test_a_browser_edit_goes_to_the_session(dash):
    s = dash.session
    v0 = s.state().version
    _browser_edit(dash.controls.handles["x_offset"], 0.01)
    assert s.state().version == v0 + 1 and s.params.x_offset == pytest.approx(0.01)
    _drawn(dash, v0 + 1)
    assert any(r["edit_to_drawn_ms"] for r in dash.redraws)  # the edit's latency was measured
    _browser_edit(dash.controls.handles["x.legs"], "in_phase")
    assert s.params.x.legs == "in_phase"
    _browser_edit(dash.controls.handles["x.terms.0.legs"], "anti_phase")
    assert s.params.x.terms[0].legs == "anti_phase"
    _browser_edit(dash.controls.handles["x.terms.0.legs"], "axis")
    assert s.params.x.terms[0].legs is None


def test_a_refused_value_is_reported_under_its_control_and_written_back(dash):
    s = dash.session
    v0 = s.state().version
    h = dash.controls.handles["hip_height"]
    note = dash.controls.notes["hip_height"]
    _browser_edit(h, 1.6)  # the number box lets a user type past the slider's bound
    assert s.state().version == v0
    wait_until(lambda: note.visible and "1.6 m" in note.content)
    assert "hip_height: 1.6 m is above the robot's 0.679 m" in note.content and "straight" in note.content
    assert "kept 0.59 m" in note.content
    wait_until(lambda: h.value == pytest.approx(0.59))  # the server's value, once the edit's grace is over
    amp = dash.controls.handles["x.terms.0.amplitude"]
    _browser_edit(amp, 0.2)
    amp_note = dash.controls.notes["x.terms.0.amplitude"]
    wait_until(lambda: amp_note.visible and "0.2 m exceeds the x bound of 0.15" in amp_note.content)
    assert "x.terms.0.amplitude" in amp_note.content and s.state().version == v0


def test_a_refusal_note_outlives_the_number_box_clamp_and_goes_with_the_next_edit(dash, monkeypatch):
    from gaitdeck.server.dashboard import controls

    monkeypatch.setattr(controls, "NOTE_HOLD_S", 0.4)
    s = dash.session
    h = dash.controls.handles["hip_height"]
    note = dash.controls.notes["hip_height"]
    _browser_edit(h, 0.7)  # within the schema, above the straight leg
    end = h.max
    _browser_edit(h, end)  # the box clamps to the slider's end at once (on blur)
    _drawn(dash, s.state().version)
    assert s.params.hip_height == pytest.approx(end)
    wait_until(lambda: "0.7 m is above the robot's 0.679 m" in note.content and note.visible)
    time.sleep(0.5)
    _drawn(dash, s.update("test", lambda d: d))
    _browser_edit(h, 0.65)
    _drawn(dash, s.state().version)
    wait_until(lambda: "robot range <span" in note.content and "0.532</span>" in note.content)  # back to the range line
    assert "0.7 m" not in note.content
    # typing "0.55" sends 0.5 (refused) then 0.55: the accepted value replaces the reason
    _browser_edit(h, 0.5)
    _browser_edit(h, 0.55)
    _drawn(dash, s.state().version)
    assert dash.controls.refusal("hip_height") == "" and s.params.hip_height == pytest.approx(0.55)


def test_the_stance_sliders_offer_the_robots_range(dash):
    c = dash.controls
    assert c.allowed("hip_height") == (0.532, 0.679)  # whole millimetres inside the reach
    assert c.allowed("stance_width") == (0.14, 0.5)  # the soles, then the schema
    assert "robot range <span" in c.notes["hip_height"].content and "0.679</span> m" in c.notes["hip_height"].content
    h = c.handles["hip_height"]
    assert 0.532 <= h.min < h.value < h.max <= 0.679
    _browser_edit(c.fine, False)
    wait_until(lambda: (h.min, h.max) == (0.532, 0.679))
    # a wider stance lowers the straight-leg hip: the range follows
    _drawn(dash, dash.session.update("test", lambda d: {**d, "stance_width": 0.4}))
    wait_until(lambda: h.max < 0.67)
    assert c.allowed("hip_height")[1] == h.max


def test_fine_sliders_span_a_window_that_follows_the_value(dash):
    from gaitdeck.server.dashboard import controls

    c = dash.controls
    amp = c.handles["x.terms.0.amplitude"]
    assert amp.max - amp.min == pytest.approx(0.3 / controls.FINE_DIVISIONS)
    assert amp.min < amp.value < amp.max
    # a value from elsewhere, outside the window: the window moves at once
    _drawn(dash, dash.session.update("test", lambda d: set_path(d, "x.terms.0.amplitude", -0.1)))
    wait_until(lambda: amp.value == pytest.approx(-0.1) and amp.min < -0.1 < amp.max)
    # a drag in the middle of the window leaves it where it is
    lo, hi = amp.min, amp.max
    _browser_edit(amp, -0.1 + 0.004)
    _drawn(dash, dash.session.state().version)
    time.sleep(controls.RECENTRE_QUIET_S + 0.4)
    assert (amp.min, amp.max) == (lo, hi)
    # held at the window's end, it moves on once the drag rests
    _browser_edit(amp, hi)
    _drawn(dash, dash.session.state().version)
    assert (amp.min, amp.max) == (lo, hi)  # not under a moving drag
    wait_until(lambda: amp.min > lo and amp.min < hi < amp.max, timeout_s=controls.RECENTRE_QUIET_S + 3)


def test_terms_are_added_and_removed(dash):
    s = dash.session
    c = dash.controls
    _browser_edit(c._add_buttons["yaw"], True)
    assert len(s.params.yaw.terms) == 1 and s.params.yaw.terms[0].multiple == 1
    _drawn(dash, s.state().version)
    assert "yaw.terms.0.amplitude" in c.handles and len(c._term_folders["yaw"]) == 1
    _browser_edit(c._add_buttons["yaw"], True)
    assert [t.multiple for t in s.params.yaw.terms] == [1, 2]
    _browser_edit(c._remove_buttons["yaw"][0], True)
    assert [t.multiple for t in s.params.yaw.terms] == [2]
    _drawn(dash, s.state().version)
    assert "yaw.terms.1.amplitude" not in c.handles and c.handles["yaw.terms.0.multiple"].value == 2
    assert c._remove_buttons["z"][0].disabled is False and c._add_buttons["z"].disabled is False


def test_an_invalid_combination_keeps_the_last_good_drawing(dash):
    s = dash.session
    robot = dash.scene.robot["body"].vertices.copy()
    feet = dash.scene.feet["right"].vertices.copy()
    v = s.update("test", lambda d: {**d, "hip_height": 0.7})  # above the straight leg
    _drawn(dash, v)
    st = s.state()
    assert st.error and st.error["field"] == "hip_height"
    assert np.array_equal(dash.scene.robot["body"].vertices, robot)
    assert np.array_equal(dash.scene.feet["right"].vertices, feet)
    assert 'data-verdict="error"' in dash.verdict.content and "hip_height" in dash.readouts.status.content
    assert any("cannot analyse" in lab.text and lab.visible for lab in dash.scene.labels)
    assert dash.controls.handles["hip_height"].value == pytest.approx(0.7)  # the GUI shows what the server holds


def test_support_polygon_and_zmp_point_are_coloured_by_the_margin(dash):
    from gaitdeck.server.dashboard import scene as sc

    s = dash.session
    v = s.update("test", lambda d: {**d, "x_offset": -0.1})  # the ZMP leaves the soles
    _drawn(dash, v)
    r = s.state().result
    assert not r.summary.stable
    outside = int(np.argmin(r.margin_multimass))
    inside = int(np.argmax(r.margin_multimass))
    dash.playback.playing.value = False
    for sample, color in ((outside, sc.OUTSIDE_COLOR), (inside, sc.INSIDE_COLOR)):
        _browser_edit(dash.playback.time, round(float(r.time_s[sample]), 2))
        deadline = time.monotonic() + 3
        while tuple(dash.scene.zmp_point.color) != color and time.monotonic() < deadline:
            time.sleep(0.02)
        assert tuple(dash.scene.zmp_point.color) == color and tuple(dash.scene.support.color) == color
    label = [lab.text for lab in dash.scene.labels if lab.visible]
    assert any("zmp outside" in t for t in label)


def test_changes_faster_than_the_redraw_coalesce(dash):
    s = dash.session
    n0 = len(dash.redraws)
    versions = []
    for k in range(40):
        versions.append(s.update("burst", lambda d, k=k: {**d, "stance_width": 0.18 + 0.001 * k}))
    _drawn(dash, versions[-1])
    time.sleep(0.1)
    drawn = list(dash.redraws)[n0:]
    assert len(drawn) < 40 and drawn[-1]["version"] == versions[-1]
    assert dash.controls.handles["stance_width"].value == pytest.approx(0.219)
    # at most ~60 Hz
    ts = [r["t"] for r in drawn]
    assert all(b - a >= dash.redraw_interval_s * 0.9 for a, b in zip(ts, ts[1:]))


def test_compare_draws_ghosts_and_the_summary_side_by_side(dash):
    s = dash.session
    s.set_compare(get_preset("march_in_place"), "march_in_place")
    _drawn(dash, s.state().version)
    assert dash.scene.ghost_feet.visible and len(dash.scene.ghost_footprints.vertices) > 3
    assert "<th>current</th><th>march_in_place</th>" in dash.readouts.status.content
    s.set_compare(None)
    _drawn(dash, s.state().version)
    assert not dash.scene.ghost_feet.visible


def test_undo_redo_and_presets_from_the_gui(dash):
    s = dash.session
    sc = dash.session_controls
    v = s.update("test", lambda d: {**d, "stance_width": 0.2})
    _drawn(dash, v)
    assert sc.undo.disabled is False
    _browser_edit(sc.undo, True)
    assert s.params.stance_width == pytest.approx(0.18)
    _browser_edit(sc.redo, True)
    assert s.params.stance_width == pytest.approx(0.2)
    sc.preset.value = "turn_left"
    _browser_edit(sc.load, True)
    assert s.params == get_preset("turn_left")
    _drawn(dash, s.state().version)
    assert len(dash.controls._term_folders["yaw"]) == 5
    _browser_edit(dash.controls.handles["hip_height"], 0.62)
    _browser_edit(sc.reset, True)
    assert s.params == get_preset("turn_left")


def test_saved_sets_are_offered_for_loading_and_comparison(dash):
    store = dash.ctx.store
    assert store is not None
    params = get_preset("forward_walk").model_copy(update={"stance_width": 0.21})
    store.save("wide_walk", params)
    dash._on_connect(None)  # a page connecting re-reads the saved sets
    wait_until(lambda: "saved: wide_walk" in dash.session_controls.compare.options)
    sc = dash.session_controls
    assert "saved: wide_walk" in sc.preset.options
    _browser_edit(sc.compare, "saved: wide_walk")
    assert dash.session.state().compare_label == "saved: wide_walk"
    sc.preset.value = "saved: wide_walk"
    _browser_edit(sc.load, True)
    assert dash.session.params.stance_width == pytest.approx(0.21)


def test_playback_moves_the_robot(dash):
    before = dash.scene.robot["left_leg"].vertices.copy()
    _browser_edit(dash.playback.time, 0.4)
    deadline = time.monotonic() + 3
    while np.array_equal(dash.scene.robot["left_leg"].vertices, before) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not np.array_equal(dash.scene.robot["left_leg"].vertices, before)
    dash.playback.playing.value = True
    dash._wake_view()
    t0 = dash._t_s
    time.sleep(0.4)
    assert dash._t_s != t0
    dash.playback.playing.value = False


# --- the page and the websocket proxy, served by the app --------------------------------------------
def test_page_routes_and_websocket_proxy(tmp_path):
    import httpx
    import websockets

    from .conftest import LiveServer

    with LiveServer(tmp_path) as srv:
        base, port = srv.base_url, srv.port
        web = httpx.Client()
        page = web.get(srv.url, follow_redirects=True)  # the printed URL: its token becomes the cookie
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        html = page.text
        assert "<title>gaitdeck</title>" in html and "static/favicon.svg" in html and "static/gaitdeck.css" in html
        assert '"mode": "proxy"' in html and html.index('"mode"') < html.index("data-p=")
        assert "Viser</title>" not in html
        for path, kind in (("/static/favicon.svg", "image/svg+xml"), ("/static/gaitdeck.css", "text/css"),
                           ("/favicon.ico", "image/svg+xml")):
            r = web.get(base + path)
            assert r.status_code == 200 and r.headers["content-type"].startswith(kind)
        assert web.get(f"{base}/static/__init__.py").status_code == 404
        assert web.get(f"{base}/static/..%2Fmain.py").status_code == 404

        import viser

        async def handshake():
            async with websockets.connect(f"ws://127.0.0.1:{port}/viser", additional_headers=srv.auth,
                                          subprotocols=[f"viser-v{viser.__version__}"], max_size=None) as ws:
                first = await asyncio.wait_for(ws.recv(), 10)
                return ws.subprotocol, first

        # in a thread of its own: another test's event loop may still run in this one
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1) as pool:
            proto, first = pool.submit(lambda: asyncio.run(handshake())).result(30)
        assert proto == f"viser-v{viser.__version__}" and isinstance(first, bytes) and len(first) > 100


def test_dashboard_benchmark_report_formats():
    """The report text of ``gaitdeck bench --dashboard`` from a report of the shape
    ``run_dashboard_benchmark`` returns (running it takes minutes and a browser)."""
    from gaitdeck.server.bench.dashboard import _stats, format_dashboard_benchmark

    st = _stats([80.0, 90.0, 140.0])
    rate = {"1_pages": {"frames_per_s_total": 50.0, "frames_per_s_per_page": 50.0, "machine_ms_per_frame": 20.0},
            "10_pages": {"frames_per_s_total": 40.0, "frames_per_s_per_page": 4.0, "machine_ms_per_frame": 25.0},
            "ten_pages_two_frames_each_ms": 500.0}
    page = {"pages": 1, "remote_clients": 0, "driven_page": st, "server": _stats([10.0, 12.0]),
            "changes_not_seen_by_every_page": 0}
    report = {"machine": {"cpu": "cpu", "cpu_count": 2, "system": "Linux", "python": "3.11"}, "quick": True,
              "slider": "stance width [m]", "viewport": [1280, 720], "input_gap_s": 0.15,
              "targets": {"browser_p95_ms": 150.0, "server_p95_ms": 15.0}, "webgl_renderer": "SwiftShader",
              "server": {"clients": 1, "send_to_drawn": _stats([9.0, 11.0]), "redraw": _stats([6.0]),
                         "analysis": _stats([2.0])},
              "server_10": {"clients": 10, "send_to_drawn": _stats([9.0, 13.0]), "redraw": _stats([6.0]),
                            "analysis": _stats([2.0])},
              "browser_1": page, "browser_1_walking": page, "browser_1_of_10": {**page, "remote_clients": 9},
              "browser_10": {**page, "pages": 10, "slowest_page": _stats([900.0]), "changes_not_seen_by_every_page": 1},
              "floor": {"dashboard_scene": rate, "empty_scene": rate},
              "met": {"server_p95": True, "server_10_clients_p95": True, "browser_p95": True, "browser_walking_p95": True,
                      "ten_viewers_server_p95": True, "ten_viewers_browser_p95": True, "ten_pages_here_slowest_p95": False}}
    text = format_dashboard_benchmark(report)
    assert "1 page + 9 protocol viewers: key -> drawn" in text and "10 pages here: key -> drawn, slowest page" in text
    assert "1 page, robot walking: key -> drawn" in text
    assert ">= 500.0 ms even with an empty 3D view" in text and "1 change(s) not seen" in text
    assert "slowest page: MISSED" in text and "browser p95 <= 150 ms (one page): met" in text


def test_a_scrub_while_playing_is_not_overwritten_by_the_animation():
    """viser sets a slider's value from the browser, then calls back from its pool; the render
    thread's show_time in between wrote the animation time over it, and the scrub paused at the
    wrong time (typed 0.97, paused at 1.27)."""
    import viser

    from gaitdeck.server.dashboard.session_controls import PlaybackControls

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        changes = []
        pc = PlaybackControls(server.gui, 1.5, True, lambda: changes.append(1))
        pc._last_sent = 0.0
        pc.show_time(0.5)  # the animation's own writes still go through
        assert pc.time.value == pytest.approx(0.5)
        handle = pc.time._impl
        handle.value, handle.update_timestamp = 0.97, time.time() + 1e-3  # the browser's scrub lands
        pc._last_sent = 0.0
        pc.show_time(1.27)  # the render thread, before the scrub's callback runs
        for cb in handle.update_cb:
            cb(SimpleNamespace(client=object(), client_id=0, target=pc.time))
        assert pc.scrubbed_to == pytest.approx(0.97) and not pc.playing.value and changes
        pc._last_sent = 0.0
        pc.show_time(0.3)  # handled: the animation may write again
        assert pc.time.value == pytest.approx(0.3)
    finally:
        server.stop()


def test_an_equivalent_box_has_the_bodys_inertia():
    """An imported robot's upper-body part is drawn as the uniform box of its mass and inertia."""
    m, (a, b, c) = 1.3, (0.12, 0.2, 0.05)
    inertia = m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    rot = geo.wxyz_to_rotation(np.array([[0.9, 0.1, -0.3, 0.2]]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2]))[0]
    dims, axes = geo.equivalent_box(m, rot @ inertia @ rot.T)
    back = axes @ (m / 12 * np.diag([dims[1] ** 2 + dims[2] ** 2, dims[0] ** 2 + dims[2] ** 2,
                                     dims[0] ** 2 + dims[1] ** 2])) @ axes.T
    np.testing.assert_allclose(back, rot @ inertia @ rot.T, atol=1e-12)
    assert sorted(dims) == pytest.approx(sorted((a, b, c))) and np.linalg.det(axes) == pytest.approx(1.0)
