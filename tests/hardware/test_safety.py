"""Push validation (hardware/safety.py): the analysis, the stand pose and the transition check.

Known-good and known-bad sets come from the presets (the han_figs preset and forward_walk
without its sway are the dissertation's own examples of gaits that fail); the transition
check is compared with what the engine actually plays for the same change.
"""

import json

import numpy as np
import pytest

from gaitdeck.gait.analysis import AnalysisOptions, analyze
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset, preset_names
from gaitdeck.hardware import protocol
from gaitdeck.hardware.engine import Engine, EngineConfig, StagedSet, TransitionOrigin
from gaitdeck.gait.player import (CompiledGait, Mixture, hip_y_of, joint_goals, smoothstep, stand_params,
                                           sway_params)
from gaitdeck.hardware.safety import (SafetyConfig, check_transition, describe_changes, ramp_goals, stand_down_goals,
                                      validate_push)

from tests.support.ideal_backend import IdealBackend

GOOD = [n for n in preset_names() if n != "han_figs_4_9_to_4_11"]


def doc_of(name: str, **changes) -> dict:
    doc = get_preset(name).model_dump(mode="json")
    doc.update(changes)
    return doc


def params_of(name: str, **changes) -> GaitParams:
    return GaitParams.model_validate(doc_of(name, **changes))


@pytest.mark.parametrize("name", GOOD)
def test_presets_are_accepted_and_staged(profile, name):
    verdict = validate_push(doc_of(name), f"{name}-1", profile)
    assert verdict.accepted, verdict.reasons
    assert verdict.reasons == [] and verdict.errors == []
    assert verdict.summary["ok"] and verdict.summary["min_zmp_margin_m"] >= SafetyConfig().min_zmp_margin_m
    staged = verdict.staged
    assert staged.gait.version == f"{name}-1" and staged.gait.params == get_preset(name)
    assert staged.stand.params == stand_params(get_preset(name))
    n = verdict.summary["samples"]
    assert staged.torque_nm.shape == (2, n, 6) and staged.stand_torque_nm.shape[0::2] == (2, 6)
    json.loads(protocol.dumps(verdict.to_dict()))  # the answer crosses the wire


def test_han_figs_preset_is_refused_with_its_reasons(profile):
    verdict = validate_push(get_preset("han_figs_4_9_to_4_11"), "han", profile)
    assert not verdict.accepted and verdict.staged is None
    text = " | ".join(verdict.reasons)
    # the feet fight each other (section 4.3); its ZMP margin (8 mm at 100 Hz) is no reason:
    # the ZMP refusal is forward_walk without sway below
    assert "double support" in text
    assert verdict.summary is not None and not verdict.summary["ok"]
    assert verdict.to_dict()["reasons"] == verdict.reasons


def test_forward_walk_without_sway_is_refused(profile):
    doc = doc_of("forward_walk")
    doc["y"] = {"legs": "in_phase", "terms": []}
    verdict = validate_push(doc, "nosway", profile)
    assert not verdict.accepted
    assert any("ZMP" in r and "outside" in r for r in verdict.reasons)
    assert verdict.summary["min_zmp_margin_m"] < -0.01


def test_margin_threshold_is_the_bridges(profile):
    ok = validate_push(get_preset("forward_walk"), "a", profile)
    margin = ok.summary["min_zmp_margin_m"]
    strict = validate_push(get_preset("forward_walk"), "a", profile, config=SafetyConfig(min_zmp_margin_m=margin + 0.002))
    assert ok.accepted and not strict.accepted
    assert any("too close to the edge" in r for r in strict.reasons)


