"""The bridge's engine (hardware/engine.py): its state machine, tick by tick, on the ideal backend.

The engine runs with ``tick()`` and a fake clock, so every test is deterministic and fast;
one test runs the real-time loop. Expectations are recomputed here from the gait player's
public functions (themselves checked against the analysis and FK in tests/gait/test_player.py):
the blend of a ramp anchored at the integer phase the event names, the stand pose of a set,
and the servo speed limit ``profile.max_joint_speed_rad_s`` x dt.
"""

import gc
import math
import threading
import time
import weakref

import numpy as np
import pytest

from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset
from gaitdeck.hardware.backends.base import BackendFault
from gaitdeck.hardware.engine import Engine, EngineConfig, StagedSet
from gaitdeck.gait.player import CompiledGait, hip_y_of, joint_goals, smoothstep, stand_params

from tests.support.ideal_backend import IdealBackend

DT = 0.01


def with_changes(name: str, **changes) -> GaitParams:
    doc = get_preset(name).model_dump(mode="json")
    doc.update(changes)
    return GaitParams.model_validate(doc)


def goal_of(profile, parts, weights, phase):
    q, _ = joint_goals(profile, hip_y_of(profile), tuple(parts), np.array([weights], dtype=float),
                       np.array([phase], dtype=float))
    return q[:, 0]


def stand_goal(profile, params):
    return goal_of(profile, [CompiledGait.of(stand_params(params))], [1.0], 0.0)


class Rig:
    """An engine over the ideal backend with a fake clock that advances dt per tick."""

    def __init__(self, profile, initial="march_in_place", config=None, backend=None):
        self.profile = profile
        self.t = [100.0]
        self.events: list[dict] = []
        self.backend = backend or IdealBackend()
        self.config = config or EngineConfig(entry_cycles=0.0)
        self.engine = Engine(self.backend, profile, StagedSet.of(get_preset(initial), "init"), self.config,
                             on_event=self.events.append, clock=lambda: self.t[0])
        self.engine.open()
        self.vmax_dt = profile.max_joint_speed_rad_s * self.config.dt_s

    def tick(self, heartbeat=True):
        self.t[0] += self.config.dt_s
        if heartbeat:
            self.engine.heartbeat()
        self.engine.tick()
        return self.engine.goal.copy()

    def run(self, n, heartbeat=True):
        for _ in range(n):
            self.tick(heartbeat)

    def run_until(self, predicate, max_ticks=2000, heartbeat=True):
        for _ in range(max_ticks):
            self.tick(heartbeat)
            if predicate():
                return
        raise AssertionError(f"not reached within {max_ticks} ticks (state {self.engine.state}, "
                             f"phase {self.engine.phase:.3f})")

    def events_of(self, kind):
        return [e for e in self.events if e["event"] == kind]

    def samples(self):
        return list(self.engine.telemetry)

    @property
    def goals(self):
        return np.array(self.backend.goals)

    def stage(self, params, version):
        staged = StagedSet.of(params, version)
        self.engine.submit("stage", staged=staged)
        return staged

    def walk(self, params=None, version="v1"):
        """Start walking ``params`` and wait until it is applied."""
        staged = self.stage(params or get_preset("forward_walk"), version)
        self.engine.submit("start")
        self.run_until(lambda: self.engine.applied_version == version)
        return staged

    def max_step(self, start=0):
        return np.abs(np.diff(self.goals[start:], axis=0)).max(axis=0)


def assert_no_jump(rig, start=0):
    """Every per-tick goal change within the servo speed limit."""
    assert np.all(rig.max_step(start) <= rig.vmax_dt + 1e-12)


# ---------------------------------------------------------------------------- standing, starting


def test_open_holds_the_stand_pose(profile):
    rig = Rig(profile)
    e = rig.engine
    assert e.state == "standing" and rig.events_of("standing")[0]["reason"] == "opened"
    stand = stand_goal(profile, get_preset("march_in_place"))
    np.testing.assert_allclose(rig.backend.goals[0], stand, atol=1e-12)
    rig.run(20, heartbeat=False)  # no heartbeat needed to stand
    np.testing.assert_allclose(rig.goals, np.broadcast_to(stand, rig.goals.shape), atol=1e-12)
    assert e.state == "standing" and not rig.events_of("watchdog")


def test_start_without_a_set_is_refused(profile):
    rig = Rig(profile)
    rig.engine.submit("start")
    rig.tick()
    assert rig.engine.state == "standing"
    refused = rig.events_of("refused")
    assert refused and refused[0]["command"] == "start" and "no parameter set" in refused[0]["reasons"][0]


def test_stage_while_standing_applies_on_start(profile):
    rig = Rig(profile)
    rig.stage(get_preset("forward_walk"), "v1")
    rig.run(5)
    assert rig.events_of("staged")[0]["applies"] == "on start"
    assert rig.engine.status()["staged_version"] == "v1"
    assert rig.engine.state == "standing" and rig.engine.applied_version is None
    rig.engine.submit("start")
    rig.tick()
    assert rig.engine.state == "walking"
    assert rig.events_of("applying")[0] == {**rig.events_of("applying")[0], "version": "v1", "at_phase": 0.0}


def test_start_ramps_from_stand_into_the_gait_then_plays_it(profile):
    rig = Rig(profile)
    params = get_preset("forward_walk")
    staged = rig.walk(params)
    e = rig.engine
    applied = rig.events_of("applied")[0]
    # the ramp is ramp_cycles long from phase 0 and ends on the first tick past it
    assert 2.0 <= applied["phase"] < 2.0 + params.frequency * DT + 1e-9
    assert e.rate_limited_ticks == 0  # the ramp itself never needed the clamp
    assert_no_jump(rig)
    # from then on: the gait itself at a phase advancing f dt per tick
    phases = []
    for _ in range(150):
        q = rig.tick()
        phases.append(e.phase)
        np.testing.assert_allclose(q, goal_of(profile, [staged.gait], [1.0], e.phase), atol=1e-12)
    np.testing.assert_allclose(np.diff(phases), params.frequency * DT, rtol=1e-9)
    assert e.status()["walking_version"] == "v1" and e.status()["ramp"] is None


def test_start_ramp_goals_are_the_blend_anchored_at_phase_zero(profile):
    rig = Rig(profile)
    params = get_preset("forward_walk")
    staged = rig.stage(params, "v1")
    rig.engine.submit("start")
    init_stand = rig.engine.stand
    for _ in range(120):
        q = rig.tick()
        a = float(smoothstep(rig.engine.phase / 2.0))
        np.testing.assert_allclose(q, goal_of(profile, [init_stand, staged.gait], [1 - a, a], rig.engine.phase),
                                   atol=1e-12)


# ---------------------------------------------------------------------------- staging while walking


