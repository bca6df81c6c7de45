"""Shared fixtures: the shipped profile, its pinocchio model and a fresh copy of the YAML document."""

import copy
import time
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


@pytest.fixture
def slow_validation(monkeypatch):
    """Push validation on the bridge that takes 0.8 s, as on a small robot computer (15-100 ms here)."""
    from gaitdeck.hardware import bridge as bridge_module

    real = bridge_module.validate_push

    def slow(*args, **kwargs):
        time.sleep(0.8)
        return real(*args, **kwargs)

    monkeypatch.setattr(bridge_module, "validate_push", slow)