def test_bad_documents_are_refused_with_the_field_never_raised(profile):
    v = validate_push(doc_of("forward_walk", frequency="fast"), "x", profile)
    assert not v.accepted and v.errors[0]["field"] == "frequency" and v.reasons[0].startswith("frequency:")
    v = validate_push(doc_of("forward_walk", frequency=9.0), "x", profile)
    assert not v.accepted and v.errors[0]["field"] == "frequency"
    doc = doc_of("forward_walk")
    doc["x"]["terms"][0]["amplitude"] = float("nan")
    v = validate_push(doc, "x", profile)
    assert not v.accepted and v.errors[0]["field"] == "x.terms.0.amplitude"
    v = validate_push(doc_of("forward_walk", extra=1), "x", profile)
    assert not v.accepted and v.errors[0]["field"] == "extra"
    v = validate_push([1, 2], "x", profile)
    assert not v.accepted and v.reasons
    v = validate_push(doc_of("forward_walk", hip_height=0.75), "x", profile)  # straight leg is 0.68 m
    assert not v.accepted and v.reasons[0].startswith("hip_height:")


def test_unreachable_set_is_refused(profile):
    doc = doc_of("forward_walk", hip_height=0.67, x_offset=0.1)
    doc["x"] = {"legs": "anti_phase", "terms": [{"amplitude": 0.15, "multiple": 1, "phase": 0.0}]}
    v = validate_push(doc, "far", profile)
    assert not v.accepted and v.reasons[0].startswith("unreachable:") and "foot" in v.reasons[0]


def test_a_transition_too_fast_for_the_servos_is_refused(profile):
    current = Mixture.single(CompiledGait.of(get_preset("march_in_place"), "m"))
    target = get_preset("side_step_left")
    slow = validate_push(target, "s", profile, current=current)
    assert slow.accepted, slow.reasons
    fast = validate_push(target, "s", profile, current=current, engine=EngineConfig(ramp_cycles=0.02))
    assert not fast.accepted
    assert fast.reasons and all(r.startswith("the ramp into this set needs") for r in fast.reasons)
    assert "rad/s" in fast.reasons[0] and "its servos give" in fast.reasons[0]
    assert fast.summary["ok"]  # the set itself is fine: only its arrival is not


def test_check_transition_names_the_stand_down(profile):
    staged = StagedSet.of(get_preset("forward_walk"), "v")
    reasons = check_transition(profile, None, staged, SafetyConfig(), EngineConfig(stand_ramp_cycles=0.01))
    assert reasons and any(r.startswith("the stand-down from phase") for r in reasons)
    assert check_transition(profile, None, staged, SafetyConfig()) == []


def test_ramp_goals_start_and_end_on_the_two_sets(profile):
    a = CompiledGait.of(get_preset("forward_walk"))
    b = CompiledGait.of(params_of("turn_left", frequency=0.9))
    start = Mixture.single(a)
    q, excess, dt = ramp_goals(profile, start, b, 2.0, 100.0, start_phase=0.0)
    assert dt == 0.01 and not excess.any()
    hy = hip_y_of(profile)
    q0, _ = joint_goals(profile, hy, (a,), np.ones((1, 1)), np.zeros(1))
    np.testing.assert_allclose(q[:, 0], q0[:, 0], atol=1e-12)
    # phase at the blended frequency, tick by tick, until the weight reaches 1
    phase, n = 0.0, 1
    while smoothstep(phase / 2.0) < 1.0:
        w = float(smoothstep(phase / 2.0))
        phase += ((1 - w) * a.scalars[0] + w * b.scalars[0]) * dt
        n += 1
    assert q.shape == (2, n, 6)
    q1, _ = joint_goals(profile, hy, (b,), np.ones((1, 1)), np.array([phase]))
    np.testing.assert_allclose(q[:, -1], q1[:, 0], atol=1e-12)


