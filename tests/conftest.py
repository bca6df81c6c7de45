"""Shared fixtures: the shipped profile, its pinocchio model and a fresh copy of the YAML document."""

import copy
import threading
from importlib import resources

import numpy as np
import pytest
import yaml


@pytest.fixture(scope="session")
def profile():
    from gaitdeck.kinematics.profile import default_profile

    return default_profile()


@pytest.fixture(scope="session")
def robot(profile):
    from gaitdeck.kinematics.robot_model import RobotModel

    return RobotModel(profile)


@pytest.fixture(scope="session")
def _profile_document():
    text = resources.files("gaitdeck.kinematics.profiles").joinpath("charli2.yaml").read_text()
    return yaml.safe_load(text)


@pytest.fixture
def profile_dict(_profile_document):
    """A deep copy of the shipped YAML document, free to modify."""
    return copy.deepcopy(_profile_document)


@pytest.fixture
def rng(request):
    """A generator seeded from the test's name: deterministic, different per test."""
    seed = sum(ord(c) * (i + 1) for i, c in enumerate(request.node.name)) % (2**32)
    return np.random.default_rng(seed)


class ValidationGate:
    """Holds the bridge's push validations that start after ``hold()`` until the test opens
    the gate, so a check is still running at the moment the test chooses whatever the
    machine's load (a fixed sleep raced it)."""

    def __init__(self):
        self.held = False
        self.started = threading.Event()
        self._open = threading.Event()

    def hold(self) -> "ValidationGate":
        self.held = True
        return self

    def wait_started(self, timeout_s: float = 10.0) -> None:
        assert self.started.wait(timeout_s), "no push validation began"

    def open(self) -> None:
        self._open.set()


@pytest.fixture
def held_validation(monkeypatch):
    """Push validation on the bridge that, once ``gate.hold()`` is called, waits for
    ``gate.open()`` (as a slow robot computer would take its time), then checks the set."""
    from gaitdeck.hardware import bridge as bridge_module

    real = bridge_module.validate_push
    gate = ValidationGate()

    def held(*args, **kwargs):
        if not gate.held:
            return real(*args, **kwargs)
        gate.started.set()
        if not gate._open.wait(30.0):
            raise TimeoutError("the test never opened the validation gate")
        return real(*args, **kwargs)

    monkeypatch.setattr(bridge_module, "validate_push", held)
    yield gate
    gate.open()
