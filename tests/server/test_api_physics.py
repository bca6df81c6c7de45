"""POST /api/simulate and GET /api/physics over the real app with its real physics worker
(one spawned process for the module), and without it (503)."""

from __future__ import annotations

import pytest

from gaitdeck.gait.presets import get_preset

from .conftest import served_client


@pytest.fixture(scope="module")
def physics_client(tmp_path_factory):
    from gaitdeck.server.main import build

    app, ctx = build("127.0.0.1", None, str(tmp_path_factory.mktemp("data")), dashboard=False, physics=True)
    try:
        with served_client(app, ctx) as c:
            yield c, ctx
    finally:
        ctx.physics.close()
        ctx.session.close()


def test_simulate_a_set_from_the_body(physics_client):
    c, _ = physics_client
    r = c.post("/api/simulate", json={"params": get_preset("forward_walk").model_dump(mode="json"), "walk_s": 3})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["session_version"] is None and doc["robustness"] is None and doc["gate"] is None
    assert doc["verdict"]["value"] is None and doc["result"]["walked"] is True
    assert doc["result"]["simulated_s"] == pytest.approx(doc["result"]["walk_started_s"] + 3.0, abs=0.011)
    assert doc["result"]["comparison"]["closest_zmp"] in ("multimass", "lipm", "exact")


def test_simulate_the_session_set_with_the_disturbance_set(physics_client):
    c, ctx = physics_client
    r = c.post("/api/simulate", json={"walk_s": 2, "robustness": True})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["session_version"] == ctx.session.state().version
    assert doc["verdict"]["value"] in ("walks_robustly", "marginal", "falls")
    assert doc["robustness"]["total"] == 11 and doc["gate"]["policy"] == "physics"
    assert doc["agree"] in ("agree", "disagree")


def test_a_bare_set_is_simulated_too(physics_client):
    c, _ = physics_client
    r = c.post("/api/simulate", json=get_preset("march_in_place").model_dump(mode="json"))
    assert r.status_code == 200 and r.json()["result"]["planned_distance_m"] == pytest.approx(0.0, abs=0.01)


@pytest.mark.parametrize("body, field", [({"walk_s": 0}, "walk_s"), ({"walk_s": 61}, "walk_s"),
                                         ({"walk_s": "nan"}, "walk_s"), ({"robustness": "maybe"}, "robustness")])
def test_bad_simulate_requests_name_the_field(physics_client, body, field):
    c, _ = physics_client
    r = c.post("/api/simulate", json=body)
    assert r.status_code == 422 and field in [e["field"] for e in r.json()["errors"]], r.text


def test_the_session_set_is_walked_after_every_change(physics_client):
    c, ctx = physics_client
    r = c.put("/api/params", json=get_preset("turn_left").model_dump(mode="json"))
    assert r.status_code == 200, r.text
    version = r.json()["version"]
    r = c.get("/api/physics", params={"version": version, "wait_s": 30, "stage": 1})
    assert r.status_code == 200
    state = r.json()
    assert state["version"] == version and state["status"] in ("stage2", "done") and state["report"]
    assert state["latency_ms"]["stage1"] > 0
    r = c.get("/api/physics", params={"version": version, "wait_s": 30})
    assert r.json()["status"] == "done" and r.json()["report"]["robustness"]["total"] == 11


@pytest.mark.parametrize("query, field", [({"wait_s": 31}, "wait_s"), ({"stage": 3}, "stage"),
                                          ({"version": -1}, "version")])
def test_bad_physics_queries_name_the_field(physics_client, query, field):
    c, _ = physics_client
    r = c.get("/api/physics", params=query)
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == field


def test_without_the_worker_physics_is_a_conflict(client):
    for r in (client.post("/api/simulate", json={}), client.get("/api/physics")):
        assert r.status_code == 409 and r.json()["kind"] == "physics_off" and "physics is off" in r.json()["detail"]