def test_stage_while_walking_waits_for_the_cycle_boundary(profile):
    rig = Rig(profile)
    v1 = rig.walk()
    e = rig.engine
    rig.run_until(lambda: 0.4 < e.phase % 1.0 < 0.45)
    v2 = rig.stage(with_changes("turn_left", frequency=0.8), "v2")
    staged_at = e.phase
    boundary = math.floor(staged_at) + 1.0
    n_before = len(rig.samples())
    rig.run_until(lambda: bool(rig.events_of("applying")) and rig.events_of("applying")[-1]["version"] == "v2")
    applying = rig.events_of("applying")[-1]
    assert applying["at_phase"] == boundary
    assert rig.events_of("staged")[-1]["applies"] == "at the next cycle boundary"
    # until the boundary the robot walked v1 unchanged
    samples = rig.samples()
    before = [s for s in samples[n_before - 1:] if s["ramp"] is None]
    assert before and all(s["phase"] < boundary and s["applied_version"] == "v1" for s in before)
    for s in before:
        np.testing.assert_allclose(s["goal_rad"], goal_of(profile, [v1.gait], [1.0], s["phase"]), atol=1e-12)
    # the first ramp tick is the first one past the integer phase
    first = samples[-1]
    assert first["ramp"]["version"] == "v2" and math.floor(first["phase"]) == boundary
    assert samples[-2]["phase"] < boundary
    # every ramp tick: the blend of v1 and v2 anchored at that integer phase
    while e.applied_version != "v2":
        q = rig.tick()
        if e.ramp is None:
            break
        a = float(smoothstep((e.phase - boundary) / 2.0))
        assert rig.samples()[-1]["ramp"]["progress"] == pytest.approx(a, abs=1e-12)
        np.testing.assert_allclose(q, goal_of(profile, [v1.gait, v2.gait], [1 - a, a], e.phase), atol=1e-12)
    assert e.applied_version == "v2"
    applied = rig.events_of("applied")[-1]
    assert boundary + 2.0 <= applied["phase"] < boundary + 2.0 + 0.8 * DT + 1e-9
    assert_no_jump(rig)
    assert e.rate_limited_ticks == 0


def test_blend_of_different_frequencies_and_term_counts(profile):
    """forward_walk (5 x terms, 0.667 Hz) into a march of 4 z terms and no x at 0.9 Hz: the phase
    runs at the blended frequency, the goals stay continuous, then run at the new rate."""
    rig = Rig(profile)
    v1 = rig.walk()
    e = rig.engine
    march = with_changes("march_in_place", frequency=0.9, hip_height=0.6)
    v2 = rig.stage(march, "v2")
    start = len(rig.backend.goals)
    rig.run_until(lambda: e.ramp is not None and e.ramp.target is v2.gait)
    b = rig.events_of("applying")[-1]["at_phase"]
    prev = e.phase
    while e.ramp is not None:
        a = float(smoothstep((prev - b) / 2.0)) if prev >= b else 0.0
        rig.tick()
        if e.ramp is None:
            break
        f = (1 - a) * v1.gait.scalars[0] + a * v2.gait.scalars[0]
        assert e.phase - prev == pytest.approx(f * DT, rel=1e-9)
        prev = e.phase
    assert e.applied_version == "v2"
    for _ in range(10):
        prev = e.phase
        rig.tick()
        assert e.phase - prev == pytest.approx(0.9 * DT, rel=1e-9)
    assert_no_jump(rig, start)
    assert e.rate_limited_ticks == 0


def test_a_new_stage_replaces_the_waiting_one(profile):
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    rig.run_until(lambda: 0.2 < e.phase % 1.0 < 0.3)
    rig.stage(get_preset("turn_left"), "v2")
    rig.tick()
    rig.stage(get_preset("march_in_place"), "v3")
    rig.run_until(lambda: e.applied_version != "v1", max_ticks=1500)
    assert e.applied_version == "v3"
    assert [x["version"] for x in rig.events_of("applying")] == ["v1", "v3"]


# ---------------------------------------------------------------------------- stop


def test_stop_finishes_the_cycle_then_stands(profile):
    rig = Rig(profile)
    params = get_preset("forward_walk")
    rig.walk(params)
    e = rig.engine
    rig.run_until(lambda: 0.3 < e.phase % 1.0 < 0.35)
    boundary = math.floor(e.phase) + 1.0
    e.submit("stop")
    rig.tick()
    assert rig.events_of("stopping") and e.state == "walking"
    rig.run_until(lambda: e.ramp is not None and e.ramp.kind == "stand")
    s = rig.samples()
    assert math.floor(s[-1]["phase"]) == boundary and s[-2]["phase"] < boundary
    assert s[-2]["ramp"] is None  # the gait unchanged up to the boundary
    rig.run_until(lambda: e.state == "standing")
    # the stand-down is stand_ramp_cycles (0.5) long: it ends on the first tick past it
    ended = rig.samples()[-2]["phase"]  # the last walking sample
    assert boundary + 0.5 - params.frequency * DT <= ended < boundary + 0.5
    assert rig.events_of("standing")[-1]["reason"] == "stopped"
    stand = stand_goal(profile, params)
    np.testing.assert_allclose(e.goal, stand, atol=1e-12)
    rig.run(10, heartbeat=False)
    np.testing.assert_allclose(rig.goals[-10:], np.broadcast_to(stand, (10, 2, 6)), atol=1e-12)
    assert e.applied_version == "v1" and e.phase == 0.0
    assert_no_jump(rig)
    assert e.rate_limited_ticks == 0


def test_stop_during_an_apply_ramp(profile):
    """The set being ramped in is not applied, but it is still the one that walks on the
    next start: the event says "interrupted" (not "abandoned") and the next start proves it."""
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    rig.stage(get_preset("turn_left"), "v2")
    rig.run_until(lambda: e.ramp is not None and e.ramp.target.version == "v2")
    rig.run(30)
    e.submit("stop")
    rig.run_until(lambda: e.state == "standing")
    interrupted = rig.events_of("interrupted")
    assert [(x["version"], x["ramp"]) for x in interrupted] == [("v2", "apply")]
    assert "still the set that walks on the next start" in interrupted[0]["reason"]
    assert not rig.events_of("abandoned")
    assert not [x for x in rig.events_of("applied") if x["version"] == "v2"]
    assert e.applied_version == "v1"
    assert_no_jump(rig)
    assert e.rate_limited_ticks == 0
    rig.run(5)
    assert np.abs(np.diff(rig.goals[-5:], axis=0)).max() == 0.0  # standing still
    e.submit("start")
    rig.run_until(lambda: e.applied_version != "v1")
    assert e.applied_version == "v2" and rig.events_of("walking")[-1]["version"] == "v2"


def test_stop_during_the_entry_names_the_set_not_its_sway(profile):
    rig = Rig(profile, config=EngineConfig(entry_cycles=2.0))
    e = rig.engine
    rig.stage(get_preset("forward_walk"), "v1")
    e.submit("start")
    rig.run_until(lambda: e.phase > 0.3)
    assert e.ramp.kind == "entry"
    e.submit("stop")
    rig.run_until(lambda: e.state == "standing")
    assert [(x["version"], x["ramp"]) for x in rig.events_of("interrupted")] == [("v1", "entry")]
    assert not rig.events_of("abandoned")
    e.submit("start")
    rig.tick()
    assert rig.events_of("walking")[-1]["version"] == "v1"


