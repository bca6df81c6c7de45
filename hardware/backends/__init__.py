"""Robot backends behind one interface (:class:`~gaitdeck.hardware.backends.base.Backend`):
the real Dynamixel bus, the emulated servo chain on a pty, and the MuJoCo physics robot.

:func:`make_backend` builds one by name; each module is imported only when asked for, so a
robot computer without MuJoCo can still run the Dynamixel bridge.
"""

from __future__ import annotations

from dataclasses import dataclass, field

BACKENDS = ("dynamixel", "servo-sim", "physics")


@dataclass(frozen=True)
class BackendSpec:
    """A backend to build where it will run (the engine's own process): unlike an open
    backend, it pickles. Calling it builds the backend (:func:`make_backend`)."""

    name: str
    profile: object
    options: dict = field(default_factory=dict)

    def __call__(self):
        return make_backend(self.name, self.profile, **self.options)


def make_backend(name: str, profile, **options):
    """A backend by name (``dynamixel``, ``servo-sim``, ``physics``) for ``profile``.

    Options: dynamixel: ``device`` and the :class:`~gaitdeck.hardware.backends.bus_options.BusOptions`
    fields; servo-sim: the :class:`~gaitdeck.hardware.backends.servo_sim.ServoSimBackend` keywords;
    physics: the :class:`~gaitdeck.hardware.backends.physics.PhysicsBackend` keywords.
    """
    from ...kinematics.errors import InputError

    options = {k: v for k, v in options.items() if v is not None}
    if name == "physics":
        from .physics import PhysicsBackend

        return PhysicsBackend(profile, **options)
    if name == "dynamixel":
        from .dynamixel import BusOptions, DynamixelBackend

        device = options.pop("device", "/dev/ttyUSB0")
        return DynamixelBackend(profile, device, BusOptions.of(options))
    if name == "servo-sim":
        from .servo_sim import ServoSimBackend

        return ServoSimBackend(profile, **options)
    raise InputError("backend", f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")
