"""Dashboard latency: from a slider change to the new drawing.

``run_dashboard_benchmark(quick)`` starts the real app in this process (FastAPI + viser,
uvicorn on a free port, the page through ``/`` and the websocket through ``/viser``) and
measures, for steps of the "stance width" slider (it moves the feet, so the feet paths
and footprints are redrawn):

* ``server``: no browser. A websocket client speaking viser's protocol sends the slider's
  GUI update, as a browser would; timed from sending it to the end of the redraw (viser's
  receive, the callback, the session's analysis of the whole cycle, the scene / plot /
  status update in one batch and its flush);
* ``browser_1``: one headless Chromium page. A key press on the slider's handle, timed in
  the page from the keydown to two animation frames after the new feet path reached the
  page's scene store (the first of those frames draws it). The server part of the same
  changes (callback to flush) is reported beside it;
* ``browser_1_walking``: the same with the walking animation playing (what ``gaitdeck
  serve`` starts with; the other measurements keep the robot still to time the redraw alone);
* ``browser_1_of_10``: the one page while 9 more viewers are connected as protocol-level
  clients (they get every redraw but render nothing: as if their browsers ran on their own
  machines). The server side of serving ten viewers, without ten renderers on these cores;
* ``browser_10``: 10 pages open on the one session in this one headless browser; the
  driven page, and the slowest of the 10 for each change (all pages' clocks are the
  machine's wall clock). Ten software renderers share the machine's cores here;
* ``floor``: what software WebGL costs on this machine whatever the scene: the frames per
  second of an empty viser scene and of the dashboard's scene, rendering continuously in
  1 page and in 10 pages at once, and from that the least time in which 10 pages can each
  draw the two frames a change takes (viser applies an update in one frame and draws it in
  the next).

Inputs are 150 ms apart (the page throttles GUI messages to one per 50 ms). It is a
report, not a test: the targets (browser p95 <= 150 ms, server p95 <= 15 ms) are printed
as met or MISSED. The browser renders with software WebGL (SwiftShader) on the same cores
as the server when the machine has no GPU; the report says so.

``python -m gaitdeck.server.bench.dashboard [--quick] [--json]`` prints it.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import socket
import sys
import tempfile
import threading
import time

TARGET_BROWSER_P95_MS = 150.0
TARGET_SERVER_P95_MS = 15.0
SLIDER_LABEL = "stance width [m]"
SLIDER_PATH = "stance_width"
WATCHED_NODE = "/gaitdeck/paths/feet_right"
INPUT_GAP_S = 0.15
VIEWPORT = (1280, 720)


def _percentile(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    xs = sorted(xs)
    k = (len(xs) - 1) * q / 100
    lo, hi = int(k), min(int(k) + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def _stats(xs: list[float]) -> dict:
    return {"n": len(xs), "p50_ms": _percentile(xs, 50), "p95_ms": _percentile(xs, 95),
            "max_ms": max(xs) if xs else None}


class _App:
    """The real app served by uvicorn in a thread, on a free port."""

    def __init__(self, physics: bool = False):
        import uvicorn

        from ..main import build

        from ..security import serve_policy

        self._tmp = tempfile.TemporaryDirectory(prefix="gaitdeck-bench-")
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        policy = serve_policy("127.0.0.1", self.port)
        self.app, self.ctx = build("127.0.0.1", None, self._tmp.name, dashboard=True, policy=policy, physics=physics)
        self.ctx.dashboard.autoplay = False  # the redraw alone, not the walking animation
        self.url = policy.url  # the printed URL: each page's token becomes its cookie
        self.auth = {"Authorization": f"Bearer {policy.token}"}
        self.server = uvicorn.Server(uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, name="bench-uvicorn", daemon=True)

    def __enter__(self):
        import httpx

        self.thread.start()
        deadline = time.monotonic() + 30
        while True:
            try:
                if httpx.get(f"{self.ctx.security.origin}/api/health", headers=self.auth, timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("the app did not start")
            time.sleep(0.05)

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(timeout=10)
        if self.ctx.physics is not None:
            self.ctx.physics.close()
        self.ctx.session.close()
        self._tmp.cleanup()

    @property
    def dashboard(self):
        return self.ctx.dashboard


def _slider_values(n: int) -> list[float]:
    """Alternate one step up and down around the preset value (0.18 m)."""
    return [0.181 if k % 2 == 0 else 0.18 for k in range(n)]


class _ProtocolClients:
    """``n`` websocket clients speaking viser's protocol, on their own event loop thread;
    each drains (and drops) everything the server sends, as a browser's socket would."""

    def __init__(self, app: _App, n: int):
        import msgspec
        import viser
        import websockets
        from viser import _messages

        self._msgspec, self._messages = msgspec, _messages
        self.port = app.dashboard.viser_port
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, name="bench-ws-clients", daemon=True)
        self.thread.start()

        async def connect():
            ws = await websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=[f"viser-v{viser.__version__}"],
                                          max_size=None, compression=None)

            async def drain():
                async for _ in ws:
                    pass
            asyncio.ensure_future(drain())
            # viser counts a client as connected after its first camera message
            await ws.send(msgspec.msgpack.encode(_messages.ViewerCameraMessage(
                (1.0, 0.0, 0.0, 0.0), (1.0, -1.0, 1.0), 0.9, 0.01, 100.0, 720, 1280, (0.0, 0.0, 0.3),
                (0.0, 0.0, 1.0)).as_serializable_dict()))
            return ws

        self.sockets = [self.run(connect()) for _ in range(n)]

    def run(self, coro, timeout=10.0):
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def send_gui_update(self, uuid: str, value, k: int = 0) -> None:
        payload = self._msgspec.msgpack.encode(self._messages.GuiUpdateMessage(uuid, {"value": value}).as_serializable_dict())
        self.run(self.sockets[k].send(payload))

    def close(self) -> None:
        for ws in self.sockets:
            try:
                self.run(ws.close())
            except Exception:  # noqa: BLE001 - closing a benchmark's sockets
                pass
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


