"""Serving the dashboard from the FastAPI app: one URL, offline.

viser is not ASGI, so it runs its own websocket server on another port, bound to
127.0.0.1 and refusing every request without the proxy's secret header
(:func:`gaitdeck.server.security.guard_viser`: a page cannot reach it directly). FastAPI serves:

* ``/``: viser's own built client (one self-contained page shipped in the viser wheel: no
  CDN), with gaitdeck's title, favicon and styles, and a boot script that points the
  client at the websocket (``?websocket=...``) before the client starts;
* ``/viser``: a websocket proxy to viser's server that forwards the ``viser-vX.Y.Z``
  subprotocol and every frame unchanged, so the page needs only the one port the user
  was given (SSH tunnels, containers and firewalls see a single port); the security
  middleware has checked its Host, Origin and token before it gets here;
* ``/static/<file>`` and ``/favicon.ico``: the files of ``gaitdeck.web_assets``.
"""

from __future__ import annotations

import asyncio
import contextlib
import gzip
import json
import re
from functools import lru_cache
from importlib import resources
from pathlib import Path

import viser
from fastapi import FastAPI, Request, WebSocket
from fastapi.responses import HTMLResponse, Response

from ..security import PROXY_HEADER, PROXY_SECRET

ASSETS = "gaitdeck.web_assets"
MIME = {".svg": "image/svg+xml", ".css": "text/css; charset=utf-8", ".js": "application/javascript",
        ".html": "text/html; charset=utf-8", ".png": "image/png", ".ico": "image/x-icon"}
WEBSOCKET_PATH = "viser"  # relative to the page, so the dashboard also works under a path prefix


def asset_bytes(name: str) -> bytes:
    """A file of ``gaitdeck.web_assets`` (FileNotFoundError if it is not one)."""
    if "/" in name or "\\" in name or name.startswith(".") or name.endswith(".py"):
        raise FileNotFoundError(name)
    return resources.files(ASSETS).joinpath(name).read_bytes()


@lru_cache(maxsize=1)
def viser_client_html() -> str:
    """The built client page of the installed viser."""
    return (Path(viser.__file__).resolve().parent / "client" / "build" / "index.html").read_text(encoding="utf-8")


def dashboard_html(mode: str, viser_port: int) -> str:
    """viser's client page with gaitdeck's head: title, favicon, styles and the boot script."""
    page = viser_client_html()
    page = re.sub(r'<link\s+rel="icon"[^>]*>', "", page, count=1, flags=re.S)
    page = re.sub(r"<title>.*?</title>", "", page, count=1, flags=re.S)
    page = page.replace('content="Viser client"', 'content="gaitdeck: live gait tuning dashboard"', 1)
    config = json.dumps({"mode": mode, "port": viser_port, "path": WEBSOCKET_PATH})
    boot = asset_bytes("dashboard_boot.js").decode("utf-8").replace("__GAITDECK_CONFIG__", config)
    head = ('<title>gaitdeck</title>\n    <link rel="icon" type="image/svg+xml" href="static/favicon.svg" />\n'
            f"    <script>{boot}</script>\n")
    # First in <head>: the boot script must run before viser's loader reads the URL.
    page = page.replace("<head>", "<head>\n    " + head, 1)
    # Last in <body>: after the style viser's loader appends to <head>, so ours wins ties.
    page = page.replace("</body>", '  <link rel="stylesheet" href="static/gaitdeck.css" />\n  </body>', 1)
    return page


class _PageCache:
    def __init__(self):
        self.key = None
        self.plain = b""
        self.gz = b""

    def get(self, mode: str, port: int) -> tuple[bytes, bytes]:
        if self.key != (mode, port):
            self.plain = dashboard_html(mode, port).encode("utf-8")
            self.gz = gzip.compress(self.plain, compresslevel=6)
            self.key = (mode, port)
        return self.plain, self.gz


def mount(app: FastAPI, dashboard) -> None:
    """Add ``/``, ``/viser``, ``/static/*`` and ``/favicon.ico`` to ``app``."""
    cache = _PageCache()

    @app.get("/", include_in_schema=False)
    def dashboard_page(request: Request) -> Response:
        port = dashboard.viser_port
        if port is None:
            return HTMLResponse("<!doctype html><title>gaitdeck</title><p>The dashboard is not running "
                                "(the server is starting or stopping).</p>", status_code=503)
        plain, gz = cache.get("proxy", port)
        headers = {"Cache-Control": "no-cache"}
        if "gzip" in request.headers.get("accept-encoding", ""):
            return Response(gz, media_type="text/html; charset=utf-8", headers={**headers, "Content-Encoding": "gzip"})
        return Response(plain, media_type="text/html; charset=utf-8", headers=headers)

    @app.get("/static/{name}", include_in_schema=False)
    def static_file(name: str) -> Response:
        try:
            data = asset_bytes(name)
        except (FileNotFoundError, IsADirectoryError, OSError):
            return Response("not found", status_code=404, media_type="text/plain")
        return Response(data, media_type=MIME.get(Path(name).suffix, "application/octet-stream"),
                        headers={"Cache-Control": "max-age=3600"})

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> Response:
        return Response(asset_bytes("favicon.svg"), media_type="image/svg+xml")

    @app.websocket(f"/{WEBSOCKET_PATH}")
    async def viser_proxy(ws: WebSocket) -> None:
        await proxy_websocket(ws, dashboard.viser_port)


async def proxy_websocket(ws: WebSocket, viser_port: int | None) -> None:
    """Forward one browser websocket to viser's server, frames unchanged, both ways."""
    import websockets

    if viser_port is None:
        await ws.close(code=1013)
        return
    offered = [p for p in ws.scope.get("subprotocols", []) if p.startswith("viser-v")]
    try:
        upstream = await websockets.connect(f"ws://127.0.0.1:{viser_port}", subprotocols=offered or None,
                                            additional_headers={PROXY_HEADER: PROXY_SECRET},
                                            max_size=None, compression=None, open_timeout=5, ping_interval=None)
    except (OSError, asyncio.TimeoutError, websockets.WebSocketException):
        await ws.close(code=1011)
        return
    await ws.accept(subprotocol=upstream.subprotocol)

    async def browser_to_viser() -> None:
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            data = msg.get("bytes")
            await upstream.send(data if data is not None else msg.get("text", ""))

    async def viser_to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await ws.send_bytes(data)
            else:
                await ws.send_text(data)

    tasks = [asyncio.ensure_future(browser_to_viser()), asyncio.ensure_future(viser_to_browser())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(BaseException):
                await t
        close_code = upstream.close_code or 1000
        close_reason = upstream.close_reason or ""
        with contextlib.suppress(BaseException):
            await upstream.close()
        with contextlib.suppress(BaseException):
            await ws.close(code=close_code if 1000 <= close_code < 5000 and close_code not in (1005, 1006) else 1000,
                           reason=close_reason[:120])