def test_an_estop_during_an_apply_ramp_interrupts_it(profile):
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    rig.stage(get_preset("turn_left"), "v2")
    rig.run_until(lambda: e.ramp is not None and e.ramp.target.version == "v2")
    e.submit("estop")
    rig.tick()
    assert [(x["version"], x["ramp"]) for x in rig.events_of("interrupted")] == [("v2", "apply")]
    assert "estop" in rig.events_of("interrupted")[0]["reason"] and not rig.events_of("abandoned")
    e.submit("reset")
    e.submit("start")
    rig.run_until(lambda: e.applied_version != "v1")
    assert e.applied_version == "v2"


def test_a_staged_set_dropped_by_an_estop_is_reported_abandoned(profile):
    rig, _ = walking_mid_step(profile)
    e = rig.engine
    rig.stage(get_preset("turn_left"), "v2")
    rig.tick()
    assert e.status()["staged_version"] == "v2"
    e.submit("estop")
    rig.tick()
    abandoned = rig.events_of("abandoned")
    assert [x["version"] for x in abandoned] == ["v2"] and "estop" in abandoned[0]["reason"]
    assert not rig.events_of("interrupted")
    e.submit("reset")
    e.submit("start")
    rig.run_until(lambda: e.state == "walking" and e.ramp is None)
    assert e.applied_version == "v1"  # v2 is gone indeed


def test_restart_and_stop_during_the_start_ramp(profile):
    """Walk, stop, start the same set again and stop within its start ramp: the stand-down
    blends from the half-applied start ramp whose first part is the very stand pose it returns
    to (Mixture.blend_to once let the other parts keep their weight: 1.5x the hip height)."""
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    e.submit("stop")
    rig.run_until(lambda: e.state == "standing")
    start = len(rig.backend.goals)
    e.submit("start")
    rig.run(40)
    e.submit("stop")
    rig.run_until(lambda: e.state != "walking")
    assert e.state == "standing", e.reason
    assert_no_jump(rig, start)
    assert e.rate_limited_ticks == 0
    np.testing.assert_allclose(e.goal, stand_goal(profile, get_preset("forward_walk")), atol=1e-12)


def test_a_set_staged_while_stopping_applies_on_the_next_start(profile):
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    e.submit("stop")
    rig.tick()
    rig.stage(get_preset("turn_left"), "v2")
    rig.tick()
    assert rig.events_of("staged")[-1]["applies"] == "on start"
    rig.run_until(lambda: e.state == "standing")
    assert not [x for x in rig.events_of("applying") if x["version"] == "v2"]
    assert e.status()["staged_version"] == "v2"
    e.submit("start")
    rig.run_until(lambda: e.applied_version == "v2")
    assert_no_jump(rig)


def test_stop_while_standing_is_ignored(profile):
    rig = Rig(profile)
    rig.engine.submit("stop")
    rig.run(3)
    assert rig.engine.state == "standing" and not rig.events_of("stopping")


# ---------------------------------------------------------------------------- watchdog


def test_watchdog_finishes_the_step_and_stands_within_one_cycle(profile):
    rig = Rig(profile)
    params = get_preset("forward_walk")
    rig.walk(params)
    e = rig.engine
    rig.run_until(lambda: 0.1 < e.phase % 0.5 < 0.15)
    last_heartbeat = rig.t[0]
    rig.run(49, heartbeat=False)  # 0.49 s of silence: nothing yet
    assert not rig.events_of("watchdog") and e.stop_request is None
    rig.run_until(lambda: bool(rig.events_of("watchdog")), max_ticks=5, heartbeat=False)
    trip = rig.events_of("watchdog")[0]
    assert 0.5 < rig.t[0] - last_heartbeat <= 0.5 + DT + 1e-9
    trip_phase = e.phase
    half = math.floor(2 * trip_phase) / 2 + 0.5  # the end of the step under way
    rig.run_until(lambda: e.ramp is not None and e.ramp.kind == "stand", heartbeat=False)
    s = rig.samples()
    assert math.floor(2 * s[-1]["phase"]) / 2 == half and s[-2]["phase"] < half
    assert s[-1]["ramp"]["progress"] == pytest.approx(float(smoothstep((s[-1]["phase"] - half) / 0.5)), abs=1e-12)
    rig.run_until(lambda: e.state == "standing", heartbeat=False)
    standing = rig.events_of("standing")[-1]
    assert standing["reason"] == "heartbeat lost"
    assert standing["time_s"] - trip["time_s"] <= 1.0 / params.frequency + DT + 1e-9
    np.testing.assert_allclose(e.goal, stand_goal(profile, params), atol=1e-12)
    assert_no_jump(rig)


def test_heartbeats_keep_it_walking(profile):
    rig = Rig(profile)
    rig.walk()
    for _ in range(300):
        rig.t[0] += DT
        if rig.engine.tick_index % 20 == 0:  # every 0.2 s
            rig.engine.heartbeat()
        rig.engine.tick()
    assert rig.engine.state == "walking" and not rig.events_of("watchdog")


def test_the_watchdog_waits_for_a_stalled_reader_to_read_what_came_meanwhile(profile):
    """With a heartbeat reader attached (the bridge's server loop), silence counts only once the
    reader has run twice after the heartbeat was due: a bridge process stalled as a whole wakes
    with heartbeats queued unread. A reader that runs and sees none trips it at once."""
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    e.reader_ran()
    rig.run(80, heartbeat=False)  # 0.8 s: the whole process stalled, the reader did not run
    assert not rig.events_of("watchdog") and e.stop_request is None
    e.reader_ran()  # it runs once (its read of the queue is still to come) ...
    rig.tick(heartbeat=False)
    assert not rig.events_of("watchdog")
    e.heartbeat()  # ... and the queued heartbeat is read: walking on
    last_heartbeat = rig.t[0]
    e.reader_ran()
    rig.run(10, heartbeat=False)
    assert not rig.events_of("watchdog") and e.state == "walking"
    # the reader keeps running and nothing comes: the trip is as late as without a reader
    for _ in range(80):
        e.reader_ran()
        rig.tick(heartbeat=False)
        if rig.events_of("watchdog"):
            break
    assert rig.events_of("watchdog") and 0.5 < rig.t[0] - last_heartbeat <= 0.5 + 2 * DT + 1e-9


def test_a_reader_silent_past_the_stall_limit_is_gone_and_the_watchdog_trips(profile):
    """A stalled reader delays the trip, but not for ever: past ``reader_stall_limit_s`` after
    the heartbeat was due, the reader is taken for gone (a dead network loop must not leave
    the robot walking)."""
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    e.heartbeat()
    last_heartbeat = rig.t[0]
    e.reader_ran()
    for _ in range(400):
        rig.tick(heartbeat=False)
        if rig.events_of("watchdog"):
            break
    limit = e.config.heartbeat_timeout_s + e.config.reader_stall_limit_s
    assert rig.events_of("watchdog") and limit < rig.t[0] - last_heartbeat <= limit + 2 * DT + 1e-9