def _server_only(app: _App, n: int, n_clients: int = 1) -> dict:
    """A protocol-level client sends the slider's updates (``n_clients - 1`` more only
    receive every redraw); time to the end of each redraw."""
    d = app.dashboard
    uuid = d.controls.handles[SLIDER_PATH]._impl.uuid
    clients = _ProtocolClients(app, n_clients)
    lat, draw, analysis = [], [], []
    try:
        time.sleep(1.0)  # the initial scene replay
        for value in _slider_values(n):
            count = d.redraw_count
            t0 = time.perf_counter()
            clients.send_gui_update(uuid, value)
            try:
                r = d.wait_redraw_count(count + 1, timeout=5.0)
            except TimeoutError:
                continue
            lat.append((r["t"] - t0) * 1000)
            draw.append(r["draw_ms"])
            analysis.append(r["analysis_ms"])
            time.sleep(INPUT_GAP_S)
    finally:
        clients.close()
    return {"clients": n_clients, "send_to_drawn": _stats(lat), "redraw": _stats(draw), "analysis": _stats(analysis)}


def _browser(app: _App, browser, n_pages: int, n_changes: int, viewport=VIEWPORT, n_remote: int = 0) -> dict:
    """``n_pages`` pages in ``browser`` (the first one driven), plus ``n_remote`` protocol-level
    viewers that receive every redraw and render nothing."""
    from . import browser as br

    d = app.dashboard
    remote = _ProtocolClients(app, n_remote) if n_remote else None
    pages = [br.open_dashboard(browser, app.url, viewport=viewport, timeout_s=120) for _ in range(n_pages)]
    try:
        for p in pages:
            p.evaluate(br.JS_PROBE, WATCHED_NODE)
        slider = br.Slider(pages[0], SLIDER_LABEL)
        time.sleep(1.5)  # let the pages settle after the first scene
        driven, slowest, server_ms, missing = [], [], [], 0
        for k in range(n_changes):
            for p in pages:
                p.evaluate("window.__gdProbe.drawn = []")
            n0 = len(d.redraws)
            slider.press("ArrowRight" if k % 2 == 0 else "ArrowLeft")
            t_key = pages[0].evaluate("window.__gdProbe.input")
            per_page = [None] * n_pages
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and any(x is None for x in per_page):
                for i, p in enumerate(pages):
                    if per_page[i] is None:
                        drawn = p.evaluate("window.__gdProbe.drawn")
                        if drawn:
                            per_page[i] = drawn[0][1] - t_key
                time.sleep(0.025)  # polling cost only: the times are taken in the pages
            if per_page[0] is not None:
                driven.append(per_page[0])
            if all(x is not None for x in per_page):
                slowest.append(max(per_page))
            else:
                missing += 1
            server_ms += [m for r in list(d.redraws)[n0:] for m in r["edit_to_drawn_ms"]]
            time.sleep(INPUT_GAP_S)
        out = {"pages": n_pages, "remote_clients": n_remote, "driven_page": _stats(driven), "server": _stats(server_ms),
               "changes_not_seen_by_every_page": missing, "driven_ms": driven}
        if n_pages > 1:
            out["slowest_page"] = _stats(slowest)
        return out
    finally:
        for p in pages:
            p.close()
        if remote is not None:
            remote.close()


