"""The HTTP API over the real app (``server.main.build``, no dashboard), endpoint by endpoint,
with good and bad inputs: every bad request is a 4xx naming the field and the reason."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gaitdeck.gait.analysis import ARRAY_FIELDS, analyze
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.params_io import dump_params, params_document, parse_params_document, parse_params_text
from gaitdeck.gait.presets import get_preset, preset_names
from gaitdeck.kinematics.leg_fk import foot_pose_in_hip
from gaitdeck.kinematics.profile import JOINTS, LEGS

from .conftest import served_client


@pytest.fixture
def ctx(app_ctx):
    return app_ctx[1]


def doc(name: str) -> dict:
    return get_preset(name).model_dump(mode="json")


def unreachable_doc() -> dict:
    """Schema-valid, but the right foot leaves the leg's reach at t = 0.39 s (7 mm)."""
    d = doc("forward_walk")
    d["hip_height"] = 0.66
    d["x"] = {"legs": "anti_phase", "terms": [{"amplitude": 0.15, "multiple": 1, "phase": 0.0}]}
    return d


def fields(response) -> list[str]:
    body = response.json()
    assert isinstance(body["detail"], str) and body["detail"]
    assert all(isinstance(e["reason"], str) and e["reason"] for e in body["errors"])
    return [e["field"] for e in body["errors"]]


# --- health, OpenAPI, profile, URDF ----------------------------------------------------------------