def test_a_reader_gone_trips_the_watchdog_on_the_next_tick(profile):
    rig = Rig(profile)
    rig.walk()
    e = rig.engine
    e.heartbeat()
    e.reader_ran()
    rig.tick(heartbeat=False)
    assert not rig.events_of("watchdog")
    e.reader_gone()
    rig.tick(heartbeat=False)
    assert rig.events_of("watchdog") and e.stop_request == "watchdog"


# ---------------------------------------------------------------------------- e-stop, faults, falls


def walking_mid_step(profile):
    rig = Rig(profile)
    staged = rig.walk()
    rig.run_until(lambda: 0.3 < rig.engine.phase % 1.0 < 0.35)
    return rig, staged


def assert_goes_to_stand_at_the_speed_limit(rig, q_before, stand, max_ticks=400, heartbeat=True):
    """From q_before each tick moves every joint toward stand by min(distance, vmax dt),
    monotonically, until it is there."""
    q = q_before
    history = [q_before]
    for _ in range(max_ticks):
        expected = q + np.clip(stand - q, -rig.vmax_dt, rig.vmax_dt)
        q = rig.tick(heartbeat)
        np.testing.assert_allclose(q, expected, atol=1e-12)
        history.append(q)
        if np.allclose(q, stand, rtol=0, atol=1e-12):
            break
    else:
        raise AssertionError("never reached the stand pose")
    h = np.array(history)
    dist = np.abs(h - stand)
    assert np.all(np.diff(dist, axis=0) <= 1e-12)  # monotone, joint by joint
    d = np.where(dist > 1e-12, h - stand, 0.0)
    sign = np.sign(d)
    assert np.all((sign[1:] == sign[:1]) | (sign[1:] == 0))  # never overshoots
    # it took as long as the farthest joint needs at the speed limit, no longer
    need = int(np.ceil((np.abs(q_before - stand) / rig.vmax_dt).max() - 1e-9))
    assert len(history) - 1 == max(need, 1)
    return h


def test_estop_leaves_the_gait_on_the_next_tick_and_stands_at_the_speed_limit(profile):
    rig, staged = walking_mid_step(profile)
    e = rig.engine
    q_before = e.goal.copy()
    next_gait_goal = goal_of(profile, [staged.gait], [1.0], e.phase + staged.gait.scalars[0] * DT)
    e.submit("estop")
    stand = stand_goal(profile, get_preset("forward_walk"))
    h = assert_goes_to_stand_at_the_speed_limit(rig, q_before, stand)
    assert e.state == "estop" and rig.events_of("estop")
    assert np.abs(h[1] - next_gait_goal).max() > 1e-3  # the tick after the command left the gait
    assert len(h) > 3  # a real motion, not a jump
    rig.run(20)
    np.testing.assert_allclose(rig.goals[-20:], np.broadcast_to(stand, (20, 2, 6)), atol=0)


def test_estop_holds_until_reset(profile):
    rig, _ = walking_mid_step(profile)
    e = rig.engine
    e.submit("estop")
    rig.run(3)
    e.submit("start")
    rig.tick()
    assert e.state == "estop"
    assert rig.events_of("refused")[-1]["command"] == "start"
    rig.stage(get_preset("turn_left"), "v2")
    rig.tick()
    assert e.state == "estop" and "reset first" in rig.events_of("refused")[-1]["reasons"][0]
    assert e.status()["staged_version"] is None
    rig.run(200)
    e.submit("reset")
    rig.tick()
    assert e.state == "standing" and rig.events_of("standing")[-1]["reason"] == "reset"
    e.submit("start")
    rig.run_until(lambda: e.applied_version == "v1" and e.state == "walking" and e.ramp is None)
    assert_no_jump(rig)


def test_estop_while_standing(profile):
    rig = Rig(profile)
    rig.engine.submit("estop")
    rig.tick()
    assert rig.engine.state == "estop"
    np.testing.assert_allclose(rig.engine.goal, stand_goal(profile, get_preset("march_in_place")), atol=1e-12)


def test_a_backend_fault_is_a_safe_reported_stop(profile):
    rig, _ = walking_mid_step(profile)
    e = rig.engine
    rig.backend.fault_next = [BackendFault("servo_error", "overload bit set", 5, "right.knee")]
    q_fault = rig.tick()  # the tick that reports it
    assert e.state == "fault"
    ev = rig.events_of("fault")[-1]
    assert ev["faults"] == [{"code": "servo_error", "message": "overload bit set", "servo_id": 5, "joint": "right.knee"}]
    assert "overload" in ev["reason"] and e.status()["faults"][0]["code"] == "servo_error"
    assert_goes_to_stand_at_the_speed_limit(rig, q_fault, stand_goal(profile, get_preset("forward_walk")))
    e.submit("start")
    rig.tick()
    assert e.state == "fault"
    e.submit("reset")
    rig.tick()
    assert e.state == "standing" and e.status()["faults"] == []


def test_a_fall_is_reported_and_reset_reopens_a_simulated_robot(profile):
    rig, _ = walking_mid_step(profile)
    e = rig.engine
    rig.backend.fallen = True
    rig.tick()
    assert e.state == "fallen" and rig.events_of("fallen")
    rig.run(5)
    assert e.state == "fallen"  # a fall is not turned into a fault
    e.submit("reset")
    rig.tick()
    assert rig.backend.opened == 2 and e.state == "standing"
    np.testing.assert_allclose(e.goal, stand_goal(profile, get_preset("forward_walk")), atol=1e-12)


def test_unreachable_goal_is_a_fault(profile):
    rig = Rig(profile)
    rig.stage(with_changes("march_in_place", hip_height=1.0), "tall")  # the engine does not validate
    rig.engine.submit("start")
    rig.run_until(lambda: rig.engine.state != "walking")
    assert rig.engine.state == "fault" and rig.engine.faults[0]["code"] == "ik"
    assert "reach" in rig.events_of("fault")[-1]["reason"]
    # its own stand pose is out of reach too: back to the one it stood in, and it keeps ticking
    rig.run(100)
    np.testing.assert_allclose(rig.engine.goal, stand_goal(profile, get_preset("march_in_place")), atol=1e-12)
    assert_no_jump(rig)


# ---------------------------------------------------------------------------- the final clamp


def test_goals_never_leave_the_joint_limits(profile):
    rig = Rig(profile)
    low = with_changes("march_in_place", hip_height=0.45)  # the gait asks the knee past its limit
    rig.stage(low, "low")
    rig.engine.submit("start")
    rig.run(400)
    g = rig.goals
    assert rig.engine.state == "walking"
    assert np.all(g <= profile.joint_max_rad + 1e-12) and np.all(g >= profile.joint_min_rad - 1e-12)
    assert np.isclose(g[..., 3].max(), profile.joint_max_rad[3])
    assert_no_jump(rig)


