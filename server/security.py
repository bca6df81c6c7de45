"""Who may talk to the dashboard: the rules of every HTTP request and websocket, in one place.

The threat is a page in the user's own browser (another site, or another port of 127.0.0.1)
and anyone who can reach the port. A :class:`Policy` holds the served origin and the secret;
:class:`SecurityMiddleware` applies it before any router or the ``/viser`` proxy sees a request:

* **Host** (every request, GET included): the bind address, its loopback names for a loopback
  bind, the machine's names for a wildcard bind, plus ``--allow-host``. A DNS-rebinding page
  (``Host: attacker.example``) gets 403.
* **Token** (when one is set; the default, on loopback too, as Jupyter does): ``?token=`` on the
  page is exchanged for an HttpOnly SameSite=Strict cookie and a redirect that drops it from
  the URL; scripts send ``Authorization: Bearer`` or ``?token=``. Otherwise 401.
* **Origin** (POST / PUT / PATCH / DELETE and the websocket upgrade): the served origin or an
  ``--allow-origin`` value. Browsers send Origin on every such request; without one, a
  ``Sec-Fetch-Site`` other than same-origin / none is refused and a request with neither is a
  non-browser client (curl, scripts), which the token gates.
* **Content type** (state-changing requests with a body): the three types a browser sends
  cross-site without a preflight are refused with 415: forms, ``text/plain`` and multipart
  without the ``X-Gaitdeck-CSRF`` header (``GET /api/csrf``) or a bearer token. A body without
  a type is refused too (a ``Blob`` body is sent that way).

viser's own websocket server listens on another 127.0.0.1 port, which a browser can reach as
well: :func:`guard_viser` makes it refuse every request that lacks :data:`PROXY_HEADER` with
this process's :data:`PROXY_SECRET` (a header a browser's WebSocket cannot set); only the
``/viser`` proxy sends it.
"""

from __future__ import annotations

import hashlib
import hmac
import http
import ipaddress
import json
import secrets
import socket
import threading
from dataclasses import dataclass, field
from http.cookies import SimpleCookie
from urllib.parse import parse_qsl, urlencode, urlsplit

from ..kinematics.errors import InputError

STATE_CHANGING = frozenset({"POST", "PUT", "PATCH", "DELETE"})
#: the request types a browser sends cross-site without a CORS preflight
SIMPLE_TYPES = frozenset({"text/plain", "application/x-www-form-urlencoded", "multipart/form-data"})
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
CSRF_HEADER = "x-gaitdeck-csrf"
PROXY_HEADER = "X-Gaitdeck-Proxy"
FRAME_HEADERS = [(b"x-frame-options", b"DENY"), (b"content-security-policy", b"frame-ancestors 'none'")]
#: what the /viser proxy shows viser's internal server; one per process, never leaves it
PROXY_SECRET = secrets.token_urlsafe(32)


class SecurityError(InputError):
    """A security option that cannot be honoured (a wide bind without a token, a bad origin)."""


def is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _is_wildcard(host: str) -> bool:
    return host in ("0.0.0.0", "::", "")


