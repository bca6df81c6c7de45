"""Acceptance, in real Chromium with two origins: a page served on another port of 127.0.0.1
tries what moved the robot before (a form POST to /api/robot/reset, a ``no-cors`` text/plain
fetch to /api/import?apply=true&save_as=..., bodiless POSTs to /api/robot/push and /start, and
a websocket to /viser, and to viser's own port, pressing a robot-panel button). All are refused:
the robot stays in e-stop and the live set is unchanged. The same script run in the dashboard's
own page works (with application/yaml for the file: text/plain is refused on every origin)."""

from __future__ import annotations

import http.server
import threading
import time

import httpx
import viser

from gaitdeck.gait.params_io import dump_params
from gaitdeck.gait.presets import get_preset
from gaitdeck.server.bench import browser as br
from tests.support.waiting import wait_until

from .conftest import free_port

#: The attack: every request of the finding, each awaited; statuses are readable only from the
#: dashboard's own origin (a foreign page's no-cors answers are opaque, status 0).
ATTACK_JS = """
async ({dash, viserPort, button, yaml, importType, subprotocol, settle, mode}) => {
  const out = {};
  const sink = document.createElement('iframe');
  sink.name = 'sink';
  document.body.appendChild(sink);
  const form = document.createElement('form');
  form.method = 'POST'; form.action = dash + '/api/robot/reset'; form.target = 'sink';
  document.body.appendChild(form);
  await new Promise((resolve) => { sink.onload = resolve; form.submit(); setTimeout(resolve, 5000); });
  if (settle) {  // own origin only (a foreign page cannot read the answer): wait for the reset to land
    for (let i = 0; i < 300; i++) {
      const st = await (await fetch(dash + '/api/robot')).json();
      if (st.bridge && st.bridge.state === 'standing') break;
      await new Promise((r) => setTimeout(r, 100));
    }
  }
  const post = async (path, init) => {
    try { const r = await fetch(dash + path, {method: 'POST', mode, credentials: 'include', ...init});
          return r.status; } catch (e) { return 'error: ' + e; }
  };
  out.import_ = await post('/api/import?apply=true&save_as=planted', {headers: {'content-type': importType}, body: yaml});
  out.push = await post('/api/robot/push', {});
  out.start = await post('/api/robot/start', {});
  // viser's client messages are msgpack maps; a client counts as connected (its GUI presses are
  // handled) once it has sent its camera, so send that first, then press the button
  const enc = new TextEncoder();
  const mp = (v) => {
    if (v === true) return [0xc3];
    if (typeof v === 'string') { const b = enc.encode(v); return [0xd9, b.length, ...b]; }
    if (typeof v === 'number') { const d = new DataView(new ArrayBuffer(8)); d.setFloat64(0, v);
                                 return [0xcb, ...new Uint8Array(d.buffer)]; }
    if (Array.isArray(v)) return [0x90 | v.length, ...v.flatMap(mp)];
    if ('int' in v) return [0xcd, v.int >> 8, v.int & 255];
    const keys = Object.keys(v);
    return [0x80 | keys.length, ...keys.flatMap((k) => [...mp(k), ...mp(v[k])])];
  };
  const camera = new Uint8Array(mp({type: 'ViewerCameraMessage', wxyz: [1, 0, 0, 0], position: [1, -1, 1], fov: 1.0,
    near: 0.01, far: 100, image_height: {int: 480}, image_width: {int: 640}, look_at: [0, 0, 0],
    up_direction: [0, 0, 1]}));
  const press = new Uint8Array(mp({type: 'GuiUpdateMessage', uuid: button, updates: {value: true}}));
  const socket = (url) => new Promise((resolve) => {
    const st = {opened: false, messages: 0, closed: null};
    let ws;
    try { ws = new WebSocket(url, [subprotocol]); } catch (e) { st.closed = 'throw: ' + e; resolve(st); return; }
    ws.binaryType = 'arraybuffer';
    ws.onopen = () => { st.opened = true; };
    ws.onmessage = () => {
      st.messages += 1;
      if (st.messages === 1) { ws.send(camera); ws.send(press); setTimeout(() => { ws.close(); }, 1500); }
    };
    ws.onclose = (e) => { st.closed = e.code; resolve(st); };
    setTimeout(() => { st.closed = st.closed || 'timeout'; resolve(st); }, 15000);
  });
  out.ws = await socket(dash.replace('http', 'ws') + '/viser');
  out.direct = await socket('ws://127.0.0.1:' + viserPort);
  return out;
}
"""