def test_an_abrupt_ramp_is_clamped_to_the_servo_speed(profile):
    config = EngineConfig(ramp_cycles=0.005, entry_cycles=0.0)  # a near-jump from stand into the gait
    rig = Rig(profile, config=config)
    rig.stage(get_preset("side_step_left"), "v1")
    rig.engine.submit("start")
    rig.run(200)
    assert rig.engine.rate_limited_ticks > 0
    assert_no_jump(rig)
    steps = rig.max_step()
    assert np.any(np.isclose(steps, rig.vmax_dt, rtol=1e-9))  # it did move at the limit


# ---------------------------------------------------------------------------- torque and stabiliser


class RecordingBackend(IdealBackend):
    def __init__(self):
        super().__init__()
        self.torques = []

    def step(self, cmd, dt_s):
        self.torques.append(None if cmd.torque_nm is None else cmd.torque_nm.copy())
        return super().step(cmd, dt_s)


def test_commands_carry_the_predicted_torque_of_the_phase(profile):
    backend = RecordingBackend()
    rig = Rig(profile, backend=backend)
    n = 10
    table = np.arange(n, dtype=float)[None, :, None] * np.ones((2, n, 6))  # sample i -> i N m
    stand_table = np.full((2, 7, 6), -1.0)
    staged = StagedSet.of(get_preset("forward_walk"), "v1", table, stand_table)
    rig.engine.submit("stage", staged=staged)
    rig.engine.submit("start")
    rig.run_until(lambda: rig.engine.applied_version == "v1")
    for _ in range(50):
        rig.tick()
        expected = math.floor((rig.engine.phase % 1.0) * n)
        np.testing.assert_array_equal(backend.torques[-1], np.full((2, 6), float(expected)))
    rig.engine.submit("stop")
    rig.run_until(lambda: rig.engine.state == "standing")
    rig.tick()
    np.testing.assert_array_equal(backend.torques[-1], np.full((2, 6), -1.0))  # the stand pose's own


def test_torque_tables_go_with_their_sets(profile):
    """A set's torque table is not kept once the engine holds the set no more (they were kept
    for ever in a dict keyed by id())."""
    rig = Rig(profile)
    table = np.ones((2, 10, 6))
    ref = weakref.ref(table)
    rig.engine.submit("stage", staged=StagedSet.of(get_preset("forward_walk"), "v1", table, table))
    rig.tick()
    rig.stage(get_preset("turn_left"), "v2")  # replaces the waiting v1
    rig.tick()
    del table
    gc.collect()
    assert ref() is None


def test_a_new_set_never_feeds_forward_another_sets_torque(profile, monkeypatch):
    """CPython gives a new object the id() of a collected one; with tables keyed by id() a new
    set could feed forward a dead set's torque. Here every id() in the engine's module is the
    same number, the worst case of that reuse: a set without a table must send none."""
    import gaitdeck.hardware.engine as engine_module

    monkeypatch.setattr(engine_module, "id", lambda obj: 1, raising=False)
    backend = RecordingBackend()
    rig = Rig(profile, backend=backend)
    table = np.full((2, 10, 6), 7.0)
    rig.engine.submit("stage", staged=StagedSet.of(get_preset("turn_left"), "old", table, table))
    rig.tick()
    rig.stage(get_preset("forward_walk"), "new")
    rig.engine.submit("start")
    rig.run_until(lambda: rig.engine.applied_version == "new")
    rig.run(20)
    assert backend.torques and all(t is None for t in backend.torques)


def test_the_entry_sway_feeds_forward_its_own_torque(profile):
    """Starting from stand, while the sway dominates the blend (weight over 1/2), the commands
    carry the sway's predicted torque (it had none: the sway was compiled on start)."""
    backend = RecordingBackend()
    rig = Rig(profile, backend=backend, config=EngineConfig(entry_cycles=2.0))
    n = 10
    sway_table = 100.0 + np.arange(n, dtype=float)[None, :, None] * np.ones((2, n, 6))
    staged = StagedSet.of(get_preset("forward_walk"), "v1", np.zeros((2, n, 6)), None, sway_table)
    rig.engine.submit("stage", staged=staged)
    rig.engine.submit("start")
    seen = 0
    while rig.engine.phase < 2.5:
        rig.tick()
        e = rig.engine
        mix = e.effective_mixture()
        if mix.dominant is staged.sway:
            np.testing.assert_array_equal(backend.torques[-1], sway_table[:, math.floor((e.phase % 1.0) * n)])
            seen += 1
        elif mix.dominant is e.stand:
            assert backend.torques[-1] is None  # the initial stand pose has no table
    assert seen > 100


def test_zero_stabiliser_gains_ignore_the_gyro(profile):
    quiet, shaken = Rig(profile), Rig(profile)
    shaken.backend.gyro = np.array([0.8, -0.5, 0.3])
    for rig in (quiet, shaken):
        rig.walk()
        rig.run(50)
    np.testing.assert_array_equal(quiet.goals, shaken.goals)


def test_stabiliser_adds_feedback_of_the_torso_rate(profile):
    """Section 4.4: gain x torso rate onto the roll goals (both legs), nothing else; the gains
    blend in with the set like any other scalar."""
    params = with_changes("forward_walk", gyro_hip_roll_gain=0.05, gyro_ankle_roll_gain=0.03)
    quiet, shaken = Rig(profile), Rig(profile)
    shaken.backend.gyro = np.array([0.5, 0.0, 0.0])  # rolling at 0.5 rad/s
    for rig in (quiet, shaken):
        rig.walk(params)
        rig.run(20)
    assert shaken.engine.state == "walking"
    diff = shaken.goals[-1] - quiet.goals[-1]
    np.testing.assert_allclose(diff[:, 1], 0.05 * 0.5, atol=1e-12)  # hip roll
    np.testing.assert_allclose(diff[:, 5], 0.03 * 0.5, atol=1e-12)  # ankle roll
    np.testing.assert_allclose(diff[:, [0, 2, 3, 4]], 0.0, atol=1e-12)
    assert_no_jump(shaken)


# ---------------------------------------------------------------------------- telemetry


def test_telemetry_ring_and_samples_since(profile):
    rig = Rig(profile, config=EngineConfig(telemetry_buffer=64, entry_cycles=0.0))
    e = rig.engine
    rig.run(10)
    got = e.samples_since(0)
    assert [s["seq"] for s in got] == list(range(1, 11))
    assert [s["tick"] for s in got] == list(range(1, 11))
    assert e.samples_since(10) == []
    assert [s["seq"] for s in e.samples_since(7)] == [8, 9, 10]
    rig.run(100)
    assert len(e.telemetry) == 64
    assert [s["seq"] for s in e.samples_since(0)] == list(range(47, 111))  # the newest that are kept
    s = got[-1]
    for key in ("t", "state", "phase", "applied_version", "ramp", "goal_rad", "measured_rad", "current_a",
                "gyro_rad_s", "fallen", "late_ms", "compute_ms"):
        assert key in s
    np.testing.assert_array_equal(s["goal_rad"], rig.backend.goals[10])
    # a reader waiting for the next sample is woken by the tick
    out = []
    th = threading.Thread(target=lambda: out.extend(e.samples_since(e.telemetry_seq, timeout_s=5.0)))
    th.start()
    time.sleep(0.05)
    rig.tick()
    th.join(5.0)
    assert [x["seq"] for x in out] == [111]


