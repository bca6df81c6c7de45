"""Regenerate the README's pictures: ``docs/screenshot.png`` (the dashboard) and
``docs/robot-panel.png`` (the robot panel, the simulated robot walking).

    python3 docs/screenshots.py [--out DIR] [--width W --height H]

Starts the real server (``gaitdeck serve``) on a free port with a temporary data dir, opens
Debian's headless Chromium through the pip playwright package (it never downloads a
browser) at 1400 x 860, and for each picture waits until the page has drawn what it shows:
the scene in the page's store and on screen (the robot's red and blue legs in the pixels,
not a blank WebGL canvas) and the panels' text.

1. ``screenshot.png``: the forward walk paused at t = 0.97 s, the sliders on the left, the
   robot over its footprints, the feet x / y / z plots on the right. No robot is connected
   yet (``--robot none``), so the view is the gait alone.
2. ``robot-panel.png``: the built-in simulated MuJoCo robot connected (``POST
   /api/robot/connect``, what the panel's Connect does with an empty URL), then in the
   left "Robot" tab "Push this set to the robot" and "Start"; once the robot walks the
   pushed set, the right "Robot" tab (commanded vs measured knee angle, currents) and the
   measured legs drawn on the predicted robot.

Exit status 0 when both pictures were written, 1 when a wait ran out (it says which).
"""

from __future__ import annotations

import argparse
import io
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from gaitdeck.server.bench import browser as br

DOCS = Path(__file__).resolve().parent
VIEWPORT = (1400, 860)
PAUSE_AT_S = 0.97  # a moment of the cycle with the right foot swinging forward
LEGS_NODE = "/gaitdeck/robot_measured/legs"
WALK_S = 4.0  # how long the pushed set walks before the robot panel's picture
ATTEMPTS = 3


class Timeout(Exception):
    pass


def wait(cond, timeout_s: float, what: str, every_s: float = 0.2):
    deadline = time.monotonic() + timeout_s
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise Timeout(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(every_s)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


TOKEN = secrets.token_urlsafe(32)  # the dashboard's token (gaitdeck serve --token)
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def start_server(data_dir: str, log_path: Path, log) -> tuple[subprocess.Popen, str]:
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "gaitdeck.server.cli", "serve", "--port", str(port),
                             "--data-dir", data_dir, "--robot", "none", "--token", TOKEN],
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    base = f"http://127.0.0.1:{port}"

    def up():
        if proc.poll() is not None:
            raise Timeout(f"gaitdeck serve exited with {proc.returncode}:\n{log_path.read_text()}")
        try:
            return httpx.get(f"{base}/api/health", headers=AUTH, timeout=1.0).status_code == 200
        except httpx.HTTPError:
            return False

    try:
        wait(up, 60, "gaitdeck serve to answer /api/health")
    except BaseException:
        stop_server(proc)
        raise
    return proc, base


def stop_server(proc: subprocess.Popen) -> None:
    """SIGINT, as Ctrl-C: the server stands the simulated robot, then exits."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def robot(base: str) -> dict:
    return httpx.get(f"{base}/api/robot", headers=AUTH, timeout=10).json()


def view_pixels(png: bytes) -> np.ndarray:
    """The 3D view's part of a screenshot (between the left panel, 380 px, and the right, 430 px)."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return img[:, 400:img.shape[1] - 450]


def leg_pixels(png: bytes) -> tuple[float, int, int]:
    """(contrast, red pixels, blue pixels) of the 3D view: the right leg and its footprints
    are red, the left blue; a blank or unrendered canvas has neither."""
    img = view_pixels(png)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return float(img.std()), int(np.sum((r - g > 60) & (r - b > 60))), int(np.sum((b - r > 60) & (b - g > 30)))


def settle(page, frames: int = 10) -> None:
    """Let the page render a few frames (software WebGL is slow on a small VM)."""
    page.evaluate("(n) => new Promise(done => { const f = k => k ? requestAnimationFrame(() => f(k - 1)) : done(); "
                  "f(n); })", frames)


