"""Fixtures of the dashboard tests: the real app (FastAPI + viser) served by uvicorn in a
thread, and a real headless Chromium driven by the pip playwright package.

Chromium is Debian's (``shutil.which("chromium")``); playwright never downloads a browser.
Locally the browser tests skip when chromium is missing; with ``CI=true`` they fail instead.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time

import httpx
import pytest

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]


def free_port(host: str = "127.0.0.1") -> int:
    """A port that was free a moment ago (uvicorn does not print the port of port 0)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def policy_for(port: int, host: str = "127.0.0.1", **options):
    """The security policy ``gaitdeck serve --port PORT`` makes (a fresh token by default)."""
    from gaitdeck.server.security import serve_policy

    return serve_policy(host, port, **options)


def login(client, url: str) -> None:
    """Open the URL the server prints, as a user does: its ``?token=`` becomes the session cookie."""
    r = client.get(url, follow_redirects=False)
    assert r.status_code == 303 and "token" not in r.headers["location"], (r.status_code, r.text[:200])


def served_client(app, ctx):
    """A TestClient of the app at its served origin, logged in through the printed URL (use it as a
    context manager, as TestClient)."""
    from fastapi.testclient import TestClient

    client = TestClient(app, base_url=ctx.security.origin)
    login(client, ctx.security.url)
    return client


class LiveServer:
    """``server.main.build`` served by uvicorn on a free port, in a thread; ``url`` is the URL it
    prints (with the token), ``auth`` the header scripts send."""

    def __init__(self, data_dir, autoplay: bool = False, physics: bool = False):
        import uvicorn

        from gaitdeck.server.main import build

        self.host = "127.0.0.1"
        self.port = free_port(self.host)
        self.app, self.ctx = build(self.host, None, str(data_dir), dashboard=True, policy=policy_for(self.port),
                                   physics=physics)
        # a still robot keeps software WebGL idle between the test's inputs
        self.ctx.dashboard.autoplay = autoplay
        self.base_url = f"http://{self.host}:{self.port}"
        self.url = self.ctx.security.url
        self.auth = {"Authorization": f"Bearer {self.ctx.security.token}"}
        self.server = uvicorn.Server(uvicorn.Config(self.app, host=self.host, port=self.port, log_level="warning"))
        self.thread = threading.Thread(target=self.server.run, name="uvicorn-test", daemon=True)

    def __enter__(self) -> "LiveServer":
        self.thread.start()
        deadline = time.monotonic() + 30
        while True:
            try:
                if httpx.get(f"{self.base_url}/api/health", headers=self.auth, timeout=1.0).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the test server did not come up")
            time.sleep(0.05)
        return self

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)
        if self.ctx.physics is not None:
            self.ctx.physics.close()
        self.ctx.session.close()

    @property
    def dashboard(self):
        return self.ctx.dashboard

    @property
    def session(self):
        return self.ctx.session


@pytest.fixture(scope="module")
def live_server(tmp_path_factory):
    with LiveServer(tmp_path_factory.mktemp("gaitdeck-data")) as srv:
        yield srv


@pytest.fixture(scope="module")
def robot_server(tmp_path_factory):
    """The real app (uvicorn on a free port) with the built-in simulated robot attached."""
    yield from served_with_robot(tmp_path_factory.mktemp("gaitdeck-robot"), "builtin", None, "built-in simulated robot")


def served_with_robot(data_dir, robot: str, token_file: str | None, says: str):
    """The live server with its robot attached (``attach_robot``'s line must start with ``says``)."""
    from gaitdeck.server.main import attach_robot

    srv = LiveServer(data_dir)
    line = attach_robot(srv.ctx, robot, token_file)
    try:
        assert line.startswith(says), line
        with srv:
            yield srv
    finally:
        srv.ctx.robot.close()
        srv.ctx.session.close()


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="session")
def browser():
    path = chromium_path()
    if path is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("chromium is not installed, and CI=true forbids skipping the browser tests")
        pytest.skip("chromium is not installed (apt install chromium); the browser tests need it")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_FLAGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def app_ctx(tmp_path):
    """The real app without the dashboard, with its context (the API tests)."""
    from gaitdeck.server.main import build

    app, ctx = build("127.0.0.1", None, str(tmp_path / "data"), dashboard=False)
    yield app, ctx
    ctx.session.close()


@pytest.fixture
def client(app_ctx):
    """A TestClient of ``app_ctx`` that reaches the app as a script does (served Host, token)."""
    with served_client(*app_ctx) as c:
        yield c