def test_status_reports_the_state(profile):
    rig = Rig(profile)
    rig.stage(get_preset("forward_walk"), "v1")
    rig.engine.submit("start")
    rig.run(30)
    s = rig.engine.status()
    assert s["state"] == "walking" and s["walking_version"] == "v1" and s["applied_version"] is None
    assert s["ramp"]["kind"] == "apply" and 0 < s["ramp"]["progress"] < 1
    assert s["rate_hz"] == 100.0 and s["backend"] == {"name": "ideal"}


# ---------------------------------------------------------------------------- the real-time loop


class FlakyBackend(IdealBackend):
    simulated_time = False

    def __init__(self, fail_at):
        super().__init__()
        self.fail_at = fail_at
        self.calls = 0

    def step(self, cmd, dt_s):
        self.calls += 1
        if self.calls == self.fail_at:
            raise RuntimeError("bus exploded")
        return super().step(cmd, dt_s)


def test_real_time_loop_keeps_absolute_deadlines_and_survives_an_error(profile):
    backend = FlakyBackend(fail_at=20)
    events = []
    engine = Engine(backend, profile, StagedSet.of(get_preset("march_in_place"), "init"), EngineConfig(rate_hz=100.0, entry_cycles=0.0),
                    on_event=events.append)
    t0 = time.perf_counter()
    engine.start_loop()
    try:
        deadline = time.monotonic() + 5.0
        while engine.tick_index < 60 and time.monotonic() < deadline:
            time.sleep(0.01)
        elapsed = time.perf_counter() - t0
        ticks = engine.tick_index + engine.missed_ticks
        assert engine.state == "fault" and engine.faults[0]["code"] == "engine"
        assert "bus exploded" in engine.reason
        assert engine.loop.alive
    finally:
        engine.stop_loop()
    assert backend.closed and engine.state == "closed"
    assert not engine.loop.alive
    # absolute deadlines: ticks (run + counted as missed) follow the wall clock, and engine time too
    assert abs(ticks - elapsed * 100.0) <= 3 + 0.1 * elapsed * 100.0
    assert engine.time_s == pytest.approx(engine.tick_index * 0.01 + engine.missed_ticks * 0.01, abs=1e-6)
    late = np.array(engine.lateness_s)
    assert late.size >= 60 and np.all(late >= 0) and np.all(late < 0.01)
    assert backend.calls >= 60  # it went on ticking after the error
    kinds = [e["event"] for e in events]
    assert kinds[0] == "standing" and "fault" in kinds


def test_a_late_tick_moves_the_gait_one_tick_and_the_backend_the_real_time(profile):
    """After a stall the loop runs one tick for the whole elapsed time (TickLoop passes
    (skip + 1) dt): engine time and the backend advance by it, but the phase by f dt and each
    goal by at most vmax dt of one nominal tick. The gait slows through a stall; it skipped
    ahead (12 ticks of gait at once) with the clamp widened to 12 vmax dt."""
    rig = Rig(profile)
    params = get_preset("forward_walk")
    staged = rig.walk(params)
    e = rig.engine
    rig.run_until(lambda: 0.2 < e.phase % 1.0 < 0.25)  # mid-step: the joints move fast
    late = 12
    for _ in range(10):
        q0, phase0, t0, backend_t0 = e.goal.copy(), e.phase, e.time_s, rig.backend.time_s
        rig.t[0] += late * DT
        e.heartbeat()
        e.tick(late * DT, late_s=0.004)
        assert e.phase - phase0 == pytest.approx(params.frequency * DT, rel=1e-9)
        assert np.all(np.abs(e.goal - q0) <= rig.vmax_dt + 1e-12)
        np.testing.assert_allclose(e.goal, goal_of(profile, [staged.gait], [1.0], e.phase), atol=1e-12)
        assert e.time_s - t0 == pytest.approx(late * DT) and rig.backend.time_s - backend_t0 == pytest.approx(late * DT)
        assert rig.samples()[-1]["late_ms"] == pytest.approx(4.0)
    assert e.state == "walking" and e.rate_limited_ticks == 0


class StallingBackend(IdealBackend):
    """A real-time robot whose bus stalls once for ``stall_s``."""

    simulated_time = False

    def __init__(self, stall_at, stall_s):
        super().__init__()
        self.stall_at, self.stall_s = stall_at, stall_s
        self.calls = 0
        self.dts: list[float] = []

    def step(self, cmd, dt_s):
        self.calls += 1
        self.dts.append(dt_s)
        if self.calls == self.stall_at:
            time.sleep(self.stall_s)
        return super().step(cmd, dt_s)


def _walk_through_a_stall(profile, backend, params, config=None):
    """The real-time loop walking ``params`` over ``backend`` for 60 ticks (one of them stalls)."""
    engine = Engine(backend, profile, StagedSet.of(get_preset("march_in_place"), "init"),
                    config or EngineConfig(entry_cycles=0.0))
    engine.open()
    engine.submit("stage", staged=StagedSet.of(params, "v1"))
    engine.submit("start")
    engine.start_loop()
    try:
        deadline = time.monotonic() + 5.0
        while backend.calls < 60 and time.monotonic() < deadline:
            engine.heartbeat()
            time.sleep(0.01)
    finally:
        engine.stop_loop()
    return engine


def test_the_loop_counts_a_stall_and_the_gait_slows_through_it(profile):
    params = get_preset("forward_walk")  # the same frequency as the initial march
    backend = StallingBackend(stall_at=30, stall_s=0.08)
    engine = _walk_through_a_stall(profile, backend, params)
    assert engine.missed_ticks >= 7 and max(backend.dts) >= 0.07  # the stall was counted and sent on
    walking = [s for s in engine.telemetry if s["state"] == "walking"]
    assert len(walking) >= 50
    phases = np.array([s["phase"] for s in walking])
    assert np.all(np.diff(phases) <= params.frequency * 0.01 * (1 + 1e-9))
    steps = np.abs(np.diff(np.array(backend.goals), axis=0))
    assert np.all(steps <= profile.max_joint_speed_rad_s * 0.01 + 1e-12)


# ---------------------------------------------------------------------------- where a staged set starts


