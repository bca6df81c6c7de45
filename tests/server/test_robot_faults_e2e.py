"""End to end: each injected servo fault on the emulated bus ends in a safe, reported stop.

The bridge runs as its own process on the servo-sim backend (the real SDK over a pty to the
emulated chain) with a fault drill (``--inject FAULT:ID@SECONDS``); an operator client pushes
and starts forward_walk and watches.
"""

from __future__ import annotations

import numpy as np
import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.client import BridgeClient, BridgeError
from gaitdeck.kinematics.profile import default_profile

from tests.support.processes import BridgeProcess

SERVO = 5  # a servo of a dual pair on CHARLI-2's map (see the profile's servo_map)
EXPECTED = {"drop_reply": "no_reply", "disappear": "no_reply", "corrupt_checksum": "checksum",
            "error_bit": "servo_error"}


@pytest.mark.parametrize("fault", sorted(EXPECTED))
def test_an_injected_fault_ends_in_a_safe_reported_stop(fault, tmp_path):
    bridge = BridgeProcess(tmp_path, "servo-sim", ["--inject", f"{fault}:{SERVO}@4"])
    try:
        with BridgeClient(bridge.url, bridge.token, name="operator") as c:
            samples: list[dict] = []
            seen: list[dict] = []
            c.add_listener(lambda m: samples.extend(m.get("samples", [])) if m.get("type") == "telemetry" else None)
            c.add_listener(lambda m: seen.append(m) if m.get("type") == "event" else None)
            c.subscribe(True)
            c.acquire_lease()
            assert c.push(get_preset("forward_walk").model_dump(mode="json"), "f1")["type"] == "accepted"
            mark = c.mark()
            c.start()
            ev = c.wait_for(lambda m: m.get("event") == "fault", 15, since=mark)
            codes = {f["code"] for f in ev["faults"]}
            assert EXPECTED[fault] in codes, ev
            assert any(f.get("servo_id") == SERVO for f in ev["faults"]), ev
            import time

            time.sleep(1.5)
            st = c.status()
            assert st["state"] == "fault" and st["faults"], st
            # the goals went to the stand pose at the speed limit, never a jump, torque on
            k = next(i for i, s in enumerate(samples) if s["state"] == "fault")
            tail = samples[k - 1:]  # one copy: the listener thread keeps appending to samples
            goals = np.array([s["goal_rad"] for s in tail], dtype=float)
            times = np.array([s["t"] for s in tail])  # engine time: a late tick covers more
            stand = goals[-1]
            # the fault is seen in the reply of tick k (its goal was the gait's); from tick k + 1 on
            # every joint moves straight to the stand pose
            assert np.all(np.diff(np.abs(goals[1:] - stand), axis=0) <= 1e-9)
            vmax = default_profile().max_joint_speed_rad_s
            steps = np.abs(np.diff(goals, axis=0))
            assert np.all(steps <= vmax * np.diff(times)[:, None, None] + 1e-9)
            # start is refused until reset: answered so, and told every client
            with pytest.raises(BridgeError) as info:
                c.start()
            assert info.value.code == "refused" and "fault" in info.value.reply["reasons"][0]
            deadline = time.monotonic() + 3
            while not any(m.get("event") == "refused" for m in seen) and time.monotonic() < deadline:
                time.sleep(0.02)
            refused = [m for m in seen if m.get("event") == "refused"]
            assert refused and "fault" in refused[-1]["reasons"][0]
    finally:
        assert bridge.terminate() == 0, "\n".join(bridge.lines)