def _walking(app: _App, browser, n_changes: int, viewport=VIEWPORT) -> dict:
    """One page with the walking animation playing (what ``gaitdeck serve`` starts with):
    the robot is redrawn 30 times a second besides the slider's changes."""
    d = app.dashboard
    d.playback.playing.value = True  # from code: no client, so only the render loop reacts
    d._wake_view()
    try:
        return _browser(app, browser, 1, n_changes, viewport)
    finally:
        d.playback.playing.value = False
        d._wake_view()


#: Render continuously (viser's own E2E hook: ``__viserMutable.requestRender`` opens a window
#: of back-to-back frames) and count the frames.
JS_RENDER_START = """() => { const m = window.__viserMutable; window.__gdFrames = 0; window.__gdRun = true;
  const loop = () => { window.__gdFrames++; if (window.__gdRun) { m.requestRender(); requestAnimationFrame(loop); } };
  requestAnimationFrame(loop); }"""


def _frame_rate(browser, url: str, ready: str, counts=(1, 10), seconds: float = 2.5, viewport=VIEWPORT) -> dict:
    """Frames per second of continuous rendering with 1 and with 10 pages at once; the
    machine's milliseconds per frame (1000 / total frames per second)."""
    out = {}
    pages = []
    try:
        for n in counts:
            while len(pages) < n:
                page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
                page.goto(url)
                page.wait_for_function(ready, timeout=120000)
                pages.append(page)
            time.sleep(1.5)  # first scene, shaders
            for p in pages:
                p.evaluate(JS_RENDER_START)
            t0 = time.perf_counter()
            time.sleep(seconds)
            frames = [p.evaluate("window.__gdFrames") for p in pages]
            elapsed = time.perf_counter() - t0
            for p in pages:
                p.evaluate("window.__gdRun = false")
            total = sum(frames) / elapsed
            out[f"{n}_pages"] = {"frames_per_s_total": total, "frames_per_s_per_page": total / n,
                                 "machine_ms_per_frame": 1000.0 / total if total else None}
            time.sleep(0.5)
    finally:
        for p in pages:
            p.close()
    return out


def _floor(app: _App, browser, viewport=VIEWPORT) -> dict:
    """Software WebGL on this machine: the dashboard's scene, and the same page with every
    node of its 3D view hidden (an empty viser scene with the same canvas and panels)."""
    from . import browser as br

    d = app.dashboard
    out = {"dashboard_scene": _frame_rate(browser, app.url, br.JS_READY, viewport=viewport)}
    # (from this thread: nothing changes the session meanwhile, so the render thread, which
    # owns these handles, has nothing to redraw)
    nodes = d.scene.nodes()
    shown = [n.visible for n in nodes]
    with d.server.atomic():
        for n in nodes:
            n.visible = False
    d.server.flush()
    try:
        out["empty_scene"] = _frame_rate(browser, app.url, br.JS_READY, viewport=viewport)
    finally:
        with d.server.atomic():
            for n, v in zip(nodes, shown):
                n.visible = v
        d.server.flush()
    for key in ("dashboard_scene", "empty_scene"):
        per_frame = out[key]["10_pages"]["machine_ms_per_frame"]
        # every page draws each change in two frames; ten pages share the machine's cores
        out[key]["ten_pages_two_frames_each_ms"] = None if per_frame is None else 10 * 2 * per_frame
    return out