def test_transition_origin_is_where_the_engine_starts_the_ramp(profile):
    """Standing: the held stand pose (the start ramps from it). Walking: the one set it walks at
    the first boundary a staged set may use, after any ramp (entry, apply) under way; stopping:
    the stand pose it returns to. Each checked against what the engine then does."""
    rig = Rig(profile, config=EngineConfig(entry_cycles=2.0))
    e = rig.engine
    origin = e.transition_origin()
    assert origin.walking is None and origin.stand is e.stand
    v1 = rig.stage(get_preset("forward_walk"), "v1")
    e.submit("start")
    rig.tick()
    assert e.ramp.kind == "entry" and e.ramp.start.parts == (origin.stand,)
    rig.run(7)
    # mid-entry: the entry (2 cycles) then the steps (2 cycles) end on the first tick past
    # phase 4; the first boundary a later tick crosses is 5
    origin = e.transition_origin()
    assert origin.walking.parts == (v1.gait,) and origin.phase == 5.0 and origin.stand is v1.stand
    v2 = rig.stage(get_preset("turn_left"), "v2")
    rig.run_until(lambda: e.ramp is not None and e.ramp.target is v2.gait)
    assert rig.events_of("applying")[-1]["at_phase"] == origin.phase
    assert e.ramp.start.parts == (v1.gait,)
    rig.run(3)
    origin = e.transition_origin()  # within the apply ramp of v2 (2 cycles from phase 5)
    assert origin.walking.parts == (v2.gait,) and origin.phase == 8.0 and origin.stand is v2.stand
    rig.run_until(lambda: e.ramp is None)
    origin = e.transition_origin()
    assert origin.walking.parts == (v2.gait,) and origin.phase == math.floor(e.phase) + 1
    e.submit("stop")
    rig.tick()
    origin = e.transition_origin()
    assert origin.walking is None and origin.stand is v2.stand
    rig.run_until(lambda: e.state == "standing")
    assert e.stand is origin.stand


# ---------------------------------------------------------------------------- random command sequences


FUZZ_SETS = ("forward_walk", "turn_left", "side_step_left", "march_in_place")


@pytest.mark.parametrize("seed", [0, 1, 9])  # 9 hit the Mixture.blend_to weight bug
def test_random_command_sequences_keep_the_invariants(profile, seed):
    """Any order of stage / start / stop / estop / reset and heartbeat loss, at any phase: the
    blend's weights sum to 1, no goal jumps, no IK fault with validated-shape sets, never raises."""
    rng = np.random.default_rng(seed)
    sets = [get_preset(n) for n in FUZZ_SETS] + [with_changes("march_in_place", frequency=1.0, hip_height=0.6)]
    rig = Rig(profile, config=EngineConfig(ramp_cycles=float(rng.choice([0.5, 1.0, 2.0])), entry_cycles=0.0))
    e = rig.engine
    heartbeat = True
    for _ in range(40):
        c = rng.choice(["stage", "start", "stop", "estop", "reset", "run", "run", "hb_loss", "hb_back"])
        if c == "stage":
            i = int(rng.integers(len(sets)))
            rig.stage(sets[i], f"s{i}")
        elif c in ("start", "stop", "estop", "reset"):
            e.submit(str(c))
        else:
            heartbeat = c != "hb_loss" if c.startswith("hb") else heartbeat
        rig.run(int(rng.integers(1, 50)), heartbeat=heartbeat)
        assert sum(e.effective_mixture().weights) == pytest.approx(1.0, abs=1e-9)
        assert e.state in ("standing", "walking", "estop")
    assert_no_jump(rig)
    g = rig.goals
    assert np.all(g <= profile.joint_max_rad + 1e-12) and np.all(g >= profile.joint_min_rad - 1e-12)


def test_start_from_stand_sways_with_both_feet_down_before_stepping(profile):
    """The entry: the sway alone over entry_cycles (no foot lifts), then the steps ramp in."""
    from gaitdeck.gait.player import feet_in_walk

    events: list[dict] = []
    t = [0.0]
    backend = IdealBackend()
    cfg = EngineConfig(entry_cycles=2.0, ramp_cycles=2.0)
    engine = Engine(backend, profile, StagedSet.of(get_preset("march_in_place"), "init"), cfg,
                    on_event=events.append, clock=lambda: t[0])
    engine.open()
    engine.submit("stage", staged=StagedSet.of(get_preset("forward_walk"), "v1"))
    engine.submit("start")
    lifts = []
    while engine.applied_version != "v1":
        t[0] += 0.01
        engine.heartbeat()
        engine.tick()
        mix = engine.effective_mixture()
        pos, _, _ = feet_in_walk(mix.parts, np.array([mix.weights]), np.array([engine.phase]))
        lifts.append((engine.phase, float(pos[..., 2].max())))
        assert engine.time_s < 30
    entry = [lift for ph, lift in lifts if ph < 2.0]
    assert entry and max(entry) == 0.0, "no foot leaves the ground while the sway comes in"
    assert max(lift for _, lift in lifts) > 0.01, "then the steps come in"
    applying = [e for e in events if e["event"] == "applying"]
    assert applying[0]["at_phase"] == 2.0
    steps = np.abs(np.diff(np.array(backend.goals), axis=0))
    assert np.all(steps <= profile.max_joint_speed_rad_s * 0.01 + 1e-12)


def test_the_entry_sway_does_not_slide_the_feet(profile):
    """FK of the goals the engine sends during the entry of side_step_left (whose y has
    anti-phase stepping terms): both feet stay flat on the ground and fixed relative to each
    other; only the body sways over them."""
    from gaitdeck.kinematics.leg_fk import foot_pose_in_hip

    params = get_preset("side_step_left")
    rig = Rig(profile, initial="side_step_left", config=EngineConfig(entry_cycles=1.0))
    rig.stage(params, "v1")
    rig.engine.submit("start")
    start = len(rig.backend.goals)
    rig.run_until(lambda: rig.engine.ramp is not None and rig.engine.ramp.kind == "apply")
    q = rig.goals[start:-1]  # the entry's goals, (N, 2, 6)
    hy = hip_y_of(profile)
    feet = []
    for leg in range(2):
        h = foot_pose_in_hip(profile, q[:, leg])
        feet.append(np.array([0.0, hy[leg], params.hip_height]) + h[:, :3, 3])  # torso_pitch 0
    rel = feet[1] - feet[0]
    np.testing.assert_allclose(rel, np.broadcast_to([0.0, params.stance_width, 0.0], rel.shape), atol=1e-9)
    np.testing.assert_allclose(feet[0][:, 2], 0.0, atol=1e-9)
    assert np.ptp(feet[0][:, 1]) > 0.05  # it did sway
    assert_no_jump(rig)


def test_a_simulated_robot_runs_in_lockstep_through_a_stall_and_catches_up(profile):
    """Physics backend: every tick is one nominal dt of simulated time whatever the wall clock
    did, never a long step with the gait held (which made the simulated robot fall on a loaded
    machine); the ticks a stall held up run back to back until the simulation is on real time
    again, so the lag does not add up stall after stall."""
    params = get_preset("forward_walk")
    backend = StallingBackend(stall_at=30, stall_s=0.08)
    backend.simulated_time = True
    engine = _walk_through_a_stall(profile, backend, params)
    assert engine.missed_ticks == 0 and max(engine.lateness_s) >= 0.07  # late, then made up
    assert engine.sim_given_up_s == 0.0 and engine.sim_lag_s == pytest.approx(engine.lateness_s[-1])
    assert np.allclose(backend.dts, 0.01)  # never a long step
    assert engine.time_s == pytest.approx(0.01 * engine.tick_index)
    walking = [s for s in engine.telemetry if s["state"] == "walking"]
    phases = np.array([s["phase"] for s in walking])
    assert np.allclose(np.diff(phases), params.frequency * 0.01, rtol=1e-6)  # no slowed tick either


