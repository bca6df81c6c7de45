"""Telemetry recorded to MCAP (hardware/recording.py), read back with the official mcap reader."""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import jsonschema
import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.engine import Engine, EngineConfig, StagedSet
from gaitdeck.hardware.recording import FALLBACK_CHUNK_BYTES, TOPICS, TelemetryRecorder

from tests.support.ideal_backend import IdealBackend

SCHEMA_NAMES = {"/robot/telemetry": "gaitdeck.RobotTelemetry", "/robot/events": "gaitdeck.RobotEvent",
                "/robot/pushes": "gaitdeck.RobotPush", "/robot/torso": "foxglove.FrameTransform"}


def read_all(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(schema.name, channel.topic, msg, json.loads(msg.data)) for schema, channel, msg in
                    reader.iter_messages(log_time_order=False)]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return summary, messages, metadata


def sample(i, torso=True):
    s = {"t": 0.01 * i, "tick": i, "seq": i, "state": "walking", "phase": 0.0066 * i, "applied_version": "v1",
         "ramp": None, "goal_rad": np.full((2, 6), 0.1 * i), "measured_rad": np.full((2, 6), np.nan),
         "current_a": np.zeros((2, 6)), "gyro_rad_s": np.array([0.0, 0.1, 0.0]), "accel_m_s2": None,
         "cop_m": None, "foot_force_n": None, "fallen": False, "late_ms": 0.05, "compute_ms": 0.4}
    if torso:
        s["torso_position_m"] = np.array([0.01 * i, 0.0, 0.6])
        s["torso_quat_wxyz"] = np.array([1.0, 0.0, 0.0, 0.0])
    return s