def test_the_transition_check_sees_what_the_engine_plays(profile):
    """Steps of the ramp the check generates match the steps the engine sends for the same
    change (forward_walk -> turn_left at a cycle boundary): it checks the real motion."""
    v1, v2 = get_preset("forward_walk"), params_of("turn_left", frequency=0.8)
    q, _, _ = ramp_goals(profile, Mixture.single(CompiledGait.of(v1)), CompiledGait.of(v2), 2.0, 100.0)
    checked = np.abs(np.diff(q, axis=1)).max(axis=(0, 1))

    backend, t = IdealBackend(), [0.0]
    engine = Engine(backend, profile, StagedSet.of(v1, "init"), EngineConfig(), clock=lambda: t[0])
    engine.open()
    engine.submit("stage", staged=StagedSet.of(v1, "v1"))
    engine.submit("start")

    def run_until(pred):
        for _ in range(3000):
            t[0] += 0.01
            engine.heartbeat()
            engine.tick()
            if pred():
                return
        raise AssertionError("not reached")

    run_until(lambda: engine.applied_version == "v1")
    engine.submit("stage", staged=StagedSet.of(v2, "v2"))
    run_until(lambda: engine.ramp is not None)
    i0 = len(backend.goals) - 1
    run_until(lambda: engine.applied_version == "v2")
    played = np.abs(np.diff(np.array(backend.goals[i0:]), axis=0)).max(axis=(0, 1))
    np.testing.assert_allclose(played, checked, rtol=0.05, atol=2e-4)


def test_describe_changes(profile):
    old = get_preset("forward_walk")
    assert describe_changes(old, old) == []
    doc = old.model_dump(mode="json")
    doc["x"]["terms"][0]["amplitude"] = 0.05
    doc["hip_height"] = 0.6
    doc["yaw"]["terms"] = [{"amplitude": 0.1, "multiple": 1, "phase": 0.0}]
    changes = describe_changes(old, GaitParams.model_validate(doc))
    by_field = {c["field"]: (c["from"], c["to"]) for c in changes}
    assert by_field["x.terms.0.amplitude"] == (0.0555, 0.05)
    assert by_field["hip_height"] == (0.59, 0.6)
    assert by_field["yaw.terms.0.amplitude"] == (None, 0.1)
    assert by_field["yaw.terms.0.multiple"] == (None, 1)
    assert all(f.startswith(("x.", "hip_height", "yaw.")) for f in by_field)
    v = validate_push(doc, "v2", profile, previous=old)
    assert v.changes == changes


# ---------------------------------------------------------------------------- from where the engine really starts


class Tick:
    """An engine over the ideal backend, ticked with a fake clock."""

    def __init__(self, profile, initial: StagedSet, config: EngineConfig):
        self.t = [0.0]
        self.events: list[dict] = []
        self.backend = IdealBackend()
        self.engine = Engine(self.backend, profile, initial, config, on_event=self.events.append,
                             clock=lambda: self.t[0])
        self.engine.open()
        self.heartbeats = True  # False: the operator's heartbeats stop (the watchdog trips 0.5 s later)

    def until(self, pred, max_ticks=5000):
        for _ in range(max_ticks):
            self.t[0] += self.engine.config.dt_s
            if self.heartbeats:
                self.engine.heartbeat()
            self.engine.tick()
            if pred():
                return
        raise AssertionError("not reached")


TALL, LOW = params_of("march_in_place", hip_height=0.66), params_of("march_in_place", hip_height=0.57)


