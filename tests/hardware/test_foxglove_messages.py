"""Foxglove's messages as JSON (hardware/foxglove_messages.py)."""

import jsonschema
import numpy as np
import pytest

from gaitdeck.hardware.foxglove_messages import FRAME_TRANSFORM_SCHEMA, frame_transform, timestamp


@pytest.mark.parametrize("ns", [0, 999_999_999, 1_000_000_000, 1_734_500_000_123_456_789])
def test_a_timestamp_splits_nanoseconds_into_seconds_and_the_rest(ns):
    t = timestamp(ns)
    assert t["sec"] * 1_000_000_000 + t["nsec"] == ns and 0 <= t["nsec"] < 1_000_000_000


def test_a_frame_transform_matches_its_schema_with_numpy_input():
    q = np.array([0.0, 0.0, np.sin(0.3), np.cos(0.3)])
    msg = frame_transform(1_500_000_000, "world", "torso", np.array([0.1, -0.2, 0.6]), q)
    jsonschema.Draft202012Validator(FRAME_TRANSFORM_SCHEMA).validate(msg)
    assert msg["timestamp"] == {"sec": 1, "nsec": 500_000_000}
    assert (msg["parent_frame_id"], msg["child_frame_id"]) == ("world", "torso")
    assert msg["translation"] == {"x": 0.1, "y": -0.2, "z": 0.6}
    assert msg["rotation"] == {"x": 0.0, "y": 0.0, "z": pytest.approx(np.sin(0.3)), "w": pytest.approx(np.cos(0.3))}
    assert all(type(v) is float for part in ("translation", "rotation") for v in msg[part].values())
