"""hardware/telemetry_sample.py: the one shape of a telemetry sample, against a hand-written
schema, the engine's own samples and the dashboard's check of a remote bridge's samples."""

from __future__ import annotations

import json

import jsonschema
import numpy as np

from gaitdeck.gait.jsonable import to_jsonable
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.engine import Engine, EngineConfig, StagedSet
from gaitdeck.hardware.telemetry_sample import FIELDS, SHAPES, TELEMETRY_SCHEMA
from gaitdeck.hardware.replies import sample_problem
from tests.support.ideal_backend import IdealBackend

_ARRAY = {"type": ["array", "null"], "items": {"type": ["number", "null", "array"]}}
#: the MCAP schema written out by hand
EXPECTED_PROPERTIES = {
    "t": {"type": "number", "description": "engine time [s]"}, "tick": {"type": "integer"},
    "seq": {"type": "integer"}, "state": {"type": "string"}, "phase": {"type": "number", "description": "[cycles]"},
    "applied_version": {"type": ["string", "null"]}, "ramp": {"type": ["object", "null"]},
    "goal_rad": _ARRAY, "measured_rad": _ARRAY, "current_a": _ARRAY, "gyro_rad_s": _ARRAY, "accel_m_s2": _ARRAY,
    "torso_quat_wxyz": _ARRAY, "torso_position_m": _ARRAY, "cop_m": _ARRAY, "foot_force_n": _ARRAY,
    "fallen": {"type": "boolean"}, "late_ms": {"type": "number"}, "compute_ms": {"type": "number"},
}


def test_the_schema_is_the_hand_written_one():
    assert TELEMETRY_SCHEMA["title"] == "gaitdeck.RobotTelemetry" and TELEMETRY_SCHEMA["type"] == "object"
    assert TELEMETRY_SCHEMA["properties"] == EXPECTED_PROPERTIES
    assert SHAPES == {"goal_rad": (2, 6), "measured_rad": (2, 6), "current_a": (2, 6), "gyro_rad_s": (3,),
                      "accel_m_s2": (3,), "torso_quat_wxyz": (4,), "torso_position_m": (3,), "cop_m": (2,),
                      "foot_force_n": (2,)}


def engine_samples(profile, ticks: int = 60) -> list[dict]:
    t = [0.0]
    engine = Engine(IdealBackend(), profile, StagedSet.of(get_preset("march_in_place"), "init"),
                    EngineConfig(entry_cycles=0.0), clock=lambda: t[0])
    engine.open()
    engine.submit("stage", staged=StagedSet.of(get_preset("forward_walk"), "v1"))
    engine.submit("start")
    for _ in range(ticks):
        t[0] += 0.01
        engine.heartbeat()
        engine.tick()
    return engine.samples_since(0)


def test_the_engine_sends_every_field_in_its_shape(profile):
    samples = engine_samples(profile)
    assert samples[-1]["ramp"] is not None  # ramping in: the ramp's fields are sent
    for s in samples:
        assert tuple(s) == FIELDS
        for key, shape in SHAPES.items():
            assert s[key] is None or np.shape(s[key]) == shape, key
    assert [s["seq"] for s in samples] == list(range(1, len(samples) + 1))
    assert set(samples[-1]["ramp"]) == {"kind", "version", "progress"}


def test_what_the_engine_sends_meets_the_schema_and_the_dashboards_check(profile):
    for s in engine_samples(profile, 20):
        wire = json.loads(json.dumps(to_jsonable(s)))
        jsonschema.validate(wire, TELEMETRY_SCHEMA)
        assert sample_problem(wire) is None


def test_a_client_refuses_a_sample_off_the_shape_naming_the_field(profile):
    wire = json.loads(json.dumps(to_jsonable(engine_samples(profile, 2)[-1])))
    for key, shape in SHAPES.items():
        bad = {**wire, key: [0.0] * (shape[0] + 1)}
        assert sample_problem(bad).startswith(f"{key}: List should have at most {shape[0]} items"), key
        assert sample_problem({**wire, key: "none"}).startswith(f"{key}: "), key
        assert sample_problem({**wire, key: None}) is None  # not measured