def test_the_start_is_checked_from_the_stand_pose_the_robot_holds(profile):
    """Standing in a tall set's stand pose, a low set is pushed with a quick entry (0.2 cycle).
    The engine starts from the pose it holds (ramp_plan.RampPlan.start, which Engine._start plays), not from the new set's own:
    from its own pose the sway-in is slow (the old check passed), from the tall pose the knees
    would need more than the servos give, and the played entry indeed hits the speed clamp."""
    engine_cfg, safety = EngineConfig(entry_cycles=0.2), SafetyConfig()
    rig = Tick(profile, StagedSet.of(TALL, "tall"), engine_cfg)
    e = rig.engine
    old = validate_push(LOW, "low", profile, None, safety, engine=engine_cfg)  # what the bridge checked while standing
    assert old.accepted, old.reasons
    origin = e.transition_origin()
    assert origin.walking is None and origin.stand is e.stand and origin.stand.version == "stand:tall"
    new = validate_push(LOW, "low", profile, origin, safety, engine=engine_cfg)
    assert not new.accepted and new.summary["ok"]
    assert new.reasons and all(r.startswith("the sway-in from the stand pose held (stand:tall) needs")
                               for r in new.reasons), new.reasons
    # the reverse: standing in the low set's own pose, the same push is fine
    assert validate_push(LOW, "low", profile, origin_standing_in(profile, LOW, engine_cfg), safety,
                         engine=engine_cfg).accepted
    # what the check refused is what the engine plays: its entry starts from the held pose
    e.submit("stage", staged=old.staged)
    e.submit("start")
    rig.until(lambda: e.ramp is not None)
    assert e.ramp.kind == "entry" and e.ramp.start.parts == (origin.stand,) and e.ramp.target is old.staged.sway
    rig.until(lambda: e.ramp.kind != "entry")
    assert e.rate_limited_ticks > 0  # the servos could not have followed: the clamp had to hold the goals back


def origin_standing_in(profile, params, config):
    """The origin of an engine standing in the stand pose of ``params``."""
    rig = Tick(profile, StagedSet.of(params, "own"), config)
    return rig.engine.transition_origin()


def test_a_push_during_a_ramp_is_checked_from_where_that_ramp_ends(profile):
    """Pushed early in the start of a low set (from a tall stand pose), a tall set: the bridge
    checked the ramp from the blend at push time (still nearly the tall stand pose: fine), but
    the engine starts it only once the low set is fully in, at the next boundary after that
    ramp, from the low set: with quick apply ramps (0.3 cycle) too fast for the knees."""
    engine_cfg, safety = EngineConfig(ramp_cycles=0.3, entry_cycles=2.0), SafetyConfig()
    rig = Tick(profile, StagedSet.of(TALL, "tall"), engine_cfg)
    e = rig.engine
    low = validate_push(LOW, "low", profile, e.transition_origin(), safety, engine=engine_cfg)
    assert low.accepted, low.reasons
    e.submit("stage", staged=low.staged)
    e.submit("start")
    rig.until(lambda: e.phase > 0.2)
    assert e.ramp.kind == "entry"
    old = validate_push(TALL, "tall2", profile, e.effective_mixture(), safety, engine=engine_cfg)  # the bridge's check before transition_origin
    assert old.accepted, old.reasons
    origin = e.transition_origin()
    assert origin.walking.parts == (low.staged.gait,) and origin.stand is low.staged.stand
    new = validate_push(TALL, "tall2", profile, origin, safety, engine=engine_cfg)
    assert not new.accepted
    assert new.reasons and all(r.startswith(f"the ramp into this set from low at phase {origin.phase:g} needs")
                               for r in new.reasons), new.reasons
    # the engine does start it there, from that set, and the ramp is too fast to follow
    e.submit("stage", staged=old.staged)
    rig.until(lambda: e.ramp is not None and e.ramp.target is old.staged.gait)
    applying = [x for x in rig.events if x["event"] == "applying"][-1]
    assert applying["version"] == "tall2" and applying["at_phase"] == origin.phase
    assert e.ramp.start.parts == (low.staged.gait,)
    limited = e.rate_limited_ticks
    rig.until(lambda: e.ramp is None)
    assert e.rate_limited_ticks > limited