def _bracket(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _origin(value: str) -> str:
    """``scheme://host[:port]`` normalised (lower case, default ports dropped); ValueError if not one."""
    parts = urlsplit(value.strip())
    if parts.scheme not in ("http", "https") or not parts.hostname or parts.path not in ("", "/") or parts.query:
        raise ValueError(value)
    port = parts.port
    default = {"http": 80, "https": 443}[parts.scheme]
    host = _bracket(parts.hostname.lower())
    return f"{parts.scheme}://{host}" + (f":{port}" if port not in (None, default) else "")


def _machine_names() -> set[str]:
    """What a wildcard bind answers to: the host name, its FQDN and their addresses."""
    names = {socket.gethostname().lower(), socket.getfqdn().lower()}
    for name in list(names):
        try:
            names.update(info[4][0].lower() for info in socket.getaddrinfo(name, None))
        except OSError:
            pass
    return {n for n in names if n}


def host_name(value: str) -> str:
    """The name part of a Host header (``[::1]:8080`` -> ``::1``), lower case."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1:value.find("]")] if "]" in value else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


@dataclass
class Policy:
    """The served origin and the secret of one ``gaitdeck serve``.

    ``token`` None: no token (allowed on a loopback bind only). ``allow_hosts`` may hold ``*``
    (any Host: behind a proxy that rewrites it; the token still applies)."""

    bind_host: str
    port: int
    token: str | None
    allow_origins: frozenset[str] = frozenset()
    allow_hosts: frozenset[str] = frozenset()
    csrf_token: str = field(default_factory=lambda: secrets.token_urlsafe(32))

    @classmethod
    def create(cls, host: str, port: int, token: str | None, allow_origins=(), allow_hosts=()) -> "Policy":
        """Check the options: a token is required beyond loopback; origins must be scheme://host[:port]."""
        if token is None and not is_loopback(host):
            raise SecurityError("--token", f"serving on {host} (beyond loopback) needs a token: drop --no-token, "
                                           "or give --token / --token-file")
        if token is not None and len(token) < 16:
            raise SecurityError("--token", "a token must be at least 16 characters")
        origins = set()
        for value in allow_origins:
            try:
                origins.add(_origin(value))
            except ValueError:
                raise SecurityError("--allow-origin", f"{value[:80]!r} is not an origin (scheme://host[:port])") from None
        hosts = {host_name(h) if h != "*" else "*" for h in allow_hosts}
        return cls(host, port, token, frozenset(origins), frozenset(hosts))

    # --- what is allowed ---------------------------------------------------------------
    @property
    def host_names(self) -> frozenset[str]:
        names = {self.bind_host.strip("[]").lower()} | set(self.allow_hosts)
        if is_loopback(self.bind_host):
            names.update(LOOPBACK_NAMES)
        elif _is_wildcard(self.bind_host):
            names.update(LOOPBACK_NAMES)
            names.update(_machine_names())
        return frozenset(names - {"", "0.0.0.0", "::"})

    @property
    def origins(self) -> frozenset[str]:
        served = {_origin(f"http://{_bracket(h)}:{self.port}") for h in self.host_names - {"*"}}
        return frozenset(served | self.allow_origins)

    @property
    def origin(self) -> str:
        """The origin the printed URL names."""
        host = socket.gethostname() if _is_wildcard(self.bind_host) else self.bind_host
        return f"http://{_bracket(host)}:{self.port}"

    @property
    def url(self) -> str:
        """The URL to print: the page, with the token when one is set."""
        return self.origin + "/" + (f"?{urlencode({'token': self.token})}" if self.token else "")

    @property
    def cookie_name(self) -> str:
        return f"gaitdeck-token-{self.port}"  # cookies ignore ports: one name per port

    @property
    def cookie_value(self) -> str:
        """Derived from the token, so the cookie is no ``?token=`` and a new token logs everyone out."""
        return hmac.new((self.token or "").encode(), b"gaitdeck-cookie", hashlib.sha256).hexdigest()

    # --- the checks: None when allowed, else the reason ---------------------------------
    def host_refusal(self, headers: dict[str, str]) -> str | None:
        host = headers.get("host")
        if host is None:
            return "the request has no Host header"
        if "*" in self.allow_hosts or host_name(host) in self.host_names:
            return None
        return (f"Host {host[:80]!r} is not this server's (a DNS-rebinding page?); "
                "serve with --allow-host NAME to reach it under another name")

    def origin_refusal(self, headers: dict[str, str]) -> str | None:
        origin = headers.get("origin")
        if origin is None:
            site = headers.get("sec-fetch-site")
            if site in (None, "same-origin", "none"):
                return None  # no Origin and no Sec-Fetch-Site: not a browser; the token gates it
            return f"a {site} request without an Origin header"
        try:
            if _origin(origin) in self.origins:
                return None
        except ValueError:
            pass
        return (f"Origin {origin[:80]!r} is not this dashboard's ({self.origin}); "
                "serve with --allow-origin ORIGIN to allow another")

    def token_given(self, headers: dict[str, str], query: dict[str, str]) -> str | None:
        """The token of an ``Authorization: Bearer`` header or ``?token=``, if any."""
        auth = headers.get("authorization", "")
        if auth[:7].lower() == "bearer ":
            return auth[7:].strip()
        return query.get("token")

    def authenticated(self, headers: dict[str, str], query: dict[str, str]) -> bool:
        if self.token is None:
            return True
        given = self.token_given(headers, query)
        if given is not None:
            return hmac.compare_digest(given.encode(), self.token.encode())
        cookie = SimpleCookie()
        try:
            cookie.load(headers.get("cookie", ""))
        except Exception:  # noqa: BLE001 - a malformed Cookie header is no cookie
            return False
        morsel = cookie.get(self.cookie_name)
        return morsel is not None and hmac.compare_digest(morsel.value.encode(), self.cookie_value.encode())

    def type_refusal(self, headers: dict[str, str], has_body: bool) -> str | None:
        if not has_body:
            return None  # a bodiless POST (reset, start, undo): the Origin check guards it
        content_type = headers.get("content-type")
        if content_type is None:
            return "a request body without a Content-Type; send application/json (or application/yaml for a file)"
        media = content_type.split(";", 1)[0].strip().lower()
        if media not in SIMPLE_TYPES:
            return None  # a type a browser cannot send cross-site without a preflight we never grant
        if media == "multipart/form-data":
            csrf = headers.get(CSRF_HEADER)
            if csrf is not None and hmac.compare_digest(csrf.encode(), self.csrf_token.encode()):
                return None
            if self.token is not None and self.token_given(headers, {}) is not None:
                return None  # a bearer token: a browser never attaches one by itself
            return (f"a multipart upload needs the {CSRF_HEADER} header (its value from GET /api/csrf) or an "
                    "Authorization: Bearer token; or send the file as application/json or application/yaml")
        return (f"{media} is refused on state-changing requests (a browser sends it cross-site without asking); "
                "send application/json (or application/yaml for a parameter file)")


def _headers(scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}


def _error_body(reason: str, field_name: str) -> bytes:
    return json.dumps({"detail": f"{field_name}: {reason}", "errors": [{"field": field_name, "reason": reason}]}).encode()


class SecurityMiddleware:
    """ASGI middleware applying a :class:`Policy` to every HTTP request and websocket."""

    def __init__(self, app, policy: Policy):
        self.app, self.policy = app, policy

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        p = self.policy
        headers = _headers(scope)
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1"), keep_blank_values=True))
        if scope["type"] == "websocket":
            reason = p.host_refusal(headers) or p.origin_refusal(headers)  # browsers always send Origin here
            if reason is None and not p.authenticated(headers, query):
                reason = "no valid token (open the URL gaitdeck serve printed)"
            if reason is not None:
                await receive()  # websocket.connect
                return await send({"type": "websocket.close", "code": 1008, "reason": reason[:120]})
            return await self.app(scope, receive, send)

        if (reason := p.host_refusal(headers)) is not None:
            return await _answer(send, 403, _error_body(reason, "host"))
        method = scope["method"]
        if p.token is not None and "token" in query and method in ("GET", "HEAD") and scope["path"] == "/":
            return await self._exchange(scope, send, headers, query)
        if not p.authenticated(headers, query):
            return await _answer(send, 401, _error_body(
                "no valid token: open the URL gaitdeck serve printed (it ends in ?token=...), or send "
                "Authorization: Bearer TOKEN", "token"), [(b"www-authenticate", b"Bearer")])
        if method in STATE_CHANGING:
            if (reason := p.origin_refusal(headers)) is not None:
                return await _answer(send, 403, _error_body(reason, "origin"))
            length = headers.get("content-length")
            has_body = (length not in (None, "0")) or "chunked" in headers.get("transfer-encoding", "").lower()
            if (reason := p.type_refusal(headers, has_body)) is not None:
                return await _answer(send, 415, _error_body(reason, "content-type"))

        async def send_framed(message):  # no page of another site may frame the dashboard (clickjacking)
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), *FRAME_HEADERS]}
            await send(message)

        return await self.app(scope, receive, send_framed)

    async def _exchange(self, scope, send, headers, query) -> None:
        """``/?token=``: a valid token becomes the cookie, and a redirect drops it from the URL."""
        p = self.policy
        if not hmac.compare_digest(query["token"].encode(), (p.token or "").encode()):
            return await _answer(send, 401, _error_body("the token in the URL is not this server's "
                                                        "(a restarted server prints a new one)", "token"))
        rest = urlencode([(k, v) for k, v in parse_qsl(scope.get("query_string", b"").decode("latin-1"),
                                                      keep_blank_values=True) if k != "token"])
        location = scope.get("root_path", "") + scope["path"] + (f"?{rest}" if rest else "")
        cookie = f"{p.cookie_name}={p.cookie_value}; HttpOnly; SameSite=Strict; Path=/"
        await _answer(send, 303, b"", [(b"location", location.encode("latin-1")), (b"set-cookie", cookie.encode()),
                                       (b"cache-control", b"no-store"), (b"referrer-policy", b"no-referrer")])


