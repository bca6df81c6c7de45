"""Errors of the robot side of the computation, and the root of every gaitdeck error.

One base class, subclasses that carry their data (leg, time, value and bound), so the CLI,
the API and the bridge can say exactly what is wrong and where. :class:`GaitdeckError` lives
here because ``kinematics`` is the lowest layer: every layer imports down to it, and this
module imports nothing (``gaitdeck.kinematics`` loads its other modules lazily), so the
Dynamixel codec and the emulated chain's child process pay nothing for it.
"""

from __future__ import annotations


class GaitdeckError(Exception):
    """Base of every error gaitdeck raises on purpose, in every layer (the wire protocol's,
    the bridge client's, the backends', the Dynamixel codec's too).

    A subclass that callers also catch as a built-in kind keeps that kind as a second base
    (``InputError`` is a ``ValueError``; ``UnknownModelError`` a ``KeyError``)."""


class InputError(GaitdeckError, ValueError):
    """A field of an input (profile, parameter set, request) is wrong.

    ``field`` is a dotted path (``links.l3.value``, ``x.terms.0.amplitude``); ``reason`` says why.
    """

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}" if field else reason)

    def to_dict(self) -> dict:
        return {"field": self.field, "reason": self.reason}

    @property
    def all_errors(self) -> list[dict]:
        """Every field error: a subclass that validates a whole document lists them all."""
        return getattr(self, "errors", None) or [self.to_dict()]

    def describe(self) -> str:
        """One line for one error; for several, a count and every ``field: reason`` on its own
        line, as the API's ``errors`` list gives them (what the command lines print)."""
        errors = self.all_errors
        if len(errors) == 1:
            return str(self)
        lines = (f"{e['field']}: {e['reason']}" if e.get("field") else str(e.get("reason")) for e in errors)
        return f"{len(errors)} problems:\n" + "\n".join(f"  {line}" for line in lines)


class ProfileError(InputError):
    """A robot profile file is malformed or physically inconsistent."""


class UnreachablePoseError(GaitdeckError):
    """A foot pose that no joint configuration of the leg reaches (section 2.2).

    ``deficit_m`` is how far the ankle is out of the leg's reach: positive when the ankle
    is farther from the hip than ``l3 + l4``, and when it is closer than ``|l3 - l4|``
    the amount it is too close.
    """

    def __init__(self, leg: str, time_s: float | None, deficit_m: float, detail: str = ""):
        self.leg = leg
        self.time_s = time_s
        self.deficit_m = float(deficit_m)
        where = f" at t = {time_s:.3f} s" if time_s is not None else ""
        msg = f"{leg} foot pose unreachable{where}: out of reach by {self.deficit_m * 1000:.1f} mm"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)

    def to_dict(self) -> dict:
        return {"leg": self.leg, "time_s": self.time_s, "deficit_m": self.deficit_m, "message": str(self)}