def test_a_stop_before_the_boundary_is_checked_too(profile):
    """Pushed while walking, a set applies on start if a stop comes first: from the stand pose
    the stop returns to. That start is checked and named."""
    engine_cfg, safety = EngineConfig(entry_cycles=0.2), SafetyConfig()
    rig = Tick(profile, StagedSet.of(LOW, "low"), engine_cfg)
    e = rig.engine
    e.submit("stage", staged=StagedSet.of(LOW, "low"))
    e.submit("start")
    rig.until(lambda: e.state == "walking" and e.ramp is None)
    origin = e.transition_origin()
    assert origin.walking is not None and origin.stand.version == "stand:low"
    v = validate_push(TALL, "tall", profile, origin, safety, engine=engine_cfg)
    assert not v.accepted
    assert any(r.startswith("the sway-in from the stand pose a stop returns to (stand:low) needs") for r in v.reasons)
    assert not any(r.startswith("the ramp into this set") for r in v.reasons)  # walking into it is fine


def test_an_unstable_entry_sway_is_refused(profile):
    """A quick side step (1.1 Hz, small sway) whose steps are stable (margin over 5 mm) but whose
    sway alone, both feet down, puts the ZMP outside the double-support polygon: the engine
    plays that sway in full when it starts from stand, so the set is refused for it."""
    doc = doc_of("side_step_left", frequency=1.1, stance_width=0.18)
    doc["y"]["terms"][0]["amplitude"] = 0.04
    v = validate_push(doc, "quick", profile)
    assert not v.accepted and v.summary["ok"] and v.summary["min_zmp_margin_m"] >= SafetyConfig().min_zmp_margin_m
    assert v.reasons and all(r.startswith("its entry sway: ") for r in v.reasons), v.reasons
    assert any("ZMP" in r and "outside the support polygon" in r for r in v.reasons)
    sway = analyze(sway_params(GaitParams.model_validate(doc)), profile)
    assert sway.contact.all()  # the sway is analysed as what it is: both feet down all cycle
    # an engine that never plays the sway (no entry) does not need it
    assert validate_push(doc, "quick", profile, engine=EngineConfig(entry_cycles=0.0)).accepted


def test_the_entry_sway_is_staged_with_its_torque(profile):
    p = get_preset("forward_walk")
    v = validate_push(p, "v1", profile)
    assert v.accepted
    expected = analyze(sway_params(p), profile, AnalysisOptions(zmp_margin_threshold_m=SafetyConfig().min_zmp_margin_m))
    assert v.staged.sway.params == sway_params(p)
    np.testing.assert_array_equal(v.staged.sway_torque_nm, expected.joint_torques)
    np.testing.assert_array_equal(v.staged.torque_nm, analyze(p, profile).joint_torques)


def test_a_set_checked_against_a_stale_origin_is_refused_by_the_engine(profile):
    """Validated while standing, the set arrives after the robot started walking another one:
    its ramp would start from that walk, which nobody checked; the engine refuses it."""
    rig = Tick(profile, StagedSet.of(get_preset("march_in_place"), "init"), EngineConfig(entry_cycles=0.0))
    e = rig.engine
    v = validate_push(get_preset("turn_left"), "v2", profile, e.transition_origin(), engine=e.config)
    assert v.accepted and v.staged.origin is not None
    e.submit("stage", staged=StagedSet.of(get_preset("forward_walk"), "v1"))
    e.submit("start")
    rig.until(lambda: e.state == "walking")
    e.submit("stage", staged=v.staged)
    rig.until(lambda: True)
    refused = [x for x in rig.events if x["event"] == "refused"]
    assert refused and refused[-1]["version"] == "v2" and "changed while the set was validated" in refused[-1]["reasons"][0]
    assert e.staged is None
    # validated against the walk it meets, the same set is staged
    v = validate_push(get_preset("turn_left"), "v2", profile, e.transition_origin(), engine=e.config)
    e.submit("stage", staged=v.staged)
    rig.until(lambda: True)
    assert e.staged is v.staged and rig.events[-1]["event"] == "staged"


# ---------------------------------------------------------------------------- stand-downs that cut a ramp short


