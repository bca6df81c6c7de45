"""Request-body limits for every endpoint, before any router sees the body.

An ASGI middleware: a body over :data:`MAX_BODY_BYTES` is answered 413 as soon as its
Content-Length (or the bytes received) says so, without reading the rest; a JSON body is
parsed once with the bounded parser (:mod:`gaitdeck.kinematics.documents`) so that a key given
twice, nesting past the limit or a huge integer is a 422 naming the field, where FastAPI's own
``json.loads`` would keep the last duplicate or spend the CPU. The body is then handed on as
it came.
"""

from __future__ import annotations

import json

from ..kinematics.documents import DocumentError, Limits, parse_json

#: the largest body any endpoint takes: a parameter file upload (about 2 kB) with a wide margin
MAX_BODY_BYTES = 1 << 20
#: JSON bodies: a parameter set, a preset save, an IK request
JSON_LIMITS = Limits(max_bytes=MAX_BODY_BYTES, max_depth=16, max_nodes=50_000, max_int_digits=30)


def _error(status: int, field: str, reason: str) -> tuple[int, bytes]:
    return status, json.dumps({"detail": f"{field}: {reason}" if field else reason,
                               "errors": [{"field": field, "reason": reason}]}).encode()


class BodyLimits:
    def __init__(self, app, max_bytes: int = MAX_BODY_BYTES, json_limits: Limits = JSON_LIMITS):
        self.app, self.max_bytes, self.json_limits = app, max_bytes, json_limits

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            return await self.app(scope, receive, send)
        headers = {k.lower(): v for k, v in scope.get("headers", [])}
        length = headers.get(b"content-length")
        if length is not None:
            try:
                declared = int(length)
            except ValueError:
                return await self._answer(send, *_error(400, "content-length", "is not a number of bytes"))
            if declared > self.max_bytes:
                return await self._answer(send, *self._too_big(declared))
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await self._answer(send, *self._too_big(size, at_least=True))
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        media = headers.get(b"content-type", b"").split(b";")[0].strip().lower()
        if body and (media == b"application/json" or media.endswith(b"+json")):
            try:
                parse_json(body.decode("utf-8"), self.json_limits, what="request body")
            except UnicodeDecodeError:
                return await self._answer(send, *_error(400, "", "the request body is not UTF-8 text"))
            except DocumentError as e:
                return await self._answer(send, *_error(422, e.field, e.reason))
        replayed = False

        async def replay():
            nonlocal replayed
            if replayed:  # after the body: wait for the client to go, as the server's receive does
                return await receive()
            replayed = True
            return {"type": "http.request", "body": body, "more_body": False}

        return await self.app(scope, replay, send)

    def _too_big(self, size: int, at_least: bool = False) -> tuple[int, bytes]:
        more = "more than " if at_least else ""
        return _error(413, "", f"the request body is {more}{size} bytes; at most {self.max_bytes} are taken")

    @staticmethod
    async def _answer(send, status: int, body: bytes) -> None:
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})