async def _answer(send, status: int, body: bytes, extra: list | None = None) -> None:
    headers = [(b"content-length", str(len(body)).encode())] + (extra or [])
    if body:
        headers.append((b"content-type", b"application/json"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def install(app, policy: Policy) -> None:
    """The middleware (outermost: before the body is read) and ``GET /api/csrf``."""
    from fastapi import APIRouter
    from pydantic import BaseModel, ConfigDict, Field

    class CsrfToken(BaseModel):
        model_config = ConfigDict(extra="forbid")

        header: str = Field(description="the header a multipart upload carries the token in")
        csrf_token: str

    router = APIRouter(tags=["security"])

    @router.get("/csrf", response_model=CsrfToken)
    def csrf_token() -> dict:
        """The value of the ``X-Gaitdeck-CSRF`` header a multipart upload needs."""
        return {"header": CSRF_HEADER, "csrf_token": policy.csrf_token}

    app.include_router(router, prefix="/api")
    app.add_middleware(SecurityMiddleware, policy=policy)


# --- viser's internal websocket server -----------------------------------------------------
_guard_lock = threading.Lock()
guarded_servers = 0  # how many viser servers started with the guard (Dashboard.start checks it)


def proxy_refusal(request_headers) -> bool:
    return not hmac.compare_digest(request_headers.get(PROXY_HEADER, "").encode(), PROXY_SECRET.encode())


def _guarded_serve(real_serve):
    def serve(handler, *args, process_request=None, **kwargs):
        global guarded_servers

        def check(connection, request):
            if proxy_refusal(request.headers):
                return connection.respond(http.HTTPStatus.FORBIDDEN, "only gaitdeck's /viser proxy connects here\n")
            return process_request(connection, request) if process_request is not None else None

        with _guard_lock:
            guarded_servers += 1
        return real_serve(handler, *args, process_request=check, **kwargs)

    return serve


class _Delegate:
    """A module seen through one replaced attribute (the rest is the module's own)."""

    def __init__(self, module, **replaced):
        self._module, self._replaced = module, replaced

    def __getattr__(self, name):
        return self._replaced[name] if name in self._replaced else getattr(self._module, name)


def guard_viser() -> None:
    """Make viser's websocket server (viser.infra._infra, which calls
    ``websockets.asyncio.server.serve``) refuse requests without the proxy's secret header.
    Only viser's module sees the wrapped ``serve``; the bridge's servers are untouched."""
    from viser.infra import _infra

    with _guard_lock:
        if isinstance(_infra.websockets, _Delegate):
            return
        ws = _infra.websockets
        server_mod = _Delegate(ws.asyncio.server, serve=_guarded_serve(ws.asyncio.server.serve))
        _infra.websockets = _Delegate(ws, asyncio=_Delegate(ws.asyncio, server=server_mod))


def serve_policy(host: str, port: int, token: str | None = None, token_file: str | None = None,
                 no_token: bool = False, allow_origins=(), allow_hosts=()) -> Policy:
    """The policy of ``gaitdeck serve``'s flags: ``--token``, ``--token-file`` (created 0600 with a
    random token if missing), ``--no-token``, or by default a new random token."""
    if sum((token is not None, token_file is not None, no_token)) > 1:
        raise SecurityError("--token", "give one of --token, --token-file and --no-token")
    if token_file is not None:
        from ..hardware.auth import load_or_create_token

        token, _ = load_or_create_token(token_file)
    elif token is None and not no_token:
        token = secrets.token_urlsafe(32)
    return Policy.create(host, port, token, allow_origins, allow_hosts)