def walking(profile, params, version, config=None):
    """A rig walking ``params`` (fully applied) and where a set pushed now would start."""
    rig = Tick(profile, StagedSet.of(params, f"{version}-init"), config or EngineConfig())
    rig.engine.submit("stage", staged=StagedSet.of(params, version))
    rig.engine.submit("start")
    rig.until(lambda: rig.engine.applied_version == version)
    return rig, rig.engine.transition_origin()


def march(hip_height, frequency, sway):
    doc = doc_of("march_in_place", hip_height=hip_height, frequency=frequency)
    doc["y"]["terms"][0]["amplitude"] = sway
    return GaitParams.model_validate(doc)


#: a quick, crouched march: 1.05 Hz, hips at 0.57 m, 4 cm of sway (a quicker cadence needs less)
QUICK = march(0.57, 1.05, 0.04)


def test_a_stand_down_that_cuts_a_ramp_short_is_checked(profile):
    """Walking a quick crouched march, the tall slow march (TALL) is pushed. Both sets are
    fine, so are the ramp from one to the other and the stand-downs from either set: the old
    check accepted the push. But half a cycle into the ramp the blend is still 84 % the quick
    march (knees bent, phase running at nearly 1.05 Hz), and a lost heartbeat there (the
    dashboard killed) stands the robot down from that blend into TALL's stand pose in half a
    cycle: the right knee, bent 1.35 rad under the foot coming down, straightens to 0.52 rad
    in 0.62 s while the step's own motion still runs, 2.58 rad/s at its peak, more than the
    check allows (90 % of the servos' no-load speed, 2.29 rad/s). The engine plays exactly
    that, and has to clamp it; a stop a cycle in (2.24 rad/s) is just fine.

    No pair of the shipped presets does this (they share a hip height within 4 cm and a
    frequency: test_the_walking_presets_are_accepted_...); both sets here are the march
    preset with the two things an operator tunes first, the hip height and the cadence (and
    the sway the analysis needs for that cadence), each accepted on its own."""
    for params in (QUICK, TALL):
        assert validate_push(params, "own", profile).accepted
    rig, origin = walking(profile, QUICK, "quick")
    e = rig.engine
    verdict = validate_push(TALL, "tall", profile, origin)
    assert not verdict.accepted and verdict.summary["ok"]
    assert verdict.reasons and all(
        r.startswith(f"the stand-down after a lost heartbeat 0.5 cycles into the ramp into this set from quick at "
                     f"phase {origin.phase:g} needs") and "knee" in r for r in verdict.reasons), verdict.reasons
    # nothing else is: not the ramp, nor the stand-downs from TALL itself; nor a start from stand
    assert validate_push(TALL, "tall", profile, TransitionOrigin(None, 0.0, origin.stand)).accepted
    # the engine stands down from that blend: heartbeats stop just before the ramp starts, the
    # watchdog trips in its first half cycle, the robot stands from the next half-cycle boundary
    e.submit("stage", staged=StagedSet.of(TALL, "tall"))
    rig.until(lambda: e.phase > origin.phase - 0.4)
    rig.heartbeats = False
    rig.until(lambda: e.ramp is not None and e.ramp.kind == "apply")
    assert e.ramp.start_phase == origin.phase and e.rate_limited_ticks == 0
    rig.until(lambda: e.ramp.kind == "stand")
    assert e.ramp.start_phase == origin.phase + 0.5 and e.ramp.target is e.walk.stand and e.walk.gait.version == "tall"
    a = float(smoothstep(0.5 / 2.0))  # the blend stood down from: still mostly the quick march
    assert e.ramp.start.parts == (origin.walking.parts[0], e.walk.gait)
    np.testing.assert_allclose(e.ramp.start.weights, (1 - a, a))
    assert [(x["event"], x.get("version")) for x in rig.events if x["event"] in ("watchdog", "interrupted")] == \
        [("watchdog", None), ("interrupted", "tall")]
    rig.until(lambda: e.state == "standing")
    assert e.rate_limited_ticks > 0  # the servos could not have followed: the clamp held the goals back
    # walked to its end, the same ramp needs no clamp
    rig, origin = walking(profile, QUICK, "quick")
    rig.engine.submit("stage", staged=StagedSet.of(TALL, "tall"))
    rig.until(lambda: rig.engine.applied_version == "tall")
    assert rig.engine.rate_limited_ticks == 0