def test_health(client):
    r = client.get("/api/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok" and r.json()["profile"] == "CHARLI-2" and r.json()["dashboard"] is False


def test_openapi_lists_every_endpoint_with_its_schemas(client):
    spec = client.get("/openapi.json").json()
    paths = spec["paths"]
    expected = {
        "/api/health": {"get"}, "/api/profile": {"get"}, "/api/urdf": {"get"}, "/api/params": {"get", "put"},
        "/api/params/undo": {"post"}, "/api/params/redo": {"post"}, "/api/params/reset": {"post"},
        "/api/analyze": {"post"}, "/api/ik": {"post"}, "/api/presets": {"get"},
        "/api/presets/{name}": {"get", "put", "delete"}, "/api/export": {"get"}, "/api/import": {"post"},
    }
    for path, methods in expected.items():
        assert methods <= set(paths[path]), path
    schemas = spec["components"]["schemas"]
    assert {"GaitParams", "IKRequest", "PresetSave", "ErrorBody"} <= set(schemas)
    freq = schemas["GaitParams"]["properties"]["frequency"]
    assert freq["minimum"] == 0.2 and freq["maximum"] == 2.0 and freq["unit"] == "Hz"
    name = next(p for p in paths["/api/presets/{name}"]["get"]["parameters"] if p["name"] == "name")
    assert name["schema"]["pattern"].startswith("^[A-Za-z0-9_-]")
    assert set(paths["/api/import"]["post"]["requestBody"]["content"]) >= {"application/json", "application/yaml",
                                                                           "multipart/form-data"}


def test_profile(client, ctx):
    r = client.get("/api/profile")
    assert r.status_code == 200
    p = r.json()
    assert p["links_m"] == {"l3": ctx.profile.l3, "l4": ctx.profile.l4, "l6": ctx.profile.l6}
    assert p["hip_spacing_m"] > 0 and p["sole_m"]["length"] > 0 and p["sole_m"]["width"] > 0
    assert [j["name"] for j in p["joints"]] == list(JOINTS)
    assert all(j["min_rad"] < j["max_rad"] for j in p["joints"])
    assert p["legs"] == list(LEGS)
    assert math.isclose(p["masses_kg"]["total"], ctx.profile.total_mass_kg)


def test_urdf(client):
    r = client.get("/api/urdf")
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/xml")
    root = ET.fromstring(r.text)
    assert root.tag == "robot"
    joints = {j.get("name") for j in root.iter("joint")}
    assert {f"{leg}_{j}" for leg in LEGS for j in JOINTS} <= joints


# --- params: GET / PUT, undo, redo, reset -----------------------------------------------------------

def test_put_params_changes_the_session_and_returns_its_analysis(client, ctx):
    before = client.get("/api/params").json()
    r = client.put("/api/params", json=doc("turn_left"))
    assert r.status_code == 200
    body = r.json()
    assert body["version"] > before["version"] and body["error"] is None and body["summary"]["samples"] > 0
    assert GaitParams.model_validate(body["params"]) == get_preset("turn_left")
    assert ctx.session.params == get_preset("turn_left")
    assert client.get("/api/params").json()["version"] == body["version"]


def test_put_params_combination_out_of_reach_is_accepted_with_the_error(client):
    r = client.put("/api/params", json=unreachable_doc())
    assert r.status_code == 200
    err = r.json()["error"]
    assert err["kind"] == "unreachable_pose" and err["leg"] == "right" and err["deficit_m"] > 0
    assert r.json()["summary"] is None


@pytest.mark.parametrize("change, field", [
    (lambda d: d.update(frequency=5.0), "frequency"),
    (lambda d: d.update(frequency="0.7"), "frequency"),
    (lambda d: d.update(frequency=True), "frequency"),
    (lambda d: d.update(stance_width=float("inf")), "stance_width"),
    (lambda d: d["x"]["terms"][0].update(amplitude=0.2), "x.terms.0.amplitude"),
    (lambda d: d["x"]["terms"][0].update(multiple=1.5), "x.terms.0.multiple"),
    (lambda d: d["y"].update(legs="sideways"), "y.legs"),
    (lambda d: d.update(colour="blue"), "colour"),
    (lambda d: d.pop("hip_height"), "hip_height"),
    (lambda d: d["z"].update(terms=[]), "z.terms"),
    (lambda d: d["x"].update(terms=[{"amplitude": 0.01, "multiple": 1, "phase": 0.0}] * 7), "x.terms"),
])
def test_put_params_refuses_bad_fields_with_their_path(client, ctx, change, field):
    version = ctx.session.state().version
    d = doc("forward_walk")
    change(d)
    r = client.put("/api/params", content=json.dumps(d), headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert field in fields(r)
    assert ctx.session.state().version == version  # nothing changed


def test_put_params_nan_literal_in_json(client):
    text = json.dumps(doc("forward_walk")).replace('"frequency": 0.666667', '"frequency": NaN')
    assert "NaN" in text
    r = client.put("/api/params", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert fields(r) == ["frequency"] and "finite" in r.json()["errors"][0]["reason"]


@pytest.mark.parametrize("content", [b"[1, 2]", b"42", b"{not json", b'"text"', b"null"])
def test_put_params_not_an_object(client, content):
    r = client.put("/api/params", content=content, headers={"content-type": "application/json"})
    assert 400 <= r.status_code < 500


def test_undo_redo(client):
    start = client.get("/api/params").json()
    assert start["can_undo"] is False
    noop = client.post("/api/params/undo")  # nothing to undo: the same state
    assert noop.status_code == 200 and noop.json()["version"] == start["version"]
    client.put("/api/params", json=doc("turn_left"))
    client.put("/api/params", json=doc("march_in_place"))
    r = client.post("/api/params/undo")
    assert r.status_code == 200 and r.json()["label"] == "undo"
    assert GaitParams.model_validate(r.json()["params"]) == get_preset("turn_left")
    assert r.json()["can_redo"] is True
    r = client.post("/api/params/redo")
    assert GaitParams.model_validate(r.json()["params"]) == get_preset("march_in_place")
    assert r.json()["can_redo"] is False
    assert client.post("/api/params/redo").json()["version"] == r.json()["version"]
    client.post("/api/params/undo")
    r = client.post("/api/params/undo")
    assert r.json()["params"] == start["params"] and r.json()["can_undo"] is False


def test_reset_to_a_builtin_a_saved_preset_and_the_start(client, ctx):
    start = ctx.session.params
    r = client.post("/api/params/reset", json={"preset": "side_step_left"})
    assert r.status_code == 200 and r.json()["label"] == "reset to side_step_left"
    assert ctx.session.params == get_preset("side_step_left")
    client.put("/api/presets/mine", json={"params": doc("turn_left")})
    assert client.post("/api/params/reset", json={"preset": "mine"}).status_code == 200
    assert ctx.session.params == get_preset("turn_left")
    r = client.post("/api/params/reset")
    assert r.status_code == 200 and ctx.session.params == start
    r = client.post("/api/params/undo")  # a reset is undoable
    assert GaitParams.model_validate(r.json()["params"]) == get_preset("turn_left")


@pytest.mark.parametrize("body, status, field", [
    ({"preset": "no_such_preset"}, 404, "name"),
    ({"preset": "../etc/passwd"}, 422, "preset"),
    ({"preset": 3}, 422, "preset"),
    ({"preset": "forward_walk", "extra": 1}, 422, "extra"),
])
def test_reset_bad_requests(client, body, status, field):
    r = client.post("/api/params/reset", json=body)
    assert r.status_code == status
    assert field in fields(r)


# --- analyze ------------------------------------------------------------------------------------------

def test_analyze_the_session_set_without_a_body(client, ctx):
    version = ctx.session.state().version
    r = client.post("/api/analyze")
    assert r.status_code == 200
    data = r.json()
    assert set(ARRAY_FIELDS) <= set(data)
    assert {"summary", "warnings", "footprints", "energy", "joint_names", "legs"} <= set(data)
    assert data["joint_names"] == list(JOINTS) and data["legs"] == list(LEGS)
    assert data["session_version"] == version
    ref = analyze(ctx.session.params, ctx.profile)
    np.testing.assert_allclose(np.array(data["joint_angles"]), ref.joint_angles, atol=1e-12)
    np.testing.assert_allclose(np.array(data["zmp_exact"]), ref.zmp_exact, atol=1e-12)
    assert client.post("/api/analyze", json={}).json()["session_version"] == version  # {} is "nothing" too
    assert ctx.session.state().version == version  # analysing changes nothing


def test_analyze_a_body_in_each_form(client, ctx):
    ref = analyze(get_preset("turn_left"), ctx.profile)
    for body in (doc("turn_left"), params_document(get_preset("turn_left"), "t"), {"params": doc("turn_left")}):
        r = client.post("/api/analyze", json=body)
        assert r.status_code == 200, r.text
        assert r.json()["session_version"] is None
        np.testing.assert_allclose(np.array(r.json()["joint_torques"]), ref.joint_torques, atol=1e-9)
    r = client.post("/api/analyze", content=dump_params(get_preset("turn_left"), "yaml"),
                    headers={"content-type": "application/yaml"})
    assert r.status_code == 200
    np.testing.assert_allclose(np.array(r.json()["com"]), ref.com, atol=1e-12)


def test_analyze_sample_rate_in_query_and_body(client, ctx):
    period = ctx.session.params.period_s
    r = client.post("/api/analyze?sample_rate_hz=200")
    assert r.status_code == 200 and len(r.json()["time_s"]) == round(period * 200)
    r = client.post("/api/analyze", json={"params": doc("march_in_place"), "sample_rate_hz": 50})
    assert len(r.json()["time_s"]) == round(get_preset("march_in_place").period_s * 50)
    assert r.json()["options"]["sample_rate_hz"] == 50
    r = client.post("/api/analyze", json={"sample_rate_hz": 40})
    assert len(r.json()["time_s"]) == round(period * 40)


@pytest.mark.parametrize("url, body, field", [
    ("/api/analyze?sample_rate_hz=5", None, "sample_rate_hz"),
    ("/api/analyze?sample_rate_hz=1e6", None, "sample_rate_hz"),
    ("/api/analyze?sample_rate_hz=nan", None, "sample_rate_hz"),
    ("/api/analyze?sample_rate_hz=fast", None, "sample_rate_hz"),
    ("/api/analyze", {"sample_rate_hz": 1e9}, "sample_rate_hz"),
    ("/api/analyze", {"sample_rate_hz": "fast"}, "sample_rate_hz"),
    ("/api/analyze", {"params": {"frequency": 1.0}}, "params.x"),
    ("/api/analyze", {"frequency": 9.0}, "frequency"),
    ("/api/analyze", [1, 2, 3], ""),
    ("/api/analyze", {"gaitdeck": "gait-params", "schema_version": 7, "params": {}}, "schema_version"),
])
def test_analyze_bad_requests(client, url, body, field):
    r = client.post(url, json=body) if body is not None else client.post(url)
    assert r.status_code == 422, r.text
    assert field in fields(r)


def test_analyze_nan_literal(client):
    text = json.dumps({"params": doc("forward_walk")}).replace('"hip_height": 0.59', '"hip_height": NaN')
    r = client.post("/api/analyze", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422 and fields(r) == ["params.hip_height"]


def test_analyze_unreachable_pose_names_leg_time_and_deficit(client):
    r = client.post("/api/analyze", json=unreachable_doc())
    assert r.status_code == 422
    u = r.json()["unreachable"]
    assert u["leg"] == "right" and u["time_s"] == pytest.approx(0.39, abs=0.02) and u["deficit_m"] > 0.005
    assert "mm" in r.json()["detail"]


def test_analyze_hip_too_high_names_the_field(client):
    d = doc("forward_walk")
    d["hip_height"] = 0.9
    r = client.post("/api/analyze", json=d)
    assert r.status_code == 422 and fields(r) == ["hip_height"]


def _perturbed_params():
    """Schema-valid sets near the presets (so most are analysable): every number moved inside its bound."""
    base = st.sampled_from([n for n in preset_names()])

    @st.composite
    def build(draw):
        d = doc(draw(base))
        d["frequency"] = draw(st.floats(0.3, 1.2))
        d["hip_height"] = draw(st.floats(0.45, 0.66))
        d["stance_width"] = draw(st.floats(0.1, 0.3))
        d["x_offset"] = draw(st.floats(-0.05, 0.05))
        d["z_ground_offset"] = draw(st.floats(-0.02, 0.02))
        d["torso_pitch"] = draw(st.floats(-0.3, 0.3))
        for axis, bound in (("x", 0.15), ("y", 0.12), ("z", 0.05), ("yaw", 0.6)):
            for term in d[axis]["terms"]:
                term["amplitude"] = draw(st.floats(-bound, bound))
                term["phase"] = draw(st.floats(-6.28, 6.28))
        return d

    return build()


@given(d=_perturbed_params())
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
def test_valid_sets_never_make_a_server_error(app_ctx, d):
    with served_client(*app_ctx) as client:
        r = client.post("/api/analyze?sample_rate_hz=50", json=d)
        assert r.status_code in (200, 422), r.text
        if r.status_code == 422:
            assert r.json()["errors"][0]["field"] in ("pose", "hip_height")
        r = client.put("/api/params", json=d)
        assert r.status_code == 200, r.text


# --- IK -----------------------------------------------------------------------------------------------

def _rpy(R):
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    return [math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])]


@pytest.mark.parametrize("leg", LEGS)
def test_ik_of_fk_returns_the_angles(client, ctx, leg):
    result = analyze(get_preset("turn_left"), ctx.profile)
    li = LEGS.index(leg)
    for i in (0, 37, 80, 121):
        q = result.joint_angles[li, i]
        pose = foot_pose_in_hip(ctx.profile, q[None])[0]
        for body in ({"leg": leg, "position": pose[:3, 3].tolist(), "rpy": _rpy(pose[:3, :3])},
                     {"leg": leg, "matrix": pose.tolist(), "seed": q.tolist()}):
            r = client.post("/api/ik", json=body)
            assert r.status_code == 200, r.text
            out = r.json()
            assert out["joint_names"] == list(JOINTS) and out["leg"] == leg
            np.testing.assert_allclose(out["q_rad"], q, atol=1e-7)
            assert [out["joints_rad"][j] for j in JOINTS] == out["q_rad"]
            assert out["within_limits"] is True and out["fk_position_error_m"] < 1e-9


def test_ik_outside_the_limits_is_reported(client, ctx):
    # foot yawed 1.5 rad: reachable, but beyond the hip yaw limit
    r = client.post("/api/ik", json={"leg": "left", "position": [0, 0, -0.5], "rpy": [0, 0, 1.5]})
    assert r.status_code == 200
    out = r.json()
    hi = float(ctx.profile.joint_max_rad[JOINTS.index("hip_yaw")])
    assert hi < 1.5
    assert out["within_limits"] is False
    assert out["limit_excess_rad"]["hip_yaw"] == pytest.approx(1.5 - hi, abs=1e-9)


def test_ik_unreachable_is_422_with_the_deficit(client, ctx):
    r = client.post("/api/ik", json={"leg": "left", "position": [0.0, 0.0, -0.8]})
    assert r.status_code == 422
    u = r.json()["unreachable"]
    reach = ctx.profile.l3 + ctx.profile.l4
    assert u["leg"] == "left" and u["deficit_m"] == pytest.approx(0.8 - ctx.profile.l6 - reach, abs=1e-9)
    assert fields(r) == ["pose"]


@pytest.mark.parametrize("body, field", [
    ({"leg": "middle", "position": [0, 0, -0.5]}, "leg"),
    ({"position": [0, 0, -0.5]}, "leg"),
    ({"leg": "right"}, "position"),
    ({"leg": "right", "position": [0, 0, -0.5], "matrix": np.eye(4).tolist()}, "position"),
    ({"leg": "right", "position": [0, 0]}, "position"),
    ({"leg": "right", "position": [0, 0, "down"]}, "position.2"),
    ({"leg": "right", "position": [0, 0, 1e9]}, "position.2"),
    ({"leg": "right", "position": [0, 0, -0.5], "rpy": [0, 0, 100.0]}, "rpy.2"),
    ({"leg": "right", "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "matrix"),
    ({"leg": "right", "matrix": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.5], [0, 0, 0, 1]]}, "matrix"),
    ({"leg": "right", "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -0.5], [0, 0, 1, 1]]}, "matrix.3"),
    ({"leg": "right", "matrix": np.eye(4).tolist(), "rpy": [0, 0, 0]}, "rpy"),
    ({"leg": "right", "position": [0, 0, -0.5], "seed": [0, 0, 0]}, "seed"),
    ({"leg": "right", "position": [0, 0, -0.5], "elbow": 1}, "elbow"),
])
def test_ik_bad_requests(client, body, field):
    r = client.post("/api/ik", json=body)
    assert r.status_code == 422, r.text
    assert any(f == field or f.startswith(field + ".") for f in fields(r)), fields(r)


def test_ik_nan_literal(client):
    r = client.post("/api/ik", content=b'{"leg": "right", "position": [0, NaN, -0.5]}',
                    headers={"content-type": "application/json"})
    assert r.status_code == 422 and fields(r) == ["position.1"]


# --- presets ------------------------------------------------------------------------------------------

def test_presets_list_builtins_and_saved(client):
    r = client.get("/api/presets")
    assert r.status_code == 200
    listed = r.json()["presets"]
    assert [p["name"] for p in listed if p["builtin"]] == preset_names()
    assert all(p["description"] and p["readable"] for p in listed)
    assert client.put("/api/presets/my-walk_1.0", json={"params": doc("turn_left"), "description": "slow"}).status_code == 201
    listed = client.get("/api/presets").json()["presets"]
    mine = [p for p in listed if not p["builtin"]]
    assert [(p["name"], p["description"], p["readable"]) for p in mine] == [("my-walk_1.0", "slow", True)]


def test_preset_put_get_replace_delete(client, ctx):
    r = client.put("/api/presets/mine", json={"params": doc("turn_left"), "description": "first"})
    assert r.status_code == 201 and r.json()["builtin"] is False
    r = client.get("/api/presets/mine")
    assert r.status_code == 200 and GaitParams.model_validate(r.json()["params"]) == get_preset("turn_left")
    assert r.json()["description"] == "first"
    r = client.put("/api/presets/mine", json={"params": doc("march_in_place")})
    assert r.status_code == 200
    assert GaitParams.model_validate(client.get("/api/presets/mine").json()["params"]) == get_preset("march_in_place")
    r = client.put("/api/presets/current")  # no body: the session's current set
    assert r.status_code == 201
    assert GaitParams.model_validate(client.get("/api/presets/current").json()["params"]) == ctx.session.params
    assert client.delete("/api/presets/mine").status_code == 204
    assert client.get("/api/presets/mine").status_code == 404
    assert client.delete("/api/presets/mine").status_code == 404


def test_builtin_preset_is_readable_but_read_only(client):
    r = client.get("/api/presets/forward_walk")
    assert r.status_code == 200 and r.json()["builtin"] is True
    assert GaitParams.model_validate(r.json()["params"]) == get_preset("forward_walk")
    for resp in (client.put("/api/presets/forward_walk", json={"params": doc("turn_left")}),
                 client.delete("/api/presets/forward_walk")):
        assert resp.status_code == 409
        assert "built-in" in resp.json()["detail"] and fields(resp) == ["name"]
    assert client.get("/api/presets/forward_walk").json()["params"] == doc("forward_walk")


@pytest.mark.parametrize("name", [".hidden", "..", "a b", "x" * 65, "na%C3%AFve", "semi;colon", "-", "%2e%2e"])
def test_preset_invalid_names_are_422(client, ctx, name):
    for r in (client.get(f"/api/presets/{name}"), client.put(f"/api/presets/{name}", json={}),
              client.delete(f"/api/presets/{name}")):
        if name == "-":  # a valid name: just not there
            assert r.status_code in (201, 204, 404)
            continue
        assert r.status_code in (404, 422), (name, r.status_code)
        if r.status_code == 422:
            assert fields(r) == ["name"]


@pytest.mark.parametrize("path", ["/api/presets/..%2F..%2Fescaped", "/api/presets/%2F%2Fescaped",
                                  "/api/presets/a%2F..%2F..%2Fescaped", "/api/presets/..%5Cescaped"])
def test_preset_path_traversal_writes_nothing_outside(client, ctx, tmp_path, path):
    r = client.put(path, json={"params": doc("turn_left")})
    assert 400 <= r.status_code < 500
    assert not any(p.name.startswith("escaped") for p in tmp_path.rglob("*"))
    assert not (ctx.data_dir.parent / "escaped.json").exists()


def test_unknown_preset_is_404(client):
    for r in (client.get("/api/presets/no_such"), client.delete("/api/presets/no_such"),
              client.get("/api/export?preset=no_such")):
        assert r.status_code == 404 and fields(r) == ["name"]


def test_preset_put_bad_bodies(client):
    d = doc("forward_walk")
    d["x"]["terms"][0]["amplitude"] = 0.5
    r = client.put("/api/presets/x", json={"params": d})
    assert r.status_code == 422 and "params.x.terms.0.amplitude" in fields(r)
    r = client.put("/api/presets/x", json={"description": "d" * 501})
    assert r.status_code == 422 and fields(r) == ["description"]
    r = client.put("/api/presets/x", json={"params": doc("forward_walk"), "colour": 1})
    assert r.status_code == 422 and fields(r) == ["colour"]
    assert client.get("/api/presets/x").status_code == 404


def test_corrupt_preset_file_is_listed_as_unreadable(client, ctx):
    client.put("/api/presets/good", json={"params": doc("turn_left")})
    d = ctx.store.directory
    (d / "broken.json").write_text('{"gaitdeck": "gait-params", "schema_version": 1, "params": {"frequency": ')
    listed = {p["name"]: p for p in client.get("/api/presets").json()["presets"]}
    assert listed["good"]["readable"] is True
    assert listed["broken"]["readable"] is False and "not valid JSON" in listed["broken"]["error"]
    r = client.get("/api/presets/broken")
    assert r.status_code == 409 and "broken.json" in r.json()["detail"]
    assert client.delete("/api/presets/broken").status_code == 204  # and it can be removed


# --- export / import ------------------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["json", "yaml"])
def test_export_the_session_set(client, ctx, fmt):
    client.put("/api/params", json=doc("side_step_left"))
    r = client.get(f"/api/export?format={fmt}")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith({"json": "application/json", "yaml": "application/yaml"}[fmt])
    assert r.headers["content-disposition"] == f'attachment; filename="gaitdeck-session-v{ctx.session.state().version}.{fmt}"'
    data = json.loads(r.text) if fmt == "json" else yaml.safe_load(r.text)
    assert data["gaitdeck"] == "gait-params" and data["schema_version"] == 1 and data["units"]["frequency"] == "Hz"
    assert parse_params_document(data) == get_preset("side_step_left") == parse_params_text(r.text, fmt)


def test_export_a_preset(client):
    r = client.get("/api/export?format=yaml&preset=turn_left")
    assert r.status_code == 200 and 'filename="turn_left.yaml"' in r.headers["content-disposition"]
    assert parse_params_text(r.text, "yaml") == get_preset("turn_left")
    client.put("/api/presets/saved1", json={"params": doc("march_in_place")})
    r = client.get("/api/export?preset=saved1")
    assert r.status_code == 200 and parse_params_text(r.text, "json") == get_preset("march_in_place")


@pytest.mark.parametrize("query, status, field", [
    ("format=xml", 422, "format"), ("preset=../../x", 422, "preset"), ("format=mcap&sample_rate_hz=0", 422,
                                                                       "sample_rate_hz"),
    ("format=mcap&sample_rate_hz=nan", 422, "sample_rate_hz"),
])
def test_export_bad_requests(client, query, status, field):
    r = client.get(f"/api/export?{query}")
    assert r.status_code == status and field in fields(r)


def test_export_mcap_of_an_unreachable_set_is_422(client):
    client.put("/api/params", json=unreachable_doc())
    r = client.get("/api/export?format=mcap")
    assert r.status_code == 422 and r.json()["unreachable"]["leg"] == "right"


def csrf(client) -> dict:
    """The header a multipart upload carries (read from the page's origin, as the page would)."""
    r = client.get("/api/csrf")
    return {r.json()["header"]: r.json()["csrf_token"]}


@pytest.mark.parametrize("media", ["application/json", "application/yaml", "text/yaml"])
def test_import_raw_body(client, ctx, media):
    version = ctx.session.state().version
    fmt = "json" if media == "application/json" else "yaml"
    text = dump_params(get_preset("turn_left"), fmt)
    r = client.post("/api/import", content=text.encode(), headers={"content-type": media})
    assert r.status_code == 200, r.text
    assert GaitParams.model_validate(r.json()["params"]) == get_preset("turn_left")
    assert r.json()["applied"] is None and r.json()["saved"] is None
    assert ctx.session.state().version == version  # import alone changes nothing


@pytest.mark.parametrize("media, reason", [
    ("text/plain", "text/plain is refused"), ("application/x-www-form-urlencoded", "x-www-form-urlencoded is refused"),
    ("multipart/form-data; boundary=x", "multipart upload needs the x-gaitdeck-csrf header"),
    (None, "without a Content-Type")])
def test_bodies_a_browser_sends_cross_site_unasked_are_refused_with_415(client, ctx, media, reason):
    """text/plain, forms and multipart without the CSRF header are what a foreign page can send
    without a preflight; a body without a type is what a Blob body sends."""
    before = ctx.session.state().version
    text = dump_params(get_preset("turn_left"), "yaml").encode()
    for path in ("/api/import?apply=true&save_as=planted", "/api/analyze"):
        r = client.post(path, content=text, headers={"content-type": media} if media else {})
        assert r.status_code == 415 and r.json()["errors"][0]["field"] == "content-type", r.text
        assert reason in r.json()["detail"]
    assert ctx.session.state().version == before and client.get("/api/presets/planted").status_code == 404


def test_import_upload_apply_and_save(client, ctx):
    text = dump_params(get_preset("march_in_place"), "yaml")
    r = client.post("/api/import?apply=true&save_as=uploaded&description=from%20a%20file", headers=csrf(client),
                    files={"file": ("march.yaml", text.encode(), "application/octet-stream")})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["format"] == "yaml" and body["created"] is True and body["saved"]["name"] == "uploaded"
    assert body["applied"]["label"] == "import" and body["applied"]["error"] is None
    assert ctx.session.params == get_preset("march_in_place")
    p = client.get("/api/presets/uploaded").json()
    assert p["description"] == "from a file" and GaitParams.model_validate(p["params"]) == get_preset("march_in_place")
    # a bare set (no envelope) as JSON upload
    r = client.post("/api/import", headers=csrf(client), files={"file": ("bare.json", json.dumps(doc("turn_left")).encode())})
    assert r.status_code == 200 and r.json()["format"] == "json"


@pytest.mark.parametrize("content, media, field", [
    (b'{"frequency": 0.5,', "application/json", ""),
    (b"frequency: [1, 2\n", "application/yaml", ""),
    (b"", "application/json", ""),
    (b"just some words", "application/yaml", ""),
    (b"\xff\xfe\x00garbage", "application/octet-stream", ""),
    (b"[" * 5000 + b"]" * 5000, "application/json", ""),
    (json.dumps({**doc("forward_walk"), "frequency": 7.0}).encode(), "application/json", "frequency"),
    (json.dumps(doc("forward_walk")).replace('"stance_width": 0.18', '"stance_width": NaN').encode(),
     "application/json", "stance_width"),
    (json.dumps({"gaitdeck": "gait-params", "schema_version": 2, "params": doc("forward_walk")}).encode(),
     "application/json", "schema_version"),
    (json.dumps({"gaitdeck": "gait-params", "schema_version": 1, "params": {**doc("forward_walk"), "yaw": 3}}).encode(),
     "application/json", "params.yaw"),
])
def test_import_malformed_files_name_the_field(client, content, media, field):
    r = client.post("/api/import", content=content, headers={"content-type": media})
    assert r.status_code == 422, r.text
    assert field in fields(r)


def test_import_multipart_problems(client):
    token = csrf(client)
    r = client.post("/api/import", headers=token, files={"other": (None, b"hello")})  # a form without the file
    assert r.status_code == 422 and fields(r) == ["file"]
    r = client.post("/api/import", headers=token, files={"other": ("x.txt", b"hello")})  # another name is read
    assert r.status_code == 422 and "mapping" in r.json()["detail"]
    r = client.post("/api/import", content=b"--nope\r\n\r\n", headers={"content-type": "multipart/form-data", **token})
    assert r.status_code == 422 and fields(r) == ["file"]
    r = client.post("/api/import", headers=token, files={"file": ("x.json", b'{"frequency": "fast"}')})
    assert r.status_code == 422 and "frequency" in fields(r)


def test_import_too_large_is_413(client):
    r = client.post("/api/import", content=b" " * (2 << 20), headers={"content-type": "application/yaml"})
    assert r.status_code == 413


def test_import_save_errors(client):
    text = dump_params(get_preset("turn_left"), "json").encode()
    r = client.post("/api/import?save_as=forward_walk", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 409
    r = client.post("/api/import?save_as=..%2Fx", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422 and fields(r) == ["save_as"]


def test_errors_never_leak_nan(client):
    # an invalid request whose error text would contain a non-finite number still renders as JSON
    r = client.post("/api/ik", content=b'{"leg": "right", "position": [Infinity, 0, 0]}',
                    headers={"content-type": "application/json"})
    assert r.status_code == 422 and json.loads(r.text)


def test_framework_errors_have_the_same_shape(client):
    r = client.get("/api/no_such_endpoint")
    assert r.status_code == 404 and fields(r) == [""]
    r = client.delete("/api/params")
    assert r.status_code == 405 and fields(r) == [""]
    r = client.put("/api/params", content=b'{"frequency": "\xff"}', headers={"content-type": "application/json"})
    assert r.status_code == 400 and fields(r) == [""]


# --- PUT takes back what GET /api/params and GET /api/export give ---------------------------

def test_put_params_of_what_get_returned_with_one_field_changed(client, ctx):
    body = client.get("/api/params").json()
    body["params"]["stance_width"] = 0.21
    r = client.put("/api/params", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["version"] > body["version"] and r.json()["params"]["stance_width"] == 0.21
    assert ctx.session.params.stance_width == 0.21
    assert r.json()["name"] == body["name"] == "forward_walk"  # an edit keeps the set's name


def test_put_params_based_on_a_version_that_moved_on_is_409_and_changes_nothing(client, ctx):
    seen = client.get("/api/params").json()
    client.put("/api/params", json=doc("turn_left"))  # someone else changes the live set
    now = ctx.session.state()
    seen["params"]["stance_width"] = 0.21
    r = client.put("/api/params", json=seen)
    assert r.status_code == 409 and fields(r) == ["version"]
    assert f"changed since version {seen['version']}" in r.json()["detail"]
    assert r.json()["current_version"] == now.version
    assert ctx.session.state().version == now.version and ctx.session.params == get_preset("turn_left")
    # GET again and re-apply: accepted
    fresh = client.get("/api/params").json()
    fresh["params"]["stance_width"] = 0.21
    assert client.put("/api/params", json=fresh).status_code == 200


def test_a_comparison_change_does_not_make_the_version_stale(client, ctx):
    seen = client.get("/api/params").json()
    ctx.session.set_compare(get_preset("turn_left"), "turn_left")  # bumps the version, not the set
    assert ctx.session.state().version > seen["version"]
    seen["params"]["frequency"] = 0.7
    assert client.put("/api/params", json=seen).status_code == 200


def test_a_version_the_session_never_reached_is_409(client):
    body = client.get("/api/params").json()
    body["version"] += 1000  # e.g. from before a server restart
    r = client.put("/api/params", json=body)
    assert r.status_code == 409 and fields(r) == ["version"] and "newer than" in r.json()["detail"]


def test_put_params_envelope_without_version_or_bare_is_not_checked(client, ctx):
    client.put("/api/params", json=doc("turn_left"))
    r = client.put("/api/params", json={"params": doc("march_in_place")})
    assert r.status_code == 200 and ctx.session.params == get_preset("march_in_place")
    r = client.put("/api/params", json=doc("side_step_left"))
    assert r.status_code == 200 and r.json()["name"] == "gaitdeck-session"  # a bare set: origin unknown


@pytest.mark.parametrize("change, field", [
    (lambda b: b["params"].update(frequency=9.0), "params.frequency"),
    (lambda b: b.update(version="seven"), "version"),
    (lambda b: b.update(version=0), "version"),
    (lambda b: b.update(version=True), "version"),
    (lambda b: b.update(version=3.0), "version"),
    (lambda b: b.update(colour="blue"), "colour"),
    (lambda b: b.update(name="../up"), "name"),
    (lambda b: b.update(params=[1, 2]), "params"),
])
def test_put_params_envelope_errors_name_the_field(client, ctx, change, field):
    body = client.get("/api/params").json()
    version = ctx.session.state().version
    change(body)
    r = client.put("/api/params", json=body)
    assert r.status_code == 422 and field in fields(r), r.text
    assert ctx.session.state().version == version


def test_put_params_of_an_exported_file_makes_it_live_under_its_name(client, ctx):
    exported = client.get("/api/export?format=json&preset=turn_left").content
    r = client.put("/api/params", content=exported, headers={"content-type": "application/json"})
    assert r.status_code == 200 and ctx.session.params == get_preset("turn_left")
    assert r.json()["name"] == "turn_left"
    r = client.get("/api/export?format=yaml")
    assert f'filename="turn_left-v{ctx.session.state().version}.yaml"' in r.headers["content-disposition"]


def test_put_params_with_no_body_is_422(client):
    r = client.put("/api/params")
    assert r.status_code == 422 and fields(r) == ["params"]


@pytest.mark.parametrize("fmt, media", [("json", "application/json"), ("yaml", "application/yaml")])
def test_put_preset_accepts_the_exact_exported_file(client, ctx, fmt, media):
    client.put("/api/params", json=doc("side_step_left"))
    exported = client.get(f"/api/export?format={fmt}")
    assert exported.status_code == 200
    r = client.put("/api/presets/from_export", content=exported.content, headers={"content-type": media})
    assert r.status_code == 201, r.text
    saved = client.get("/api/presets/from_export").json()
    assert GaitParams.model_validate(saved["params"]) == get_preset("side_step_left")
    # and today's envelope still works, replacing it (200)
    r = client.put("/api/presets/from_export", json={"params": doc("turn_left"), "description": "left"})
    assert r.status_code == 200 and ctx.store.params("from_export") == get_preset("turn_left")


def test_put_preset_of_an_exported_file_with_a_bad_field_names_it(client, ctx):
    text = client.get("/api/export?format=yaml").text.replace("frequency: 0.666667", "frequency: 9.0")
    assert "frequency: 9.0" in text
    r = client.put("/api/presets/too_fast", content=text, headers={"content-type": "application/yaml"})
    assert r.status_code == 422 and fields(r) == ["params.frequency"]
    r = client.put("/api/presets/broken", content=b"gaitdeck: [unclosed", headers={"content-type": "application/yaml"})
    assert r.status_code == 422 and "not valid" in r.json()["detail"]
    assert "too_fast" not in ctx.store.names() and "broken" not in ctx.store.names()


def test_put_preset_of_the_live_set_names_the_live_set(client, ctx):
    assert client.put("/api/presets/tuned", json={"description": "mine"}).status_code == 201
    assert client.get("/api/params").json()["name"] == "tuned"
    r = client.get("/api/export?format=json")
    assert f'filename="tuned-v{ctx.session.state().version}.json"' in r.headers["content-disposition"]
    # a set given in the body is saved without touching the live set's name
    client.put("/api/presets/other", json={"params": doc("turn_left")})
    assert client.get("/api/params").json()["name"] == "tuned"


def test_import_and_apply_names_the_live_set_after_the_file(client, ctx):
    text = dump_params(get_preset("turn_left"), "yaml", "left_turn")
    r = client.post("/api/import?apply=true", content=text, headers={"content-type": "application/yaml"})
    assert r.status_code == 200 and r.json()["applied"]["name"] == "left_turn"
    bare = json.dumps(doc("march_in_place"))
    r = client.post("/api/import?apply=true", headers=csrf(client), files={"file": ("my march.json", bare, "application/json")})
    assert r.status_code == 200 and r.json()["applied"]["name"] == "my_march"

# --- robot-aware bounds ------------------------------------------------------------------------------

def test_bounds_of_the_live_set_are_the_robots_reach(client, ctx):
    from gaitdeck.gait.bounds import stance_bounds

    r = client.get("/api/bounds")
    assert r.status_code == 200
    body = r.json()
    assert body["profile"] == "CHARLI-2" and body["version"] == ctx.session.state().version
    hip = body["bounds"]["hip_height"]
    expected = stance_bounds(ctx.session.params, ctx.profile)["hip_height"]
    assert hip["minimum"] == pytest.approx(expected.minimum) and hip["maximum"] == pytest.approx(expected.maximum)
    assert hip["maximum"] < ctx.profile.leg_length_m < hip["schema_maximum"] == 1.5
    assert "straight" in hip["max_reason"] and "knee" in hip["min_reason"]
    assert set(body["bounds"]) == {"hip_height", "stance_width", "x_offset", "torso_pitch"}
    spec = client.get("/openapi.json").json()
    assert {"get", "post"} <= set(spec["paths"]["/api/bounds"])
    props = spec["components"]["schemas"]["FieldBoundOut"]["properties"]
    assert {"minimum", "maximum", "min_reason", "max_reason", "schema_minimum", "schema_maximum"} <= set(props)


def test_bounds_of_a_posted_set_follow_its_stance_and_leave_the_session_alone(client, ctx):
    version = ctx.session.state().version
    wide = doc("forward_walk") | {"stance_width": 0.4}
    r = client.post("/api/bounds", json=wide)
    assert r.status_code == 200 and r.json()["version"] is None
    live = client.get("/api/bounds").json()["bounds"]["hip_height"]["maximum"]
    assert r.json()["bounds"]["hip_height"]["maximum"] < live  # feet further out: a lower straight-leg hip
    assert ctx.session.state().version == version
    bad = client.post("/api/bounds", json=doc("forward_walk") | {"stance_width": "wide"})
    assert bad.status_code == 422 and "stance_width" in fields(bad)


def test_every_yaml_request_body_is_described_by_the_document_it_carries(client):
    """A YAML body's schema is that of the parsed document (OpenAPI's rule for any media type),
    so a generated client knows its fields: the file GET /api/export?format=yaml writes fits it
    and a list does not."""
    spec = client.get("/openapi.json").json()
    yaml_bodies = {(path, method): op["requestBody"]["content"]["application/yaml"]["schema"]
                   for path, ops in spec["paths"].items() for method, op in ops.items()
                   if "application/yaml" in op.get("requestBody", {}).get("content", {})}
    assert {("/api/params", "put"), ("/api/presets/{name}", "put"), ("/api/import", "post"),
            ("/api/analyze", "post")} <= set(yaml_bodies)
    exported = yaml.safe_load(client.get("/api/export?format=yaml").content)
    validator_of = jsonschema_validator(spec)
    for where, schema in yaml_bodies.items():
        assert schema.get("type") != "string", where
        assert validator_of(schema).is_valid(exported), where
        assert validator_of(schema).is_valid(exported["params"]), where  # a bare set
        assert not validator_of(schema).is_valid([exported]), where


def jsonschema_validator(spec: dict):
    """A validator of a schema inside ``spec`` (its #/components references resolved there)."""
    import jsonschema

    def of(schema: dict):
        return jsonschema.Draft202012Validator({**schema, "components": spec["components"]})
    return of


def test_a_robot_profile_from_its_urdf(client):
    """POST /api/profile/import: the legs found, the kinematics path, and a profile that loads;
    a bad file is 422 naming the joint, a xacro is refused (it would run), a form is 415."""
    from gaitdeck.kinematics.profile import profile_from_dict

    from ..kinematics.urdf_robots import Variant, humanoid_urdf

    text = humanoid_urdf(Variant(seed=2, rotated_frames=True, arms_and_head=True, ankle_gap_m=0.01))
    r = client.post("/api/profile/import?filename=bot.urdf", content=text, headers={"content-type": "application/xml"})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["legs"]["right"]["knee"] == "r_knee" and doc["kinematics"] == "numerical"
    assert doc["profile_file"] == "bot.yaml" and any("servo_map" in a for a in doc["assumed"])
    profile = profile_from_dict(yaml.safe_load(doc["profile_yaml"]))
    assert profile.name == "testbot" and profile.ik_solver == "numerical"
    bad = client.post("/api/profile/import", content=humanoid_urdf(Variant(continuous=("knee",))),
                      headers={"content-type": "text/xml"})
    assert bad.status_code == 422 and bad.json()["errors"][0]["field"] == "joint r_knee.limit"
    xacro = client.post("/api/profile/import?filename=bot.urdf.xacro", content=text,
                        headers={"content-type": "application/xml"})
    assert xacro.status_code == 422 and "xacro" in xacro.json()["errors"][0]["reason"]
    form = client.post("/api/profile/import", content=text, headers={"content-type": "text/plain"})
    assert form.status_code == 415
    big = client.post("/api/profile/import", content=b"<robot>" + b" " * (1 << 20) + b"</robot>",
                      headers={"content-type": "application/xml"})
    assert big.status_code == 413
