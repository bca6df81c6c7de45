"""Export: JSON / YAML parameter files and the MCAP of an analysed cycle, read back with the
``mcap`` reader (every channel decodes and matches its JSON schema; Foxglove schema names;
the joint trajectories equal POST /api/analyze's)."""

from __future__ import annotations

import io
import json
from collections import defaultdict

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.params_io import parse_params_document, parse_params_text
from gaitdeck.gait.presets import get_preset
from gaitdeck.kinematics.profile import JOINTS, LEGS
from gaitdeck.server.export import TOPICS, export_params, leg_frame_names, mcap_bytes
from gaitdeck.server.main import build

from .conftest import served_client

FOXGLOVE = {"/tf": "foxglove.FrameTransform", "/scene/footprints": "foxglove.SceneUpdate",
            "/scene/paths": "foxglove.SceneUpdate", "/scene/support": "foxglove.SceneUpdate"}


@pytest.fixture
def client(tmp_path):
    app, ctx = build("127.0.0.1", None, str(tmp_path / "data"), dashboard=False)
    with served_client(app, ctx) as c:
        yield c
    ctx.session.close()


def read_mcap(data: bytes):
    """{topic: [(log_time, publish_time, message)]}, {topic: schema}, {topic: channel}, metadata."""
    reader = make_reader(io.BytesIO(data))
    messages, schemas, channels = defaultdict(list), {}, {}
    for schema, channel, message in reader.iter_messages():
        messages[channel.topic].append((message.log_time, message.publish_time, json.loads(message.data)))
        schemas[channel.topic] = schema
        channels[channel.topic] = channel
    metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return messages, schemas, channels, metadata


@pytest.fixture(scope="module")
def cycle():
    result = analyze(get_preset("turn_left"))
    return result, read_mcap(mcap_bytes(result, "turn_left"))


def test_every_channel_decodes_against_its_schema(cycle):
    result, (messages, schemas, channels, metadata) = cycle
    assert set(messages) == set(TOPICS)
    for topic, items in messages.items():
        schema, channel = schemas[topic], channels[topic]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        assert schema.name == TOPICS[topic]
        js = json.loads(schema.data)
        assert js["title"] == schema.name
        jsonschema.Draft202012Validator.check_schema(js)
        validator = jsonschema.Draft202012Validator(js)
        for _, _, msg in items:
            validator.validate(msg)
    assert metadata["gaitdeck"]["profile"] == "CHARLI-2" and metadata["gaitdeck"]["name"] == "turn_left"
    assert int(metadata["gaitdeck"]["samples"]) == result.summary.samples


def test_foxglove_schema_names(cycle):
    _, (_, schemas, _, _) = cycle
    for topic, name in FOXGLOVE.items():
        assert schemas[topic].name == name


def test_timestamps_are_the_sample_times_in_ns(cycle):
    result, (messages, _, _, _) = cycle
    ns = [int(round(t * 1e9)) for t in result.time_s]
    for topic in ("/gaitdeck/joints", "/gaitdeck/torques", "/gaitdeck/balance", "/scene/support"):
        assert [lt for lt, _, _ in messages[topic]] == ns
        assert [pt for _, pt, _ in messages[topic]] == ns
    for topic in ("/gaitdeck/params", "/gaitdeck/summary", "/scene/footprints", "/scene/paths"):
        assert [lt for lt, _, _ in messages[topic]] == [0]
    for _, _, msg in messages["/gaitdeck/joints"]:
        assert msg["time_s"] in result.time_s


def test_frame_transforms_are_the_dh_frames_in_the_world(cycle):
    result, (messages, _, _, _) = cycle
    n = result.summary.samples
    tf = messages["/tf"]
    assert len(tf) == n * (1 + 2 * 8)
    frames = result.link_frames_in_world()
    index = {name: (li, k) for li, leg in enumerate(LEGS) for k, name in enumerate(leg_frame_names(leg))}
    assert set(index) == {f"{leg}_dh{i}" for leg in LEGS for i in range(7)} | {"right_foot", "left_foot"}
    sample = {int(round(t * 1e9)): i for i, t in enumerate(result.time_s)}
    seen = defaultdict(int)
    for log_time, _, m in tf:
        assert m["parent_frame_id"] == "world"
        assert m["timestamp"]["sec"] * 10**9 + m["timestamp"]["nsec"] == log_time
        i = sample[log_time]
        q = np.array([m["rotation"][k] for k in "xyzw"])
        assert abs(np.linalg.norm(q) - 1) < 1e-9
        x, y, z, w = q
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        p = np.array([m["translation"][k] for k in "xyz"])
        if m["child_frame_id"] == "pelvis":
            T = result.pelvis_in_world[i]
        else:
            li, k = index[m["child_frame_id"]]
            T = frames[li, i, k]
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-9)
        np.testing.assert_allclose(p, T[:3, 3], atol=1e-12)
        seen[m["child_frame_id"]] += 1
    assert set(seen.values()) == {n} and len(seen) == 17
    # the foot frame is where the footprints are: on the ground while the foot is down
    feet = [m for _, _, m in tf if m["child_frame_id"] == "right_foot"]
    down = [feet[i]["translation"]["z"] for i in range(n) if result.contact[0, i]]
    assert max(abs(z) for z in down) < 1e-9