def test_every_boundary_a_ramp_crosses_is_a_stand_down_checked(profile):
    """The boundaries: each half cycle a tick of the ramp crosses, not the one it starts on."""
    a, b = StagedSet.of(get_preset("march_in_place"), "a"), StagedSet.of(get_preset("forward_walk"), "b")
    rate = EngineConfig().rate_hz

    def boundaries(start, target, cycles, at):
        return [x for x, _, _ in stand_down_goals(profile, start, target, cycles, rate, b.stand, 0.5, at)]

    assert boundaries(Mixture.single(a.gait), b.gait, 2.0, 5.0) == [5.5, 6.0, 6.5, 7.0]
    assert boundaries(Mixture.single(a.stand), b.sway, 2.0, 0.0) == [0.5, 1.0, 1.5, 2.0]  # the sway-in
    assert boundaries(Mixture.single(b.sway), b.gait, 2.0, 2.0) == [2.5, 3.0, 3.5, 4.0]
    assert boundaries(Mixture.single(b.sway), b.gait, 2.0, 0.2) == [0.5, 1.0, 1.5, 2.0]
    assert boundaries(Mixture.single(a.gait), b.gait, 0.3, 5.0) == []  # over before the next half cycle
    # one reason per boundary, named: with no time to stand down, every one fails
    reasons = check_transition(profile, TransitionOrigin(Mixture.single(a.gait), 5.0, a.stand), b,
                               SafetyConfig(), EngineConfig(stand_ramp_cycles=0.02))
    named = {r.split(" into ")[0] for r in reasons if r.startswith("the stand-down after")
             and "into the ramp into this set from a at phase 5" in r}
    assert named == {"the stand-down after a lost heartbeat 0.5 cycles", "the stand-down after a stop 1 cycle",
                     "the stand-down after a lost heartbeat 1.5 cycles", "the stand-down after a stop 2 cycles"}


@pytest.mark.parametrize("cut", ["stop", "watchdog"])
def test_the_stand_downs_checked_are_the_ones_the_engine_plays(profile, cut):
    """A stop (or a lost heartbeat) during the apply ramp forward_walk -> turn_left, and
    during the sway-in from a held stand pose of another height: the goals the engine sends
    from the ramp's last tick to standing are the ones stand_down_goals generates, tick for
    tick."""
    config = EngineConfig()
    v2 = StagedSet.of(params_of("turn_left", frequency=0.8), "v2")
    rig, origin = walking(profile, get_preset("forward_walk"), "v1", config)
    cases = [(rig, origin.walking, v2.gait, config.ramp_cycles, origin.phase, v2, 1.0)]
    held = Tick(profile, StagedSet.of(TALL, "tall"), config)  # standing tall; starts a low set
    low = StagedSet.of(LOW, "low")
    cases.append((held, Mixture.single(held.engine.stand), low.sway, config.entry_cycles, 0.0, low, 1.0))
    for rig, start, target, cycles, at, staged, into in cases:
        e = rig.engine
        b = at + into + (0.5 if cut == "watchdog" else 0.0)
        expected = {x: q for x, q, _ in stand_down_goals(profile, start, target, cycles, config.rate_hz, staged.stand,
                                                         config.stand_ramp_cycles, at)}[b]
        e.submit("stage", staged=staged)
        if e.state == "standing":
            e.submit("start")
        rig.until(lambda: e.ramp is not None and e.ramp.target is target)
        if cut == "stop":
            rig.until(lambda: e.phase > b - 1.0)
            e.submit("stop")
        else:  # trips 0.5 s later: 0.2 to 0.4 cycle before b at these frequencies
            rig.until(lambda: e.phase > b - 0.5 - 0.45 * e.effective_mixture().frequency_hz)
            rig.heartbeats = False
        rig.until(lambda: e.ramp.kind == "stand")
        assert e.ramp.start_phase == b and e.ramp.target is staged.stand
        first = len(rig.backend.goals) - 2  # the ramp's last tick
        rig.until(lambda: e.state == "standing")
        played = np.array(rig.backend.goals[first:])
        assert played.shape[0] == expected.shape[1]
        np.testing.assert_allclose(played, np.moveaxis(expected, 1, 0), atol=1e-4)