def test_channels_schemas_and_every_message_decodes(tmp_path):
    path = tmp_path / "rec" / "session.mcap"
    rec = TelemetryRecorder(path, metadata={"bridge": "0.4", "rate_hz": 100.0})
    rec.add_event({"event": "standing", "time_s": 0.0, "state": "standing", "reason": "opened"})
    for i in range(50):
        rec.add_sample(sample(i))
    rec.add_sample(sample(50, torso=False))  # no torso pose: no transform
    rec.add_event({"event": "applied", "time_s": 0.3, "state": "walking", "version": "v1"})
    rec.add_push("v1", get_preset("forward_walk").model_dump(mode="json"), {"accepted": True, "reasons": []})
    assert rec.finish() == path
    assert rec.messages == 2 + 51 + 50 + 1
    summary, messages, metadata = read_all(path)
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(TOPICS) == set(SCHEMA_NAMES)
    for topic, channel in channels.items():
        schema = summary.schemas[channel.schema_id]
        assert schema.name == SCHEMA_NAMES[topic] and schema.encoding == "jsonschema"
        assert channel.message_encoding == "json"
        assert json.loads(schema.data)["title"] == SCHEMA_NAMES[topic]
    validators = {topic: jsonschema.Draft202012Validator(json.loads(summary.schemas[c.schema_id].data))
                  for topic, c in channels.items()}
    counts = {channels_topic: 0 for channels_topic in TOPICS}
    for _, topic, _, doc in messages:
        validators[topic].validate(doc)  # Foxglove reads the torso transform by its schema's shape
        counts[topic] += 1
    assert counts == {"/robot/telemetry": 51, "/robot/events": 2, "/robot/pushes": 1, "/robot/torso": 50}
    assert metadata == {"gaitdeck": {"bridge": "0.4", "rate_hz": "100.0"}}

    telemetry = [(m, d) for _, t, m, d in messages if t == "/robot/telemetry"]
    assert [d["tick"] for _, d in telemetry] == list(range(51))
    assert [m.sequence for m, _ in telemetry] == list(range(51))
    assert telemetry[3][1]["goal_rad"] == [[pytest.approx(0.3)] * 6] * 2
    assert telemetry[3][1]["measured_rad"] == [[None] * 6] * 2  # NaN (not read) is null in JSON
    # log times follow engine time: 10 ms apart
    dt_ns = np.diff([m.log_time for m, _ in telemetry])
    assert np.all(np.abs(dt_ns - 10_000_000) <= 1)
    torso = [(m, d) for _, t, m, d in messages if t == "/robot/torso"]
    assert torso[7][1]["translation"] == {"x": pytest.approx(0.07), "y": 0.0, "z": 0.6}
    assert torso[7][1]["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    assert torso[7][1]["parent_frame_id"] == "world" and torso[7][1]["child_frame_id"] == "torso"
    assert torso[7][0].log_time == telemetry[7][0].log_time
    ts = torso[7][1]["timestamp"]
    assert ts["sec"] * 1_000_000_000 + ts["nsec"] == torso[7][0].log_time
    events = [(m, d) for _, t, m, d in messages if t == "/robot/events"]
    assert [d["event"] for _, d in events] == ["standing", "applied"]
    assert events[1][0].log_time == telemetry[30][0].log_time  # on the same time line as the samples
    push = [d for _, t, _, d in messages if t == "/robot/pushes"][0]
    assert push["version"] == "v1" and push["verdict"]["accepted"] and push["params"]["frequency"] == 0.666667


def test_finish_is_idempotent_and_later_messages_are_dropped(tmp_path):
    rec = TelemetryRecorder(tmp_path / "a.mcap")
    rec.add_sample(sample(0))
    rec.finish()
    rec.finish()
    rec.add_sample(sample(1))
    rec.add_event({"event": "late", "time_s": 1.0, "state": "standing"})
    _, messages, _ = read_all(tmp_path / "a.mcap")
    assert len(messages) == 2  # the sample and its transform


def test_thread_safe_adds(tmp_path):
    rec = TelemetryRecorder(tmp_path / "t.mcap")

    def writer(k):
        for i in range(200):
            rec.add_event({"event": f"e{k}", "time_s": i * 0.01, "state": "walking", "i": i})

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    rec.finish()
    _, messages, _ = read_all(tmp_path / "t.mcap")
    assert len(messages) == 800
    assert sorted(m.sequence for _, _, m, _ in messages) == list(range(800))


def test_recording_an_engine_session(tmp_path, profile):
    """The engine's own samples and events, as the bridge records them."""
    rec = TelemetryRecorder(tmp_path / "engine.mcap")
    t = [0.0]
    engine = Engine(IdealBackend(), profile, StagedSet.of(get_preset("march_in_place"), "init"), EngineConfig(entry_cycles=0.0),
                    on_event=rec.add_event, clock=lambda: t[0])
    engine.open()
    engine.submit("stage", staged=StagedSet.of(get_preset("forward_walk"), "v1"))
    engine.submit("start")
    seq = 0
    for _ in range(120):
        t[0] += 0.01
        engine.heartbeat()
        engine.tick()
        for s in engine.samples_since(seq):
            rec.add_sample(s)
            seq = s["seq"]
    rec.finish()
    _, messages, _ = read_all(tmp_path / "engine.mcap")
    telemetry = [d for _, topic, _, d in messages if topic == "/robot/telemetry"]
    assert len(telemetry) == 120
    assert [d["state"] for d in telemetry][-1] == "walking"
    np.testing.assert_allclose(np.array(telemetry[-1]["goal_rad"]), engine.goal, atol=1e-15)
    assert {d["event"] for _, topic, _, d in messages if topic == "/robot/events"} >= {"standing", "walking", "applying"}


def test_a_recording_cut_short_is_readable_up_to_its_last_chunk(tmp_path):
    """A killed bridge never writes the summary: the messages of the chunks already on disk
    are still read in file order (the seeking reader needs the footer)."""
    rec = TelemetryRecorder(tmp_path / "cut.mcap")
    rng = np.random.default_rng(3)
    for i in range(3000):  # faster than real time: chunks end by size (CHUNK_BYTES)
        s = sample(i)
        s["goal_rad"] = rng.random((2, 6))
        rec.add_sample(s)
    shutil.copy(rec.path, tmp_path / "copy.mcap")  # the file as a kill would leave it
    rec.finish()
    read = 0
    with open(tmp_path / "copy.mcap", "rb") as f:
        try:
            for _, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                json.loads(msg.data)
                read += 1
        except Exception:  # noqa: BLE001 - the truncated tail
            pass
    assert read > 1000


WRITER = """
import sys, time
import numpy as np
from gaitdeck.hardware.recording import TelemetryRecorder
rec = TelemetryRecorder(sys.argv[1])
rng = np.random.default_rng(5)
print("recording", flush=True)
i = 0
while True:  # a bridge's 100 Hz telemetry, until killed
    rec.add_sample({"t": time.monotonic(), "tick": i, "seq": i, "state": "walking", "phase": 0.0066 * i,
                    "applied_version": "v1", "ramp": None, "goal_rad": rng.random((2, 6)),
                    "measured_rad": rng.random((2, 6)), "current_a": rng.random((2, 6)),
                    "gyro_rad_s": rng.random(3), "accel_m_s2": rng.random(3), "torso_position_m": rng.random(3),
                    "torso_quat_wxyz": [1.0, 0.0, 0.0, 0.0], "cop_m": None, "foot_force_n": None,
                    "fallen": False, "late_ms": 0.05, "compute_ms": 0.4})
    i += 1
    time.sleep(0.01)
"""


def read_cut(path):
    """The telemetry of a file whose writer was killed, read as a stream up to where it ends."""
    docs = []
    with open(path, "rb") as f:
        try:
            for _, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic == "/robot/telemetry":
                    docs.append(json.loads(msg.data))
        except Exception:  # noqa: BLE001 - the truncated tail of the open chunk
            pass
    return docs


def test_a_killed_recorder_loses_at_most_about_a_second(tmp_path):
    """kill -9 while recording: what was added up to about a second before is on disk and
    readable (chunks end by time; with 1 MiB chunks the last ~10 s were lost)."""
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "recording"
        time.sleep(3.9)  # late in a chunk: near the most a kill can lose
        t_kill = time.monotonic()  # the same clock as the writer's sample times (system-wide)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(10)
    docs = read_cut(path)
    assert docs, "nothing readable"
    ticks = [d["tick"] for d in docs]
    assert ticks == list(range(len(ticks)))  # from the first, none missing
    lost_s = t_kill - docs[-1]["t"]
    assert lost_s <= 1.25, f"the last {lost_s:.2f} s were lost"
    assert docs[-1]["t"] - docs[0]["t"] > 2.0


def test_the_last_chunk_is_written_when_messages_stop(tmp_path):
    """A link that drops leaves the last samples in the open chunk: a timer ends it, so a kill
    later on does not lose them."""
    rec = TelemetryRecorder(tmp_path / "quiet.mcap")
    for i in range(20):
        rec.add_sample(sample(i))
    time.sleep(1.6)  # the chunk's age passes CHUNK_PERIOD_S with no message to notice it
    shutil.copy(rec.path, tmp_path / "copy.mcap")  # the file as a kill would leave it
    rec.finish()
    assert [d["tick"] for d in read_cut(tmp_path / "copy.mcap")] == list(range(20))


def test_without_writer_flush_small_chunks_and_a_warning(tmp_path, monkeypatch, caplog):
    """An older mcap (no Writer.flush) cannot end a chunk on demand: the recorder says so and
    falls back to small chunks, which still bound what a kill loses by size."""
    import mcap.writer

    class OldWriter(mcap.writer.Writer):
        flush = None

    monkeypatch.setattr(mcap.writer, "Writer", OldWriter)
    with caplog.at_level("WARNING", logger="gaitdeck.recording"):
        rec = TelemetryRecorder(tmp_path / "old.mcap")
    assert any("no flush()" in r.getMessage() for r in caplog.records)
    for i in range(200):  # about 200 KB of JSON
        rec.add_sample(sample(i))
    shutil.copy(rec.path, tmp_path / "copy.mcap")
    rec.finish()
    ticks = [d["tick"] for d in read_cut(tmp_path / "copy.mcap")]
    assert ticks == list(range(len(ticks)))
    # the cut lost the open chunk (less than its size limit, and the sample that filled it) and
    # at most the chunk before it, compressed in the file's write buffer (io.DEFAULT_BUFFER_SIZE)
    _, messages, _ = read_all(tmp_path / "old.mcap")
    sample_bytes = {}  # log time -> bytes of that sample's message records (31 bytes of header each)
    for _, _, msg, _ in messages:
        sample_bytes[msg.log_time] = sample_bytes.get(msg.log_time, 0) + 31 + len(msg.data)
    per_sample = [sample_bytes[ns] for ns in sorted(sample_bytes)]
    assert len(per_sample) == 200
    assert sum(per_sample[len(ticks):]) < 2 * FALLBACK_CHUNK_BYTES + max(per_sample)