def drawn_screenshot(page, path: Path, timeout_s: float = 30.0) -> tuple[float, int, int]:
    """A screenshot once the robot is on screen (the legs' colours in the pixels)."""
    shot = {}

    def ok():
        settle(page)
        png = page.screenshot()
        stats = leg_pixels(png)
        shot["png"], shot["stats"] = png, stats
        return stats[0] > 20 and stats[1] > 1500 and stats[2] > 1500

    try:
        wait(ok, timeout_s, f"the robot drawn on screen for {path.name}", every_s=0.5)
    except Timeout as e:
        raise Timeout(f"{e} (last: contrast {shot['stats'][0]:.0f}, red {shot['stats'][1]} px, "
                      f"blue {shot['stats'][2]} px)") from None
    path.write_bytes(shot["png"])
    return shot["stats"]


def panel_wait(page, selector: str, what: str, timeout_s: float = 30.0) -> None:
    """Wait for ``selector`` in the page; on time-out say what the robot panel showed."""
    try:
        page.wait_for_selector(selector, timeout=timeout_s * 1000)
    except Exception:  # playwright's TimeoutError
        shown = page.evaluate("() => [...document.querySelectorAll('.gd-robot-status, .gd-robot-verdict, "
                              ".gd-robot-message')].map(e => e.innerText).join(' | ')")
        raise Timeout(f"timed out after {timeout_s:g} s waiting for {what}; the robot panel shows: {shown!r}") from None


def tab(page, sibling: str, name: str):
    """The tab ``name`` of the tab group that also holds ``sibling`` (both panels have a "Robot" tab)."""
    group = page.get_by_role("tablist").filter(has=page.get_by_role("tab", name=sibling, exact=True))
    return group.get_by_role("tab", name=name, exact=True)


def click(page, name: str) -> None:
    br.pause(0.2)
    page.get_by_role("button", name=name, exact=True).click()