def _machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name") and ":" in line:
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cpu_count": os.cpu_count(), "system": f"{platform.system()} {platform.release()}",
            "python": platform.python_version()}


def run_dashboard_benchmark(quick: bool, viewport: tuple[int, int] = VIEWPORT) -> dict:
    """Measure the slider-to-drawing latency (see the module docstring); JSON-ready dict.

    ``quick``: 30 / 15 / 8 changes for the server, one page (still, walking, then with 9
    protocol viewers) and ten pages (about 2.5 min here) instead of 100 / 40 / 20 (about 4 min)."""
    from playwright.sync_api import sync_playwright

    from . import browser as br

    n_server, n_one, n_ten = (30, 15, 8) if quick else (100, 40, 20)
    report: dict = {"machine": _machine(), "quick": quick, "slider": SLIDER_LABEL, "viewport": list(viewport),
                    "input_gap_s": INPUT_GAP_S,
                    "targets": {"browser_p95_ms": TARGET_BROWSER_P95_MS, "server_p95_ms": TARGET_SERVER_P95_MS}}
    with _App() as app:
        report["server"] = _server_only(app, n_server)
        report["server_10"] = _server_only(app, n_server, n_clients=10)
        if br.chromium_executable() is None:
            report["browser_error"] = "chromium is not installed (apt install chromium)"
        else:
            with sync_playwright() as p:
                browser = br.launch(p)
                try:
                    page = br.open_dashboard(browser, app.url, viewport=viewport)
                    report["webgl_renderer"] = page.evaluate(
                        "(() => { const c = document.createElement('canvas').getContext('webgl2');"
                        " const e = c && c.getExtension('WEBGL_debug_renderer_info');"
                        " return c ? (e ? c.getParameter(e.UNMASKED_RENDERER_WEBGL) : 'webgl2') : 'none'; })()")
                    page.close()
                    report["browser_1"] = _browser(app, browser, 1, n_one, viewport)
                    report["browser_1_of_10"] = _browser(app, browser, 1, n_one, viewport, n_remote=9)
                    report["browser_1_walking"] = _walking(app, browser, n_one, viewport)
                    report["browser_10"] = _browser(app, browser, 10, n_ten, viewport)
                    report["floor"] = _floor(app, browser, viewport)
                finally:
                    browser.close()
    srv = report["server"]["send_to_drawn"]["p95_ms"]
    b1 = report.get("browser_1", {}).get("driven_page", {}).get("p95_ms")
    r10 = report.get("browser_1_of_10", {})
    b10 = report.get("browser_10", {})
    srv10 = report.get("server_10", {}).get("send_to_drawn", {}).get("p95_ms")
    report["met"] = {"server_p95": srv is not None and srv <= TARGET_SERVER_P95_MS,
                     "server_10_clients_p95": _le(srv10, TARGET_SERVER_P95_MS),
                     "browser_p95": b1 is not None and b1 <= TARGET_BROWSER_P95_MS,
                     "browser_walking_p95": _le(report.get("browser_1_walking", {}).get("driven_page", {}).get("p95_ms"),
                                                TARGET_BROWSER_P95_MS),
                     "ten_viewers_server_p95": _le(r10.get("server", {}).get("p95_ms"), TARGET_SERVER_P95_MS),
                     "ten_viewers_browser_p95": _le(r10.get("driven_page", {}).get("p95_ms"), TARGET_BROWSER_P95_MS),
                     "ten_pages_here_slowest_p95": _le(b10.get("slowest_page", {}).get("p95_ms"), TARGET_BROWSER_P95_MS)}
    return report


def _le(x, bound) -> bool:
    return x is not None and x <= bound


def _fmt(x) -> str:
    return "   n/a" if x is None else f"{x:6.1f}"


