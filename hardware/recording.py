"""Bridge telemetry recorded to MCAP, streamed to a file as it arrives.

Channels (JSON messages, ``jsonschema`` schemas):

- ``/robot/telemetry`` (``gaitdeck.RobotTelemetry``): one message per control tick (its
  fields: :class:`~.telemetry_sample.TelemetrySample`): phase, state, applied version,
  commanded and measured joints [rad], currents [A], IMU, centre of pressure, fall flag,
  loop lateness.
- ``/robot/events`` (``gaitdeck.RobotEvent``): applied, staged, standing, estop, fault, ...
- ``/robot/pushes`` (``gaitdeck.RobotPush``): every pushed parameter set and its verdict.
- ``/robot/torso`` (``foxglove.FrameTransform``, world -> torso) when the backend measures the
  torso pose (physics), so Foxglove's 3D panel shows the robot moving.

Log times are the bridge's engine time (ticks x dt) plus the recording's wall-clock start, so
the channels line up with each other. ``finish()`` writes the summary and index; a recording
cut short (process killed) is still readable up to the last chunk by the ``mcap`` stream
reader (``NonSeekingReader``). A chunk is ended once it is ``CHUNK_PERIOD_S`` old (on the next
message, or by a timer when messages stop), so a kill -9 loses about the last second. The
chunks reach the operating system, not the disk: a power cut may lose what it has not written.
"""

from __future__ import annotations

import json
import logging
import threading
import time
import weakref
from pathlib import Path

from ..gait.jsonable import to_jsonable
from .foxglove_messages import FRAME_TRANSFORM_SCHEMA, frame_transform
from .telemetry_sample import TELEMETRY_SCHEMA

log = logging.getLogger("gaitdeck.recording")
#: a chunk is ended (compressed, indexed, written) once its first message is this old: what a
#: killed process loses. 100 samples a chunk compress as well as 1 MiB chunks did (2.7x, zstd).
CHUNK_PERIOD_S = 1.0
#: a chunk that grows this big is ended whatever its age (it is held in memory until then)
CHUNK_BYTES = 256 * 1024
#: an ``mcap`` without ``Writer.flush()`` cannot end a chunk on demand: small chunks instead
#: (about 0.2 s of a 100 Hz bridge's telemetry), and nothing ends one when messages stop
FALLBACK_CHUNK_BYTES = 16 * 1024

EVENT_SCHEMA = {"title": "gaitdeck.RobotEvent", "type": "object",
                "properties": {"event": {"type": "string"}, "time_s": {"type": "number"}, "state": {"type": "string"}}}
PUSH_SCHEMA = {"title": "gaitdeck.RobotPush", "type": "object",
               "properties": {"version": {"type": "string"}, "params": {"type": "object"},
                              "verdict": {"type": "object"}}}
TOPICS = {"/robot/telemetry": TELEMETRY_SCHEMA, "/robot/events": EVENT_SCHEMA, "/robot/pushes": PUSH_SCHEMA,
          "/robot/torso": FRAME_TRANSFORM_SCHEMA}


def _dumps(msg) -> bytes:
    return json.dumps(to_jsonable(msg), allow_nan=False, separators=(",", ":")).encode("utf-8")


class TelemetryRecorder:
    """Writes one MCAP file; thread-safe ``add_*``; ``finish()`` once."""

    def __init__(self, path: str | Path, metadata: dict | None = None):
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._timed = callable(getattr(Writer, "flush", None))
        if not self._timed:
            log.warning("this mcap's Writer has no flush(): chunks of %d bytes end by size only, so a killed "
                        "process may lose more than %g s of %s", FALLBACK_CHUNK_BYTES, CHUNK_PERIOD_S, self.path)
        self._w = Writer(self._file, chunk_size=CHUNK_BYTES if self._timed else FALLBACK_CHUNK_BYTES)
        self._w.start(profile="", library="gaitdeck")
        self._chunk_t0: float | None = None  # monotonic time of the open chunk's first message
        self._ch = {}
        for topic, schema in TOPICS.items():
            sid = self._w.register_schema(name=schema["title"], encoding="jsonschema", data=_dumps(schema))
            self._ch[topic] = self._w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        self._seq = {t: 0 for t in TOPICS}
        self._lock = threading.Lock()
        self._wall0_ns = time.time_ns()
        self._t0: float | None = None
        self.messages = 0
        self.finished = False
        if metadata:
            self._w.add_metadata("gaitdeck", {k: str(v) for k, v in metadata.items()})
        self._stop = threading.Event()
        if self._timed:  # ends the last chunk when messages stop (a dropped link): it would wait for the next one
            threading.Thread(target=_end_chunks_when_due, args=(weakref.ref(self), self._stop),
                             name="gaitdeck-mcap-chunks", daemon=True).start()

    def _ns(self, t_s: float | None) -> int:
        if t_s is None:
            return time.time_ns()
        if self._t0 is None:
            self._t0 = t_s
        return self._wall0_ns + int(round((t_s - self._t0) * 1e9))

    def _add(self, topic: str, ns: int, msg) -> None:
        with self._lock:
            if self.finished:
                return
            self._w.add_message(channel_id=self._ch[topic], log_time=ns, publish_time=ns, data=_dumps(msg),
                                sequence=self._seq[topic])
            self._seq[topic] += 1
            self.messages += 1
            if self._chunk_t0 is None:
                self._chunk_t0 = time.monotonic()
            self._end_chunk_if_due()

    def _end_chunk_if_due(self) -> None:  # under self._lock
        if (self._timed and not self.finished and self._chunk_t0 is not None
                and time.monotonic() - self._chunk_t0 >= CHUNK_PERIOD_S):
            self._w.flush()  # ends the open chunk and flushes the file to the OS
            self._chunk_t0 = None

    def add_sample(self, sample: dict) -> None:
        ns = self._ns(sample.get("t"))
        self._add("/robot/telemetry", ns, sample)
        pos, quat = sample.get("torso_position_m"), sample.get("torso_quat_wxyz")
        if pos is not None and quat is not None and None not in list(pos) + list(quat):
            w, x, y, z = quat
            self._add("/robot/torso", ns, frame_transform(ns, "world", "torso", pos, (x, y, z, w)))

    def add_event(self, event: dict) -> None:
        self._add("/robot/events", self._ns(event.get("time_s")) if self._t0 is not None else time.time_ns(), event)

    def add_push(self, version: str, params: dict, verdict: dict) -> None:
        self._add("/robot/pushes", time.time_ns(), {"version": version, "params": params, "verdict": verdict})

    def finish(self) -> Path:
        self._stop.set()
        with self._lock:
            if not self.finished:
                self.finished = True
                self._w.finish()
                self._file.close()
        return self.path


def _end_chunks_when_due(ref: "weakref.ref[TelemetryRecorder]", stop: threading.Event) -> None:
    """A recorder's timer: a weak reference, so a recorder dropped without finish() still goes."""
    while not stop.wait(CHUNK_PERIOD_S / 4):
        rec = ref()
        if rec is None:
            return
        try:
            with rec._lock:
                rec._end_chunk_if_due()
        except Exception:  # noqa: BLE001 - a failing disk: said once, then chunks end on messages only
            log.exception("ending a chunk of %s failed; no more timed chunk ends", rec.path)
            return
        finally:
            del rec
