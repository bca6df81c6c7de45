"""server/session.py: the live set's name and the optimistic-concurrency check of
``set_params(..., if_version=...)`` (the analysis worker itself is exercised by every
API and dashboard test)."""

from __future__ import annotations

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.server.session import TuningSession, VersionConflictError


@pytest.fixture
def session(profile):
    s = TuningSession(profile)
    yield s
    s.close()


def _amplitude(value):
    def change(doc):
        doc["x"]["terms"][0]["amplitude"] = value
        return doc
    return change


def test_a_new_session_holds_the_forward_walk_by_name(session):
    assert session.name == "forward_walk" and session.state().set_version == 1


def test_edits_keep_the_name_loads_give_one_and_undo_brings_the_old_back(session):
    session.update("slider", _amplitude(0.03))
    assert session.name == "forward_walk"
    session.set_params(get_preset("turn_left"), "preset turn_left", name="turn_left")
    assert session.name == "turn_left"
    session.undo()
    assert session.name == "forward_walk"
    session.redo()
    assert session.name == "turn_left"


def test_a_change_based_on_the_current_set_is_accepted(session):
    seen = session.state().version
    v = session.set_params(get_preset("turn_left"), "client", if_version=seen)
    assert v > seen and session.params == get_preset("turn_left")


def test_a_change_based_on_an_older_set_is_refused_and_changes_nothing(session):
    seen = session.state().version
    session.update("someone else", _amplitude(0.03))
    now = session.state()
    with pytest.raises(VersionConflictError) as e:
        session.set_params(get_preset("turn_left"), "client", if_version=seen)
    assert e.value.expected == seen and e.value.current == now.version and e.value.label == "someone else"
    assert session.state().version == now.version and session.params == now.params


def test_undo_moves_the_set_on_but_a_comparison_does_not(session):
    session.update("edit", _amplitude(0.03))
    seen = session.state().version
    session.set_compare(get_preset("turn_left"), "turn_left")
    session.set_params(get_preset("march_in_place"), "client", if_version=seen)  # accepted
    seen = session.state().version
    session.undo()
    with pytest.raises(VersionConflictError):
        session.set_params(get_preset("turn_left"), "client", if_version=seen)


def test_a_version_from_the_future_is_refused(session):
    with pytest.raises(VersionConflictError, match="newer than"):
        session.set_params(get_preset("turn_left"), "client", if_version=session.state().version + 1)


def test_a_rename_for_a_set_that_moved_on_names_nothing(session):
    saved = session.params
    session.update("edit", _amplitude(0.03))
    assert not session.rename("mine", saved) and session.name == "forward_walk"
    assert session.rename("mine", session.params) and session.name == "mine"