def test_scene_entities(cycle):
    result, (messages, _, _, _) = cycle
    (_, _, footprints), = messages["/scene/footprints"]
    assert len(footprints["entities"]) == len(result.footprints)
    for e, fp in zip(footprints["entities"], result.footprints):
        assert e["frame_id"] == "world" and e["id"].endswith(fp.leg)
        line = e["lines"][0]
        assert line["type"] == 1 and len(line["points"]) == 4  # LINE_LOOP of the sole's corners
        np.testing.assert_allclose([[p["x"], p["y"]] for p in line["points"]], fp.corners, atol=1e-12)
    (_, _, paths), = messages["/scene/paths"]
    by_id = {e["id"]: e for e in paths["entities"]}
    assert set(by_id) == {"com_path", "com_ground_path", "zmp_lipm_path", "zmp_multimass_path", "zmp_exact_path"}
    np.testing.assert_allclose([[p[k] for k in "xyz"] for p in by_id["com_path"]["lines"][0]["points"]], result.com)
    np.testing.assert_allclose([[p["x"], p["y"]] for p in by_id["zmp_exact_path"]["lines"][0]["points"]],
                               result.zmp_exact)
    support = messages["/scene/support"]
    assert len(support) == result.summary.samples
    for i, (_, _, msg) in enumerate(support):
        poly = next(e for e in msg["entities"] if e["id"] == "support_polygon")["lines"][0]["points"]
        hull = result.support_hull[i]
        hull = hull[np.all(np.isfinite(hull), axis=1)]
        np.testing.assert_allclose([[p["x"], p["y"]] for p in poly], hull, atol=1e-12)


def test_plain_channels_hold_the_result(cycle):
    result, (messages, _, _, _) = cycle
    (_, _, params), = messages["/gaitdeck/params"]
    assert parse_params_document(params) == result.params and params["units"]["frequency"] == "Hz"
    (_, _, summary), = messages["/gaitdeck/summary"]
    ref = result.to_dict(arrays=False)
    assert summary["summary"] == ref["summary"] and summary["warnings"] == ref["warnings"]
    assert summary["energy"] == ref["energy"]
    joints = messages["/gaitdeck/joints"]
    q = np.array([[[m["position_rad"][leg][j] for j in JOINTS] for _, _, m in joints] for leg in LEGS])
    np.testing.assert_array_equal(q, result.joint_angles)
    tau = np.array([[[m["torque_nm"][leg][j] for j in JOINTS] for _, _, m in messages["/gaitdeck/torques"]]
                    for leg in LEGS])
    np.testing.assert_array_equal(tau, result.joint_torques)
    balance = [m for _, _, m in messages["/gaitdeck/balance"]]
    np.testing.assert_array_equal([[b["com_m"][k] for k in "xyz"] for b in balance], result.com)
    np.testing.assert_array_equal([b["margin_m"]["multimass"] for b in balance], result.margin_multimass)
    assert [b["contact"]["left"] for b in balance] == result.contact[1].tolist()


def test_mcap_from_the_api_equals_post_analyze(client):
    client.put("/api/params", json=get_preset("side_step_left").model_dump(mode="json"))
    r = client.get("/api/export?format=mcap&sample_rate_hz=80")
    assert r.status_code == 200 and r.headers["content-type"] == "application/octet-stream"
    version = client.get("/api/params").json()["version"]
    assert r.headers["content-disposition"] == f'attachment; filename="gaitdeck-session-v{version}.mcap"'
    messages, schemas, _, _ = read_mcap(r.content)
    analysed = client.post("/api/analyze?sample_rate_hz=80").json()
    joints = messages["/gaitdeck/joints"]
    assert len(joints) == len(analysed["time_s"])
    q = [[[m["position_rad"][leg][j] for j in JOINTS] for _, _, m in joints] for leg in LEGS]
    assert q == analysed["joint_angles"]  # exactly the same numbers
    assert [m["time_s"] for _, _, m in joints] == analysed["time_s"]
    dq = [[[m["velocity_rad_s"][leg][j] for j in JOINTS] for _, _, m in joints] for leg in LEGS]
    assert dq == analysed["joint_velocities"]
    for topic, name in FOXGLOVE.items():
        assert schemas[topic].name == name


def test_mcap_of_a_preset(client):
    client.put("/api/presets/mine", json={"params": get_preset("march_in_place").model_dump(mode="json")})
    r = client.get("/api/export?format=mcap&preset=mine")
    assert r.status_code == 200 and 'filename="mine.mcap"' in r.headers["content-disposition"]
    messages, _, _, _ = read_mcap(r.content)
    (_, _, params), = messages["/gaitdeck/params"]
    assert params["name"] == "mine" and parse_params_document(params) == get_preset("march_in_place")


@pytest.mark.parametrize("fmt", ["json", "yaml"])
def test_parameter_files(fmt):
    out = export_params(get_preset("turn_left"), fmt, "t")
    assert out.filename == f"t.{fmt}" and out.media_type.endswith(fmt)
    assert parse_params_text(out.content.decode(), fmt) == get_preset("turn_left")
    with pytest.raises(ValueError):
        export_params(get_preset("turn_left"), "mcap")