def format_dashboard_benchmark(report: dict) -> str:
    """The report as a few lines of text."""
    m = report["machine"]
    lines = [f"dashboard latency, slider '{report['slider']}' -> new drawing "
             f"({'quick' if report['quick'] else 'full'} run, inputs {report['input_gap_s'] * 1000:.0f} ms apart)",
             f"machine: {m['cpu']} x{m['cpu_count']}, {m['system']}, Python {m['python']}"]
    if "webgl_renderer" in report:
        lines.append(f"browser: headless Chromium {report['viewport'][0]}x{report['viewport'][1]}, "
                     f"WebGL renderer: {report['webgl_renderer']}")
    lines.append(" " * 60 + "n    p50     p95     max   [ms]")
    s = report["server"]

    def row(name, st):
        return f"  {name:58s}{st['n']:3d} {_fmt(st['p50_ms'])}  {_fmt(st['p95_ms'])}  {_fmt(st['max_ms'])}"

    lines.append(row("server, 1 client: GUI message -> redraw flushed", s["send_to_drawn"]))
    lines.append(row("  of which the redraw (scene+plots+GUI)", s["redraw"]))
    lines.append(row("  of which the analysis of the cycle", s["analysis"]))
    if "server_10" in report:
        lines.append(row("server, 10 clients: GUI message -> redraw flushed", report["server_10"]["send_to_drawn"]))
    titles = {"browser_1": "1 page", "browser_1_walking": "1 page, robot walking",
              "browser_1_of_10": "1 page + 9 protocol viewers", "browser_10": "10 pages here"}
    for key in ("browser_1", "browser_1_walking", "browser_1_of_10", "browser_10"):
        b = report.get(key)
        if not b:
            continue
        name = titles[key]
        lines.append(row(f"{name}: key -> drawn, driven page", b["driven_page"]))
        if "slowest_page" in b:
            lines.append(row(f"{name}: key -> drawn, slowest page", b["slowest_page"]))
        lines.append(row(f"{name}: server (callback -> flushed)", b["server"]))
        if b["changes_not_seen_by_every_page"]:
            lines.append(f"  {b['changes_not_seen_by_every_page']} change(s) not seen by every page within 5 s")
    fl = report.get("floor")
    if fl:
        lines.append("software WebGL here, rendering continuously (machine ms per frame = 1000 / total frames/s):")
        for key, label in (("dashboard_scene", "dashboard scene"), ("empty_scene", "same page, 3D view empty")):
            f = fl[key]
            lines.append(f"  {label:26s} 1 page {f['1_pages']['frames_per_s_total']:5.1f} frames/s "
                         f"({_fmt(f['1_pages']['machine_ms_per_frame']).strip()} ms each); 10 pages "
                         f"{f['10_pages']['frames_per_s_total']:5.1f} frames/s in total "
                         f"({_fmt(f['10_pages']['machine_ms_per_frame']).strip()} ms of machine each)")
        lines.append(f"  => 10 pages x 2 frames a change take >= "
                     f"{_fmt(fl['empty_scene']['ten_pages_two_frames_each_ms']).strip()} ms even with an empty 3D view "
                     f"({_fmt(fl['dashboard_scene']['ten_pages_two_frames_each_ms']).strip()} ms with the dashboard's)")
    if "browser_error" in report:
        lines.append(f"  browser: {report['browser_error']}")
    t, met = report["targets"], report["met"]

    def word(ok):
        return "met" if ok else "MISSED"
    lines.append(f"targets: server p95 <= {t['server_p95_ms']:g} ms: {word(met['server_p95'])}; "
                 f"browser p95 <= {t['browser_p95_ms']:g} ms (one page): {word(met['browser_p95'])}")
    if "server_10" in report:
        lines.append(f"  server p95 with 10 clients: {word(met['server_10_clients_p95'])}")
    if "browser_1_walking" in report:
        lines.append(f"  one page, robot walking: {word(met['browser_walking_p95'])}")
    if "browser_1_of_10" in report:
        lines.append(f"  1 page + 9 protocol viewers: browser {word(met['ten_viewers_browser_p95'])}, server part "
                     f"(shares the cores with the page) {word(met['ten_viewers_server_p95'])}; "
                     f"10 pages in this one browser, slowest page: {word(met['ten_pages_here_slowest_p95'])}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="gaitdeck-dashboard-bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer changes (about 1.5 min instead of 3)")
    ap.add_argument("--json", action="store_true", help="print the report as JSON")
    ap.add_argument("--viewport", default=f"{VIEWPORT[0]}x{VIEWPORT[1]}", help="browser page size, WxH")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.viewport.lower().split("x"))
    report = run_dashboard_benchmark(args.quick, (w, h))
    print(json.dumps(report, indent=2) if args.json else format_dashboard_benchmark(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
