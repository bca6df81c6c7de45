"""Benchmark: the time one ``step()`` of the bus backend takes against the emulated chain.

Each tick sends every servo's goal (one sync write) and the reads that fit in the bus budget,
exactly as on the robot; the goals follow a small sine around the stand pose and the torques
are forwarded as servo loads. Ticks are paced at ``rate_hz`` with absolute deadlines (the
emulated servos move on the wall clock), and the time spent inside ``step()`` is reported.

    python -m gaitdeck.hardware.bench.bus [--protocol 1|2] [--wire-time] [--ticks 1000]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import time

import numpy as np

from ...kinematics.profile import RobotProfile, default_profile, profile_from_dict
from ..dynamixel.models import MX_106_2, profile_entry
from ..backends.base import JointCommand

__all__ = ["STAND_RAD", "bench_step", "p2_profile", "main"]

#: a bent-knee stand inside CHARLI-2's joint limits (Table 2.1 signs) [rad]
STAND_RAD = np.array([[0.0, 0.0, -0.25, 0.5, -0.25, 0.0]] * 2)


def p2_profile(base: RobotProfile | None = None) -> RobotProfile:
    """The profile with every leg servo an MX-106(2.0) on a Protocol 2.0 bus (same IDs, map).

    A what-if for the 2.0 code path: the joint ranges still fit (360 deg at the servo).
    """
    doc = copy.deepcopy((base or default_profile()).source_file.model_dump(mode="json", exclude_none=True))
    doc["actuators"]["models"]["MX-106(2.0)"] = profile_entry(MX_106_2)
    for drive in doc["actuators"]["joints"].values():
        drive["model"] = "MX-106(2.0)"
    doc["servo_map"]["bus"] = {"protocol": 2, "baud": 1_000_000, "source": "what-if: MX-106(2.0) on Protocol 2.0"}
    doc["servo_map"]["registers"] = {  # 2.0 has PID gains where 1.0 has compliance
        "return_delay_time": {"value": 0, "source": "MX-106(2.0) e-manual: factory 250 (500 us); 0"},
        "position_p_gain": {"value": 850, "source": "MX-106(2.0) e-manual: factory Position P Gain (84)"},
    }
    return profile_from_dict(doc)


def _percentile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(math.ceil(q * len(sorted_values))) - 1)]


def bench_step(protocol: int = 1, *, wire_time: bool = False, ticks: int = 500, rate_hz: float = 100.0,
               profile: RobotProfile | None = None, **bus_options) -> dict:
    """Run ``ticks`` steps at ``rate_hz`` against a fresh emulated chain; step() times [ms]."""
    from ..backends.servo_sim import ServoSimBackend

    prof = profile or (p2_profile() if protocol == 2 else default_profile())
    backend = ServoSimBackend(prof, emulate_wire_time=wire_time, **bus_options)
    backend.open(STAND_RAD)
    dt = 1.0 / rate_hz
    times, late, faults, kinds = [], [], 0, {}
    torque = np.array([[0.5, 4.0, 8.0, 12.0, 6.0, 2.0]] * 2)
    try:
        next_t = time.perf_counter()
        for k in range(ticks):
            phase = 2 * math.pi * k * dt  # 1 Hz
            goal = STAND_RAD.copy()
            goal[:, 3] += 0.15 * math.sin(phase)
            goal[:, 2] -= 0.075 * math.sin(phase)
            t0 = time.perf_counter()
            m = backend.step(JointCommand(goal, torque * math.sin(phase)), dt)
            t1 = time.perf_counter()
            times.append(t1 - t0)
            faults += bool(m.faults)
            for f in m.faults:
                kinds[f.code] = kinds.get(f.code, 0) + 1
            next_t += dt
            late.append(max(0.0, t1 - next_t))
            if next_t > t1:
                time.sleep(next_t - t1)
        info = backend.describe()
    finally:
        backend.close()
    times.sort()
    return {
        "protocol": protocol, "wire_time": wire_time, "ticks": ticks, "rate_hz": rate_hz,
        "step_median_ms": _percentile(times, 0.5) * 1e3, "step_p99_ms": _percentile(times, 0.99) * 1e3,
        "step_max_ms": times[-1] * 1e3, "ticks_with_faults": faults, "fault_ticks_by_code": kinds,
        "reads_per_tick": info["stats"]["reads"] / max(1, info["stats"]["ticks"]),
        "missed_reads": info["stats"]["missed"], "bus_wire_ms_per_tick_budget": info["bus_budget_ms"],
        "read_round_ticks": info["read_round_ticks"],
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gaitdeck.hardware.bench.bus", description=__doc__.split("\n")[0])
    p.add_argument("--protocol", type=int, choices=(1, 2), default=None, help="default: both")
    p.add_argument("--wire-time", action="store_true", help="emulate 1 Mbps wire time (default: both)")
    p.add_argument("--ticks", type=int, default=1000)
    p.add_argument("--rate", type=float, default=100.0, help="tick rate [Hz]")
    args = p.parse_args(argv)
    for protocol in (1, 2) if args.protocol is None else (args.protocol,):
        for wire in (False, True) if not args.wire_time else (True,):
            print(json.dumps(bench_step(protocol, wire_time=wire, ticks=args.ticks, rate_hz=args.rate)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
