"""Who may talk to the dashboard (server/security.py): the Host check (DNS rebinding), the
token flow (URL token -> cookie -> API and websocket), the Origin and content-type rules, the
options of ``gaitdeck serve``, and viser's internal port, which answers only the proxy."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
import viser
import websockets
from fastapi.testclient import TestClient

from gaitdeck.server.main import build
from gaitdeck.server.security import Policy, SecurityError, serve_policy

from .conftest import LiveServer, login, policy_for

PORT = 18080
ORIGIN = f"http://127.0.0.1:{PORT}"
SUBPROTOCOL = [f"viser-v{viser.__version__}"]


@pytest.fixture
def app_ctx(tmp_path):
    app, ctx = build("127.0.0.1", None, str(tmp_path / "data"), dashboard=False, policy=policy_for(PORT))
    yield app, ctx
    ctx.session.close()


@pytest.fixture
def anonymous(app_ctx):
    """A client at the served origin that has not opened the printed URL."""
    with TestClient(app_ctx[0], base_url=ORIGIN) as c:
        yield c


def run_async(coro_fn):
    # in a thread of its own: another test's event loop may still run in this one
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(lambda: asyncio.run(coro_fn())).result(60)


# --- Host: DNS rebinding --------------------------------------------------------------------------
@pytest.mark.parametrize("method, path", [("GET", "/api/health"), ("GET", "/api/params"), ("GET", "/openapi.json"),
                                          ("POST", "/api/robot/reset"), ("PUT", "/api/params")])
def test_a_dns_rebinding_host_is_refused_on_every_route_even_with_the_token(app_ctx, anonymous, method, path):
    token = app_ctx[1].security.token
    r = anonymous.request(method, path, headers={"Host": f"attacker.example:{PORT}",
                                                 "Authorization": f"Bearer {token}"})
    assert r.status_code == 403 and r.json()["errors"][0]["field"] == "host"
    assert "attacker.example" in r.json()["detail"] and "--allow-host" in r.json()["detail"]


@pytest.mark.parametrize("host", [f"127.0.0.1:{PORT}", f"localhost:{PORT}", f"[::1]:{PORT}", "LOCALHOST"])
def test_the_loopback_names_of_a_loopback_bind_are_its_own(app_ctx, anonymous, host):
    token = app_ctx[1].security.token
    r = anonymous.get("/api/health", headers={"Host": host, "Authorization": f"Bearer {token}"})
    assert r.status_code == 200, r.text


def test_allow_host_adds_a_name_and_a_wildcard_bind_knows_the_machine():
    p = Policy.create("127.0.0.1", PORT, "t" * 32, allow_hosts=["robot-lab.local"])
    assert p.host_refusal({"host": "robot-lab.local:18080"}) is None
    assert p.host_refusal({"host": "attacker.example"}) is not None
    wide = Policy.create("0.0.0.0", PORT, "t" * 32)
    assert wide.host_refusal({"host": "127.0.0.1:18080"}) is None
    assert wide.host_refusal({"host": "attacker.example:18080"}) is not None
    assert wide.host_refusal({}) is not None


# --- the token --------------------------------------------------------------------------------------
def test_without_the_token_every_route_is_401(anonymous):
    for method, path in (("GET", "/"), ("GET", "/api/params"), ("POST", "/api/params/undo"), ("GET", "/api/csrf")):
        r = anonymous.request(method, path)
        assert r.status_code == 401 and r.json()["errors"][0]["field"] == "token", (path, r.text)
    assert anonymous.get("/?token=not-the-token").status_code == 401
    assert anonymous.get("/api/params", headers={"Authorization": "Bearer not-the-token"}).status_code == 401
    assert anonymous.get("/api/params", headers={"Cookie": f"gaitdeck-token-{PORT}=forged"}).status_code == 401


def test_the_url_token_becomes_an_httponly_strict_cookie_and_a_redirect_drops_it(app_ctx, anonymous):
    policy = app_ctx[1].security
    assert policy.url == f"{ORIGIN}/?token={policy.token}"
    r = anonymous.get(policy.url + "&websocket=x", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/?websocket=x"
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"gaitdeck-token-{PORT}=") and policy.token not in cookie
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
    assert anonymous.get("/api/params").status_code == 200  # the cookie from now on
    assert anonymous.put("/api/params", json=anonymous.get("/api/params").json()["params"]).status_code == 200


def test_scripts_send_the_token_as_a_bearer_header_or_a_query(app_ctx, anonymous):
    token = app_ctx[1].security.token
    assert anonymous.get("/api/params", headers={"Authorization": f"Bearer {token}"}).status_code == 200
    assert anonymous.get(f"/api/params?token={token}").status_code == 200
    assert anonymous.post("/api/params/undo", headers={"Authorization": f"Bearer {token}"}).status_code in (200, 409)


def test_token_options_of_serve(tmp_path):
    assert serve_policy("127.0.0.1", PORT, token="s" * 20).token == "s" * 20
    assert serve_policy("127.0.0.1", PORT).token != serve_policy("127.0.0.1", PORT).token  # fresh each start
    assert serve_policy("127.0.0.1", PORT, no_token=True).url == f"{ORIGIN}/"
    f = tmp_path / "dash-token"
    made = serve_policy("127.0.0.1", PORT, token_file=str(f)).token
    assert (f.stat().st_mode & 0o777) == 0o600 and serve_policy("::1", PORT, token_file=str(f)).token == made
    with pytest.raises(SecurityError, match="beyond loopback"):
        serve_policy("0.0.0.0", PORT, no_token=True)
    with pytest.raises(SecurityError, match="one of"):
        serve_policy("127.0.0.1", PORT, token="s" * 20, no_token=True)
    with pytest.raises(SecurityError, match="16 characters"):
        serve_policy("127.0.0.1", PORT, token="short")
    with pytest.raises(SecurityError, match="not an origin"):
        serve_policy("127.0.0.1", PORT, allow_origins=["javascript:alert(1)"])


def test_serve_beyond_loopback_without_a_token_exits_2(capsys):
    from gaitdeck.server.cli import main

    assert main(["serve", "--host", "0.0.0.0", "--port", "0", "--no-token", "--robot", "none"]) == 2
    assert "--token" in capsys.readouterr().err


# --- Origin and content types -----------------------------------------------------------------------
@pytest.fixture
def client(app_ctx):
    with TestClient(app_ctx[0], base_url=ORIGIN) as c:
        login(c, app_ctx[1].security.url)
        yield c


@pytest.mark.parametrize("origin", ["http://127.0.0.1:9999", "http://attacker.example", "null",
                                    f"https://127.0.0.1:{PORT}"])
def test_a_foreign_origin_cannot_change_state_even_with_the_cookie(client, app_ctx, origin):
    ctx = app_ctx[1]
    before = ctx.session.state().version
    params = client.get("/api/params").json()["params"]
    for method, path, body in (("POST", "/api/robot/reset", None), ("POST", "/api/params/reset", None),
                               ("PUT", "/api/params", params), ("DELETE", "/api/presets/x", None)):
        r = client.request(method, path, json=body, headers={"Origin": origin})
        assert r.status_code == 403 and r.json()["errors"][0]["field"] == "origin", (path, r.text)
    assert ctx.session.state().version == before


def test_the_served_origin_and_allowed_origins_may(tmp_path):
    policy = serve_policy("127.0.0.1", PORT, allow_origins=["https://gait.lab.example/"])
    app, ctx = build("127.0.0.1", None, str(tmp_path), dashboard=False, policy=policy)
    try:
        with TestClient(app, base_url=ORIGIN) as c:
            login(c, policy.url)
            for origin in (ORIGIN, f"http://localhost:{PORT}", "https://gait.lab.example"):
                r = c.post("/api/params/reset", json={"preset": "march_in_place"}, headers={"Origin": origin})
                assert r.status_code == 200, (origin, r.text)
    finally:
        ctx.session.close()


def test_without_origin_a_cross_site_fetch_is_refused_and_a_script_is_not(client):
    assert client.post("/api/params/undo", headers={"Sec-Fetch-Site": "cross-site"}).status_code == 403
    assert client.post("/api/params/undo", headers={"Sec-Fetch-Site": "same-site"}).status_code == 403
    assert client.post("/api/params/undo", headers={"Sec-Fetch-Site": "same-origin"}).status_code in (200, 409)
    assert client.post("/api/params/undo").status_code in (200, 409)  # curl: neither header; the token gates it


def test_multipart_needs_the_csrf_header_or_a_bearer_token(client, app_ctx):
    from gaitdeck.gait.params_io import dump_params
    from gaitdeck.gait.presets import get_preset

    files = {"file": ("set.yaml", dump_params(get_preset("turn_left"), "yaml").encode())}
    assert client.post("/api/import", files=files).status_code == 415
    assert client.post("/api/import", files=files, headers={"X-Gaitdeck-CSRF": "guess"}).status_code == 415
    csrf = client.get("/api/csrf").json()
    assert client.post("/api/import", files=files, headers={csrf["header"]: csrf["csrf_token"]}).status_code == 200
    bearer = {"Authorization": f"Bearer {app_ctx[1].security.token}"}
    assert client.post("/api/import", files=files, headers=bearer).status_code == 200


def test_a_websocket_from_a_rebinding_host_or_a_foreign_origin_is_closed_before_it_opens(app_ctx, anonymous):
    from starlette.websockets import WebSocketDisconnect

    bearer = {"Authorization": f"Bearer {app_ctx[1].security.token}"}
    for headers, word in (({"Host": "attacker.example", **bearer}, "attacker.example"),
                          ({"Origin": "http://127.0.0.1:9", **bearer}, "Origin"), ({}, "token")):
        with pytest.raises(WebSocketDisconnect) as e:
            with anonymous.websocket_connect(f"ws://127.0.0.1:{PORT}/viser", headers=headers, subprotocols=SUBPROTOCOL):
                pass
        assert e.value.code == 1008 and word in e.value.reason


def test_no_page_of_another_site_may_frame_the_dashboard(client):
    r = client.get("/api/health")
    assert r.headers["x-frame-options"] == "DENY" and "frame-ancestors 'none'" in r.headers["content-security-policy"]


# --- the /viser websocket and viser's own port --------------------------------------------------------
@pytest.fixture(scope="module")
def live(tmp_path_factory):
    with LiveServer(tmp_path_factory.mktemp("security-live")) as srv:
        yield srv


async def _first_frame(url: str, **kwargs):
    async with websockets.connect(url, subprotocols=SUBPROTOCOL, max_size=None, open_timeout=10, **kwargs) as ws:
        return await asyncio.wait_for(ws.recv(), 10)


def _refused(url: str, **kwargs) -> int:
    """The HTTP status of a refused upgrade (an accepted one fails the test)."""
    async def attempt():
        try:
            await _first_frame(url, **kwargs)
        except websockets.InvalidStatus as e:
            return e.response.status_code
        raise AssertionError(f"{url} accepted the websocket")
    return run_async(attempt)


def test_the_viser_websocket_needs_the_cookie_and_the_served_origin(live):
    url = f"ws://127.0.0.1:{live.port}/viser"
    web = httpx.Client()
    web.get(live.url, follow_redirects=False)
    cookie = "; ".join(f"{k}={v}" for k, v in web.cookies.items())
    first = run_async(lambda: _first_frame(url, additional_headers={"Cookie": cookie, "Origin": live.base_url}))
    assert isinstance(first, bytes) and len(first) > 100
    assert _refused(url) == 403  # no token
    assert _refused(url, additional_headers={"Cookie": cookie, "Origin": "http://127.0.0.1:9"}) == 403
    assert isinstance(run_async(lambda: _first_frame(url, additional_headers=live.auth)), bytes)  # a script


def test_viser_s_own_port_refuses_everyone_but_the_proxy(live):
    port = live.dashboard.viser_port
    assert port != live.port
    assert _refused(f"ws://127.0.0.1:{port}") == 403
    assert _refused(f"ws://127.0.0.1:{port}", additional_headers={"X-Gaitdeck-Proxy": "guess"}) == 403
    r = httpx.get(f"http://127.0.0.1:{port}/", timeout=10)  # viser's own copy of the page
    assert r.status_code == 403 and "proxy" in r.text