class ForeignSite:
    """Another origin: a tiny HTTP server on another port of 127.0.0.1 serving one page."""

    def __init__(self):
        page = b"<!doctype html><title>not the dashboard</title><p>cat pictures</p>"

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                self.send_response(200)
                self.send_header("Content-Type", "text/html")
                self.send_header("Content-Length", str(len(page)))
                self.end_headers()
                self.wfile.write(page)

            def log_message(self, *args):
                pass

        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}/"
        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()


def _api(srv, method: str, path: str) -> dict:
    r = httpx.request(method, f"{srv.base_url}{path}", headers=srv.auth, timeout=30)
    assert r.status_code == 200, r.text
    return r.json()


def _wait_state(srv, state: str, timeout_s: float = 30.0) -> None:
    def robot_state():
        return _api(srv, "GET", "/api/robot")["bridge"]["state"]

    wait_until(lambda: robot_state() == state, timeout_s, f"the robot {state}", poll_s=0.1,
               explain=lambda: f"the robot is {robot_state()}")


def _attack_args(srv, button: str, import_type: str, settle: bool = False, mode: str = "no-cors") -> dict:
    """``mode``: the fetches' mode. A foreign page's are no-cors (no preflight: which is why they got
    through before); in no-cors a browser drops a non-simple Content-Type such as application/yaml,
    so the dashboard's own page fetches in the default mode (cors, same-origin here)."""
    return {"dash": srv.base_url, "viserPort": srv.dashboard.viser_port, "button": button,
            "yaml": dump_params(get_preset("march_in_place"), "yaml"), "importType": import_type,
            "subprotocol": f"viser-v{viser.__version__}", "settle": settle, "mode": mode}


def test_a_foreign_page_cannot_move_the_robot_and_the_dashboard_s_own_page_can(robot_server, browser):
    srv = robot_server
    panel = srv.dashboard.robot_panel
    _wait_state(srv, "standing")
    _api(srv, "POST", "/api/robot/estop")
    _wait_state(srv, "estop")
    live_before = _api(srv, "GET", "/api/params")
    assert get_preset("march_in_place").model_dump(mode="json") != live_before["params"]

    # the user is logged in to the dashboard in this browser (its cookie exists), and visits another site
    context = browser.new_context()
    try:
        own = context.new_page()
        own.goto(srv.url)
        own.wait_for_function(br.JS_READY, timeout=60000)
        with ForeignSite() as site:
            foreign = context.new_page()
            foreign.goto(site.url)
            out = foreign.evaluate(ATTACK_JS, _attack_args(srv, panel.reset_button._impl.uuid, "text/plain"))
        assert out["ws"]["opened"] is False and out["ws"]["messages"] == 0, out
        assert out["direct"]["opened"] is False and out["direct"]["messages"] == 0, out
        time.sleep(1.0)  # anything that got through has had time to act
        assert _api(srv, "GET", "/api/robot")["bridge"]["state"] == "estop"
        assert _api(srv, "GET", "/api/params") == live_before
        assert httpx.get(f"{srv.base_url}/api/presets/planted", headers=srv.auth).status_code == 404

        # from the dashboard's own origin a text/plain body is refused too: the rule is the type
        plain = own.evaluate("""async ({dash, yaml}) => (await fetch(dash + '/api/import?apply=true&save_as=planted',
            {method: 'POST', headers: {'content-type': 'text/plain'}, body: yaml})).status""",
                             _attack_args(srv, "", "text/plain"))
        assert plain == 415
        # the same script from the dashboard's own origin, with the file as application/yaml: the form
        # POST (bodiless) clears the e-stop, the import makes the set live and saves it, push and start
        # walk it, and the E-STOP button pressed over the page's own websocket stops the robot
        out = own.evaluate(ATTACK_JS, _attack_args(srv, panel.estop_button._impl.uuid, "application/yaml", True, "cors"))
        assert out["import_"] == 200 and out["push"] == 200 and out["start"] == 200, out
        assert out["ws"]["opened"] is True and out["ws"]["messages"] > 0, out
        assert out["direct"]["opened"] is False, out  # viser's own port refuses this origin too
        _wait_state(srv, "estop")  # the E-STOP press over the websocket
        assert _api(srv, "GET", "/api/params")["params"] == get_preset("march_in_place").model_dump(mode="json")
        assert httpx.get(f"{srv.base_url}/api/presets/planted", headers=srv.auth).status_code == 200
    finally:
        context.close()
