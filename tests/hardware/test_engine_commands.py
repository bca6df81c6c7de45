"""hardware/engine_commands.py: commands by name, tickets, the queue the engine takes them from."""

from __future__ import annotations

import threading

import pytest

from gaitdeck.hardware.engine_commands import (BY_KIND, CommandQueue, Disturb, Estop, Stage, Start, Stop, Ticket,
                                               command_of)


def test_a_command_by_its_wire_name_carries_its_fields():
    reply = lambda *outcome: None  # noqa: E731
    assert command_of("start", reply=reply) == Start(reply)
    assert command_of("estop") == Estop()
    assert command_of("disturb", impulse_n_s=(1.0, 0.0, 0.0)).impulse_n_s == (1.0, 0.0, 0.0)
    assert set(BY_KIND) == {"start", "stop", "estop", "reset", "stage", "disturb"}


def test_an_unknown_name_or_field_is_refused_where_it_is_submitted():
    with pytest.raises(ValueError, match="unknown engine command 'jump'; known: start, stop"):
        command_of("jump")
    with pytest.raises(TypeError):
        command_of("estop", reply=print)  # an estop is never answered
    with pytest.raises(TypeError):
        command_of("stage")  # no set


def test_a_ticket_is_taken_or_cancelled_never_both():
    t = Ticket()
    assert t.take() and t.take() and not t.cancel() and t.state == "taken"
    u = Ticket()
    assert u.cancel() and not u.take() and u.state == "cancelled"


def test_a_ticket_settles_once_under_contention():
    for _ in range(200):
        t = Ticket()
        results = {}
        barrier = threading.Barrier(2)

        def go(name, f):
            barrier.wait()
            results[name] = f()

        threads = [threading.Thread(target=go, args=(name, f)) for name, f in (("take", t.take), ("cancel", t.cancel))]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        assert results["take"] != results["cancel"]


def test_the_queue_gives_commands_in_order_and_skips_the_cancelled():
    q = CommandQueue()
    cancelled, kept = Ticket(), Ticket()
    q.put(Start())
    q.put(Stop(), cancelled)
    q.put(Estop(), kept)
    q.put(Disturb((0.0, 1.0, 0.0)))
    assert cancelled.cancel()
    assert list(q.take()) == [Start(), Estop(), Disturb((0.0, 1.0, 0.0))]
    assert kept.state == "taken" and list(q.take()) == []


def test_stage_holds_its_set():
    marker = object()
    assert Stage(marker).staged is marker and Stage(marker).reply is None
