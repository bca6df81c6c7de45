"""Every endpoint's body is bounded and parsed with limits: the hostile documents that used to
exhaust memory or answer 500 get a 4xx naming the field, and the live set stays as it was."""

from __future__ import annotations

import re

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.server.limits import MAX_BODY_BYTES


LAUGHS = "".join(f"{c}: &{c} [{', '.join(['*' + p] * 9) if p else ', '.join(['lol'] * 9)}]\n"
                 for p, c in zip([""] + list("abcdefgh"), "abcdefghi"))


def live(client) -> dict:
    return client.get("/api/params").json()["params"]


@pytest.mark.parametrize("path", ["/api/analyze", "/api/import?apply=true&save_as=bomb"])
def test_a_yaml_alias_bomb_is_refused_with_a_short_answer(client, path):
    before = live(client)
    text = LAUGHS + "gaitdeck: gait-params\nschema_version: *i\nparams: {}\n"
    r = client.post(path, content=text.encode(), headers={"content-type": "application/yaml"})
    assert r.status_code == 422 and len(r.content) < 500
    assert re.search(r"more than 50 aliases|expands to more than", r.json()["detail"])
    assert live(client) == before
    assert client.get("/api/presets/bomb").status_code == 404


def test_a_huge_integer_is_a_422_naming_the_field(client):
    body = b'{"frequency": ' + b"9" * 4301 + b"}"
    for media in ("application/yaml", "application/json"):
        r = client.post("/api/analyze", content=body, headers={"content-type": media})
        assert r.status_code == 422, media
        assert r.json()["errors"] == [{"field": "frequency", "reason": "an integer of 4301 digits (at most 30)"}]


def test_a_key_given_twice_is_refused_not_resolved_to_the_last(client):
    before = live(client)
    doc = get_preset("march_in_place").model_dump_json()
    twice = doc[:-1] + ', "frequency": 1.9}'
    r = client.put("/api/params", content=twice.encode(), headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "frequency" and "appears twice" in r.json()["errors"][0]["reason"]
    assert live(client) == before


def test_a_body_over_the_limit_is_a_413_before_it_is_read(client):
    before = live(client)
    big = b" " * (MAX_BODY_BYTES + 1)
    r = client.put("/api/params", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and f"at most {MAX_BODY_BYTES}" in r.json()["detail"]

    def chunks():  # no Content-Length: counted as it comes
        for _ in range(3):
            yield b" " * (MAX_BODY_BYTES // 2)

    r = client.post("/api/analyze", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413 and "more than" in r.json()["detail"]
    assert live(client) == before


def test_deep_json_is_refused_and_ordinary_bodies_pass(client):
    r = client.post("/api/analyze", content=b"[" * 5000 + b"]" * 5000, headers={"content-type": "application/json"})
    assert r.status_code == 422 and "deeper than" in r.json()["detail"]
    r = client.put("/api/params", json=get_preset("forward_walk").model_dump(mode="json"))
    assert r.status_code == 200
    assert live(client) == get_preset("forward_walk").model_dump(mode="json")
