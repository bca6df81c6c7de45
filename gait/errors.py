"""Errors of the gait layer: the same base classes as the robot side (one hierarchy)."""

from __future__ import annotations

from pydantic import ValidationError

from ..kinematics.errors import GaitdeckError, InputError, UnreachablePoseError

__all__ = ["GaitdeckError", "InputError", "ParamsError", "UnreachablePoseError", "params_error_from_validation"]


class ParamsError(InputError):
    """A gait parameter set is out of range, not finite, or inconsistent (field path + reason)."""

    def __init__(self, field: str, reason: str, errors: list[dict] | None = None):
        super().__init__(field, reason)
        self.errors = errors or [{"field": field, "reason": reason}]

    def to_dict(self) -> dict:
        return {"field": self.field, "reason": self.reason, "errors": self.errors}


def _clean(msg: str) -> str:
    return msg[len("Value error, "):] if msg.startswith("Value error, ") else msg


def params_error_from_validation(e: ValidationError, prefix: str = "") -> ParamsError:
    """Turn pydantic's errors into a ParamsError listing every field path and reason."""
    errors = []
    for err in e.errors():
        loc = ".".join(str(p) for p in err["loc"])
        msg = _clean(err["msg"])
        # Validators on an axis report the term path in the message: fold it into the field.
        if ": " in msg and msg.split(": ", 1)[0].startswith("terms."):
            sub, msg = msg.split(": ", 1)
            loc = f"{loc}.{sub}" if loc else sub
        elif ": " in msg and msg.split(": ", 1)[0].split(".")[0] in ("x", "y", "z", "yaw") and not loc:
            loc, msg = msg.split(": ", 1)
        if err["type"] in ("finite_number",):
            msg = "must be a finite number (NaN and infinity are refused)"
        errors.append({"field": prefix + loc, "reason": msg})
    first = errors[0]
    return ParamsError(first["field"], first["reason"], errors)