def test_the_walking_presets_are_accepted_from_standing_and_from_walking_each_other(profile):
    """Every walking preset, pushed to an engine standing in (or walking) any walking preset,
    with the mid-ramp stand-downs checked, from where that engine would really start it."""
    assert len(GOOD) == 4
    pushed = {name: get_preset(name) for name in GOOD}
    for frm in GOOD:
        standing = Tick(profile, StagedSet.of(get_preset(frm), frm), EngineConfig()).engine.transition_origin()
        rig, walked = walking(profile, get_preset(frm), frm)
        assert standing.walking is None and walked.walking is not None
        for origin in (standing, walked):
            for name, params in pushed.items():
                verdict = validate_push(params, name, profile, origin)
                assert verdict.accepted, (frm, origin.describe(), name, verdict.reasons)


def test_a_ramp_with_a_nan_phase_is_an_error_not_a_hang(profile):
    from gaitdeck.hardware.safety import ramp_goals

    walk = CompiledGait.of(get_preset("forward_walk"), "w")
    stand = CompiledGait.of(stand_params(get_preset("forward_walk")), "s")
    with pytest.raises(ValueError, match="start_phase"):
        ramp_goals(profile, Mixture.single(walk), stand, 0.5, 100.0, float("nan"))


def test_the_physics_gate_asks_its_judge_only_when_physics_can_excuse(profile):
    from gaitdeck.gait.params import GaitParams
    from gaitdeck.hardware.physics_verdict import Verdict as PhysicsVerdict
    from gaitdeck.kinematics.errors import UnreachablePoseError
    from tests.support.gaits import WALKS

    asked = []

    def judge(params, plan, stage2):
        asked.append(stage2)
        if not stage2:
            return PhysicsVerdict(None, ("walks 10.0 s after its ramps",), True)
        return PhysicsVerdict("walks_robustly", ("walks 10.0 s after its ramps",), True)

    gate = SafetyConfig(gate="physics")
    v = validate_push(GaitParams.model_validate(WALKS), "w", profile, config=gate, judge=judge)
    assert v.accepted and v.warnings and v.gate["physics"]["value"] == "walks_robustly" and asked == [True]
    # nothing to excuse: the nominal walk alone (no disturbance set at the push)
    v = validate_push(get_preset("forward_walk"), "f", profile, config=gate, judge=judge)
    assert v.accepted and asked == [True, False] and "not judged at the push" in v.warnings[0]
    # an error physics cannot excuse (the legs fight in double support): refused, no rollout
    v = validate_push(get_preset("han_figs_4_9_to_4_11"), "h", profile, config=gate, judge=judge)
    assert not v.accepted and len(asked) == 2 and any("legs fight" in r for r in v.reasons)

    def failing(params, plan, stage2):
        raise UnreachablePoseError("right", 1.0, 0.01, "the ramp leaves the reach")

    v = validate_push(GaitParams.model_validate(WALKS), "w", profile, config=gate, judge=failing)
    assert not v.accepted and v.reasons[0].startswith("physics cannot walk it")
    with pytest.raises(ValueError, match="judge"):
        validate_push(GaitParams.model_validate(WALKS), "w", profile, config=gate)
    with pytest.raises(ValueError, match="gate"):
        SafetyConfig(gate="lenient")