# ---------------------------------------------------------------------------- answers to commands


class Answers:
    """``reply`` callbacks of submitted commands, in the order the engine answered them."""

    def __init__(self):
        self.got: list[tuple[bool, list[str], str]] = []

    def __call__(self, done, reasons, detail):
        self.got.append((done, list(reasons), detail))

    @property
    def last(self):
        return self.got[-1]


def test_a_start_is_answered_with_the_engines_decision_in_each_state(profile):
    """The reasons an operator must see: nothing pushed, an e-stop / fault / fall, a stand-down
    under way; a start while walking is no refusal (a set pushed meanwhile applies at the next
    cycle boundary)."""
    rig = Rig(profile)
    e, answers = rig.engine, Answers()
    e.submit("start", reply=answers)
    rig.tick()
    assert answers.last == (False, ["no parameter set pushed yet: push one first"], "standing")
    assert rig.events_of("refused")[-1] == {**rig.events_of("refused")[-1], "command": "start",
                                            "reasons": answers.last[1]}
    rig.stage(get_preset("forward_walk"), "v1")
    e.submit("start", reply=answers)
    rig.tick()
    assert answers.last == (True, [], "walking v1") and e.state == "walking"
    e.submit("start", reply=answers)
    rig.tick()
    assert answers.last == (True, [], "walking already") and len(rig.events_of("refused")) == 1
    e.submit("stop", reply=answers)
    rig.tick()
    assert answers.last == (True, [], "stopping: finishing the cycle, then standing")
    e.submit("start", reply=answers)
    rig.tick()
    done, reasons, state = answers.last
    assert not done and state == "walking" and "stopping" in reasons[0] and "once it stands" in reasons[0]
    e.submit("estop")
    e.submit("start", reply=answers)
    rig.tick()
    done, reasons, state = answers.last
    assert not done and state == "estop" and reasons[0].startswith("the robot is in estop (e-stop") \
        and reasons[0].endswith("reset first")
    e.submit("reset", reply=answers)
    rig.tick()
    assert answers.last == (True, [], "standing (reset from estop)")
    e.submit("reset", reply=answers)
    e.submit("stop", reply=answers)
    rig.tick()
    assert answers.got[-2:] == [(True, [], "nothing to reset (standing)"),
                                (True, [], "not walking (standing): nothing to stop")]


def test_a_start_after_the_staged_set_was_abandoned_names_it(profile):
    """The set pushed while standing was dropped by an e-stop: "no parameter set pushed" would
    tell the operator the push never happened."""
    rig = Rig(profile)
    e, answers = rig.engine, Answers()
    rig.stage(get_preset("forward_walk"), "v7")
    rig.tick()
    e.submit("estop")
    e.submit("reset")
    e.submit("start", reply=answers)
    rig.tick()
    assert rig.events_of("abandoned")[-1]["version"] == "v7"
    assert answers.last == (False, ["nothing to walk: v7 was dropped by the estop: push it again"], "standing")
    rig.stage(get_preset("forward_walk"), "v8")  # pushed again: it walks
    e.submit("start", reply=answers)
    rig.tick()
    assert answers.last == (True, [], "walking v8")


def test_a_cancelled_ticket_is_never_carried_out(profile):
    """The bridge answered "engine_timeout": the command must not run when the engine comes back."""
    from gaitdeck.hardware.engine import Ticket

    rig = Rig(profile)
    e, answers = rig.engine, Answers()
    rig.stage(get_preset("forward_walk"), "v1")
    rig.tick()
    late = Ticket()
    e.submit("start", reply=answers, ticket=late)
    assert late.cancel() and not late.take()
    rig.tick()
    assert e.state == "standing" and answers.got == []
    taken = Ticket()
    e.submit("start", reply=answers, ticket=taken)
    rig.tick()
    assert taken.state == "taken" and not taken.cancel() and e.state == "walking" and answers.last[0]


def test_the_status_says_why_the_robot_stood_down(profile):
    rig = Rig(profile)
    e = rig.engine
    rig.walk()
    e.submit("stop")
    rig.tick()
    assert e.status()["reason"] == "stop: finishing the cycle, then standing"
    rig.run_until(lambda: e.state == "standing")
    assert e.status()["reason"] == "stood down after a stop"
    assert rig.events_of("standing")[-1]["cause"] == "stop"
    e.submit("start")
    rig.tick()
    assert e.status()["reason"] == ""
    rig.run_until(lambda: bool(rig.events_of("watchdog")), heartbeat=False)
    assert e.status()["reason"].startswith("watchdog: no heartbeat for 0.5 s")
    rig.run_until(lambda: e.state == "standing", heartbeat=False)
    assert e.status()["reason"] == "stood down: heartbeat lost (watchdog)"
    assert rig.events_of("standing")[-1]["cause"] == "watchdog"


def test_the_status_phase_is_within_the_cycle_and_cycles_count_them(profile):
    rig = Rig(profile)
    e = rig.engine
    rig.walk()
    rig.run_until(lambda: e.phase > 3.25)
    s = e.status()
    assert s["cycles"] == e.phase and 0.0 <= s["phase"] < 1.0
    assert s["phase"] == pytest.approx(e.phase - math.floor(e.phase), abs=1e-12)


def test_a_simulated_robot_gives_up_what_a_stall_holds_beyond_the_catch_up(profile):
    """Beyond ``lockstep_catchup_s`` behind, the simulation gives the time up (counted in
    missed_ticks and sim_lag_s) rather than run an ever longer burst."""
    params = get_preset("forward_walk")
    backend = StallingBackend(stall_at=30, stall_s=0.08)
    backend.simulated_time = True
    engine = _walk_through_a_stall(profile, backend, params, EngineConfig(entry_cycles=0.0, lockstep_catchup_s=0.03))
    # 0.08 s held, 0.03 s made up: about 5 ticks given up (more if this machine stalled too)
    assert engine.missed_ticks >= 4 and engine.sim_given_up_s == pytest.approx(engine.missed_ticks * 0.01)
    assert engine.sim_lag_s >= engine.sim_given_up_s
    assert max(engine.lateness_s) <= 0.03 + 1e-9  # never further behind than the catch-up
    assert np.allclose(backend.dts, 0.01)
    assert engine.time_s == pytest.approx(0.01 * engine.tick_index)
    walking = [s for s in engine.telemetry if s["state"] == "walking"]
    phases = np.array([s["phase"] for s in walking])
    assert np.allclose(np.diff(phases), params.frequency * 0.01, rtol=1e-6)  # no slowed tick either
