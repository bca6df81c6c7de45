"""Domain errors -> HTTP, in one place: a bad field or an unreachable pose is 422 with the
field path and the reason; nothing the client sends may produce a 5xx."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from ...kinematics.errors import InputError, UnreachablePoseError


def _field_errors(exc: RequestValidationError) -> list[dict]:
    out = []
    for err in exc.errors():
        loc = [str(p) for p in err.get("loc", ()) if p not in ("body", "query", "path")]
        msg = err.get("msg", "invalid")
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        out.append({"field": ".".join(loc), "reason": msg})
    return out


def install(app: FastAPI) -> None:
    @app.exception_handler(InputError)
    async def input_error(request: Request, exc: InputError):
        errors = getattr(exc, "errors", None) or [{"field": exc.field, "reason": exc.reason}]
        return JSONResponse(status_code=422, content={"detail": str(exc), "errors": errors})

    @app.exception_handler(UnreachablePoseError)
    async def unreachable(request: Request, exc: UnreachablePoseError):
        return JSONResponse(status_code=422, content={"detail": str(exc), "errors": [
            {"field": "pose", "reason": str(exc)}], "unreachable": exc.to_dict()})

    @app.exception_handler(RequestValidationError)
    async def request_validation(request: Request, exc: RequestValidationError):
        errors = _field_errors(exc)
        return JSONResponse(status_code=422, content={"detail": "; ".join(f"{e['field']}: {e['reason']}" for e in errors),
                                                      "errors": errors})