def dashboard_picture(page, out: Path) -> None:
    tab(page, "Gait", "View").click()
    play = page.locator(f"[id='{page.locator('label').filter(has_text='play').first.get_attribute('for')}']")
    if play.is_checked():  # pause first: a scrub while playing races the animation's own time updates
        play.click()
        wait(lambda: not play.is_checked(), 10, "the animation paused")
        br.pause(0.3)
    scrub = br.Slider(page, "time [s]")
    scrub.type_number(PAUSE_AT_S)
    scrub.wait_value(PAUSE_AT_S, tol=1e-6)
    time.sleep(0.5)
    if abs(scrub.value() - PAUSE_AT_S) > 1e-6:
        raise Timeout(f"the animation did not pause at t = {PAUSE_AT_S} s (the time slider shows {scrub.value()})")
    tab(page, "View", "Gait").click()
    tab(page, "Status", "Plots").click()
    page.locator(".u-title").filter(has_text="feet z [m]").first.wait_for(timeout=10000)
    # the physics verdict under the analytic one (the worker walks the set after the first draw)
    page.wait_for_function("() => { const e = document.querySelector('.gd-physics');"
                           " return !!e && ['walks_robustly', 'marginal', 'falls'].includes(e.dataset.physics); }",
                           timeout=60000)
    page.mouse.move(VIEWPORT[0] // 2, VIEWPORT[1] - 5)  # no hover tooltip over the panels
    stats = drawn_screenshot(page, out)
    print(f"wrote {out} (contrast {stats[0]:.0f}, red {stats[1]} px, blue {stats[2]} px)")


class Fell(Exception):
    pass


def walking(base: str, what: str) -> dict:
    """The bridge's status, which must be walking (Fell if the simulated robot is down or stood)."""
    st = robot(base)["bridge"]
    if st["state"] != "walking":
        raise Fell(f"{what}: the robot is {st['state']} ({st.get('reason') or 'no reason'})")
    return st


def dark_pixels(png: bytes) -> int:
    """Near-black pixels of the 3D view: the measured legs are drawn in (20, 20, 20)."""
    return int(np.sum(view_pixels(png).max(axis=2) < 60))


def robot_walk_and_shoot(page, base: str, out: Path, previous: str | None) -> str:
    click(page, "Push this set to the robot")
    page.wait_for_function("(old) => { const e = document.querySelector("
                           "'.gd-robot-verdict[data-verdict=accepted] code'); return e && e.innerText !== old; }",
                           arg=previous or "", timeout=30000)
    version = page.locator(".gd-robot-verdict code").inner_text()
    click(page, "Start")
    wait(lambda: robot(base)["bridge"]["state"] in ("walking", "fallen", "fault"), 30, "the robot walking")
    walking(base, "after start")

    def applied():
        return walking(base, f"waiting for {version} to apply").get("applied_version") == version

    wait(applied, 60, f"{version} applied (ramped in)")  # acknowledged when its blend ends
    t_end = time.monotonic() + WALK_S
    while time.monotonic() < t_end:  # a few steps of the pushed set in the plots
        walking(base, "walking the pushed set")
        time.sleep(0.5)
    page.wait_for_function(f"() => !!window.__viserSceneTree.getState()[{LEGS_NODE!r}]", timeout=10000)
    panel_wait(page, f".gd-robot-status[data-state=walking] code:text-is('{version}')",
               f"walking {version} in the robot panel", 10)
    tab(page, "Status", "Robot").click()
    page.locator(".u-title").filter(has_text="commanded vs measured").first.wait_for(timeout=10000)
    page.mouse.move(VIEWPORT[0] // 2, VIEWPORT[1] - 5)
    stats = drawn_screenshot(page, out)
    walking(base, "while the picture was taken")  # the picture shows a walking robot
    dark = dark_pixels(out.read_bytes())
    if dark < 150:
        raise Timeout(f"the measured legs are not on screen in {out.name} ({dark} dark pixels in the 3D view)")
    print(f"wrote {out} (contrast {stats[0]:.0f}, red {stats[1]} px, blue {stats[2]} px, measured legs {dark} px; "
          f"robot walking {version})")
    return version


def robot_picture(page, base: str, out: Path) -> None:
    """Connect the built-in robot, push, start; shoot once it walks the pushed set. The
    simulated robot can fall when the machine stalls its loop (software WebGL and the
    physics share the cores): then reset and try again, a few times."""
    r = httpx.post(f"{base}/api/robot/connect", headers=AUTH, timeout=60)  # no body: the built-in simulated robot
    if r.status_code != 200:
        raise Timeout(f"POST /api/robot/connect: {r.status_code} {r.text}")
    tab(page, "Gait", "Robot").click()
    panel_wait(page, ".gd-robot-status[data-connected=true][data-state=standing]", "the robot connected, standing")
    version = None
    for attempt in range(1, ATTEMPTS + 1):
        try:
            version = robot_walk_and_shoot(page, base, out, version)
            break
        except Fell as e:
            print(f"attempt {attempt} of {ATTEMPTS}: {e}", file=sys.stderr)
            if attempt == ATTEMPTS:
                raise Timeout(f"the simulated robot did not stay up in {ATTEMPTS} attempts") from None
            tab(page, "Status", "Status").click()
            click(page, "Reset (after e-stop, fault or fall)")
            wait(lambda: robot(base)["bridge"]["state"] == "standing", 30, "standing after the reset")
    click(page, "Stop (finish the cycle, stand)")


def shoot(base: str, out: Path) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = br.launch(p)
        try:
            page = br.open_dashboard(browser, f"{base}/?token={TOKEN}", viewport=VIEWPORT)
            time.sleep(1.0)
            br.dismiss_notifications(page)  # "Software WebGL rendering detected" on a GPU-less VM
            dashboard_picture(page, out / "screenshot.png")
            robot_picture(page, base, out / "robot-panel.png")
        finally:
            browser.close()


def main(argv=None) -> int:
    global VIEWPORT
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=DOCS, help="where to write the PNGs (default: docs/)")
    ap.add_argument("--width", type=int, default=VIEWPORT[0])
    ap.add_argument("--height", type=int, default=VIEWPORT[1])
    args = ap.parse_args(argv)
    VIEWPORT = (args.width, args.height)
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gaitdeck-screenshots-") as tmp:
        log_path = Path(tmp) / "serve.log"
        with open(log_path, "w") as log:
            proc = None
            try:
                proc, base = start_server(str(Path(tmp) / "data"), log_path, log)
                shoot(base, args.out)
            except Timeout as e:
                print(f"screenshots: {e}", file=sys.stderr)
                return 1
            finally:
                if proc is not None:
                    stop_server(proc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
