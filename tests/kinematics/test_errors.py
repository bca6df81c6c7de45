"""One exception root: every exception class gaitdeck defines derives from GaitdeckError."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

from gaitdeck.kinematics.errors import GaitdeckError

#: the top-level packages (``pyproject.toml`` maps each folder to one)
PACKAGES = ("gaitdeck.kinematics", "gaitdeck.gait", "gaitdeck.hardware", "gaitdeck.server", "gaitdeck.web_assets")


def _module_names() -> list[str]:
    names = []
    for package in PACKAGES:
        names.append(package)
        for info in pkgutil.walk_packages(importlib.import_module(package).__path__, prefix=f"{package}."):
            if not info.name.endswith(".__main__"):  # a command line: importing it would run it
                names.append(info.name)
    return names


def _exception_classes() -> list[type[BaseException]]:
    found = []
    for name in _module_names():
        module = importlib.import_module(name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == name and issubclass(cls, BaseException):
                found.append(cls)
    return found


def test_the_walk_finds_the_package_modules():
    names = _module_names()
    for expected in ("gaitdeck.hardware.protocol", "gaitdeck.hardware.dynamixel.emulator.errors",
                     "gaitdeck.server.api.errors", "gaitdeck.gait.errors"):
        assert expected in names


def test_every_exception_class_derives_from_gaitdeck_error():
    classes = _exception_classes()
    assert len(classes) >= 20  # the walk saw the package's errors (a broken walk must not pass)
    outside = sorted(f"{c.__module__}.{c.__qualname__}" for c in classes if not issubclass(c, GaitdeckError))
    assert not outside, f"exception classes outside GaitdeckError: {outside}"


@pytest.mark.parametrize("name, builtin", [
    ("gaitdeck.kinematics.errors.InputError", ValueError),
    ("gaitdeck.hardware.dynamixel.errors.PacketError", ValueError),
    ("gaitdeck.hardware.dynamixel.models.UnknownModelError", KeyError),
    ("gaitdeck.hardware.dynamixel.emulator.errors.ChainStateError", RuntimeError),
    ("gaitdeck.server.builtin_bridge.BuiltinBridgeError", RuntimeError),
])
def test_errors_callers_catch_as_a_builtin_kind_keep_it(name, builtin):
    module, _, cls = name.rpartition(".")
    assert issubclass(getattr(importlib.import_module(module), cls), builtin)
