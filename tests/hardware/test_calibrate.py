"""``gaitdeck calibrate`` against the emulated chain on a pty, the official SDK as the client."""

import math

import pytest

from gaitdeck.hardware.backends.base import BackendError
from gaitdeck.hardware.calibrate import CalibrationMove, calibrate_joint
from gaitdeck.hardware.dynamixel.models import EX_106_PLUS
from gaitdeck.hardware.dynamixel.emulator import ServoChain, ServoSpec
from gaitdeck.kinematics.errors import InputError
from gaitdeck.kinematics.profile import default_profile
from gaitdeck.server.cli import main

P1 = default_profile()
KNEE = P1.servo_map.of_joint("right", "knee")  # servos 6 (direction +1) and 7 (-1), 1:3 gear


@pytest.fixture
def chain():
    specs = [ServoSpec(s.id, "EX-106+", round(EX_106_PLUS.center_tick + s.offset_rad * EX_106_PLUS.ticks_per_rad
                                               + s.direction * 3 * math.radians(30) * EX_106_PLUS.ticks_per_rad))
             for s in KNEE]  # the knee at 30 deg: mid-range
    with ServoChain(specs, voltage_v=P1.supply_voltage_v) as c:
        yield c


class Asked:
    def __init__(self, answer, chain):
        self.answer, self.chain, self.seen = answer, chain, []

    def __call__(self, question):
        self.seen.append((question, {i: self.chain.state(i) for i in (6, 7)}))
        return self.answer


def test_the_joint_moves_positive_at_low_torque_both_servos_in_one_packet_then_returns(chain):
    start = {i: chain.state(i).position_ticks for i in (6, 7)}
    asked = Asked(True, chain)
    out = []
    result = calibrate_joint(P1, chain.device_path, CalibrationMove("right.knee", 5.0), confirm=asked, out=out.append)
    (question, held), = asked.seen
    assert "right.knee was moved +5 deg" in question and "the knee flexes" in question
    per_tick = 3 * math.radians(5) * EX_106_PLUS.ticks_per_rad  # 5 deg at the joint, 15 at the servo
    near = math.radians(0.3) * EX_106_PLUS.ticks_per_rad  # CalibrationMove's servo_tolerance_deg
    for s in KNEE:  # the joint's positive way: each servo by its direction, held there
        assert held[s.id].goal_position_ticks == pytest.approx(start[s.id] + s.direction * per_tick, abs=1.0)
        assert held[s.id].position_ticks == pytest.approx(held[s.id].goal_position_ticks, abs=near)
        assert held[s.id].torque_enabled
    goal_writes = [p for p in chain.packet_log() if p.packet and p.packet.params[:1] == bytes((30,))]
    assert goal_writes and all(p.packet.id == 254 for p in goal_writes)  # sync writes: the pair never fights
    assert all(chain.read_register(i, "torque_limit") == 1023 for i in (6, 7))  # restored
    for i in (6, 7):  # back where it was, torque off as it found it
        st = chain.state(i)
        assert st.position_ticks == pytest.approx(start[i], abs=near) and not st.torque_enabled
    assert result.moved_positive and result.directions == (1, -1)
    assert out[-1] == "      knee:        [{id: 6, direction: 1, offset_deg: -123}, {id: 7, direction: -1, offset_deg: 123}]"


def test_a_no_flips_both_directions_and_at_zero_measures_the_offsets(chain):
    for s in KNEE:  # the user holds the leg straight (joint zero); the horns sit 2 deg off the map's offsets
        chain.set_present_position(s.id, EX_106_PLUS.center_tick + (s.offset_rad + math.radians(2)) * EX_106_PLUS.ticks_per_rad)
    out = []
    result = calibrate_joint(P1, chain.device_path, CalibrationMove("right.knee", 4.0, at_zero=True),
                             confirm=lambda q: False, out=out.append)
    assert result.directions == (-1, 1)
    assert result.offsets_deg == pytest.approx((-121.0, 125.0), abs=0.1)
    assert out[-2].startswith("Change this line under servo_map.legs.right")
    assert "{id: 6, direction: -1, offset_deg: -121}" in out[-1]


def test_the_command_line(chain, capsys):
    assert main(["calibrate", "--device", chain.device_path, "--joint", "right.knee", "--degrees", "3",
                 "--answer", "y"]) == 0
    printed = capsys.readouterr().out
    assert "[y/n] y (--answer)" in printed and "Keep this line under servo_map.legs.right" in printed
    assert main(["calibrate", "--device", chain.device_path, "--joint", "right.kneee", "--answer", "y"]) == 2
    assert "--joint" in capsys.readouterr().err
    assert main(["calibrate", "--device", chain.device_path, "--joint", "left.knee", "--answer", "y"]) == 1
    assert "servo 16 (left.knee) does not answer" in capsys.readouterr().err


@pytest.mark.parametrize("kw, field", [({"degrees": 40.0}, "--degrees"), ({"degrees": 0.0}, "--degrees"),
                                       ({"degrees": 5.0, "torque_limit": 1.0}, "--torque-limit")])
def test_unsafe_requests_are_refused_before_the_bus(kw, field):
    with pytest.raises(InputError) as e:
        CalibrationMove("right.knee", **kw)
    assert e.value.field == field


def test_a_move_past_the_angle_limits_is_refused(chain):
    chain.write_register(6, "ccw_angle_limit", round(chain.state(6).position_ticks) + 10)
    with pytest.raises(BackendError, match=r"servo 6 \(right.knee\): moving \+5 deg needs tick .* outside its angle"):
        calibrate_joint(P1, chain.device_path, CalibrationMove("right.knee", 5.0), confirm=lambda q: True)
    assert not chain.state(6).torque_enabled  # nothing moved
