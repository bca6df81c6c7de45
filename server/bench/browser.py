"""Driving the dashboard in a real headless Chromium (the browser tests and the benchmark).

Uses the pip ``playwright`` package with the system's Chromium (``chromium`` on PATH);
it never downloads a browser. viser exposes its scene store on ``window.__viserSceneTree``
(for its own end-to-end tests); each GUI input has ``<label for=UUID>`` and the control
``id=UUID``, and a slider's handle is ``[id=UUID] [role=slider]`` with ``aria-valuenow``.
"""

from __future__ import annotations

import re
import shutil
import time

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]

#: The page got the scene over the websocket: the robot and the footprints are in the store.
JS_READY = """() => {
  const t = window.__viserSceneTree;
  if (!t) return false;
  const s = t.getState();
  return !!(s['/gaitdeck/robot/body'] && s['/gaitdeck/footprints/outline_right'] && s['/gaitdeck/paths/feet_right']);
}"""

#: A checksum of a scene node's props arrays (points / vertices / positions), to see it change.
JS_SIGNATURE = """(name) => {
  const n = window.__viserSceneTree.getState()[name];
  if (!n) return null;
  const p = n.message.props;
  const arr = p.points || p.vertices || p.batched_positions;
  if (!arr) return JSON.stringify(p).length + ':' + JSON.stringify(p).slice(0, 200);
  let h = 0;
  for (let i = 0; i < arr.length; i++) h = (h * 31 + Math.round(arr[i] * 1e6)) | 0;
  return arr.length + ':' + h;
}"""

#: Latency probe: the time of each keydown, and the time the watched node's new props were
#: painted (two animation frames after the store changed: the first frame renders them).
JS_PROBE = """(name) => {
  const now = () => performance.timeOrigin + performance.now();
  const st = { name, input: null, drawn: [], last: null };
  window.__gdProbe = st;
  document.addEventListener('keydown', () => { st.input = now(); }, true);
  const tree = window.__viserSceneTree;
  const cur = () => { const n = tree.getState()[name]; return n ? n.message.props : null; };
  st.last = cur();
  tree.subscribe(() => {
    const p = cur();
    if (p === st.last) return;
    st.last = p;
    const changed = now();
    requestAnimationFrame(() => requestAnimationFrame(() => st.drawn.push([changed, now()])));
  });
  return true;
}"""


def chromium_executable() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def launch(playwright, executable: str | None = None):
    """Headless Chromium with the flags that work on a GPU-less VM."""
    path = executable or chromium_executable()
    if path is None:
        raise RuntimeError("chromium is not installed (apt install chromium); gaitdeck never downloads a browser")
    return playwright.chromium.launch(executable_path=path, args=CHROMIUM_FLAGS)


def open_dashboard(browser, url: str, viewport: tuple[int, int] = (1280, 720), timeout_s: float = 60.0):
    """A new page on the dashboard, once its websocket delivered the scene."""
    page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    page.goto(url)
    page.wait_for_function(JS_READY, timeout=timeout_s * 1000)
    return page


def dismiss_notifications(page) -> None:
    """Close viser's toasts (e.g. "Software WebGL rendering detected" on a GPU-less VM)."""
    for button in page.locator(".mantine-Notification-closeButton, .mantine-Notifications-root button").all():
        try:
            button.click(timeout=1000)
        except Exception:
            pass


def signature(page, node: str) -> str | None:
    return page.evaluate(JS_SIGNATURE, node)


def wait_signature_change(page, node: str, old: str | None, timeout_s: float = 10.0) -> str:
    page.wait_for_function(f"(old) => ({JS_SIGNATURE})({node!r}) !== old", arg=old, timeout=timeout_s * 1000)
    return signature(page, node)


class Slider:
    """A viser slider found by its label text, with its number box."""

    def __init__(self, page, label: str, timeout_s: float = 10.0):
        self.page = page
        self.label = label
        loc = page.locator("label").filter(has_text=re.compile(rf"^\s*{re.escape(label)}\s*$"))
        loc.first.wait_for(timeout=timeout_s * 1000)
        if loc.count() != 1:
            raise LookupError(f"{loc.count()} labels read {label!r}")
        self.uuid = loc.first.get_attribute("for")
        self.root = page.locator(f"[id='{self.uuid}']")
        self.thumb = page.locator(f"[id='{self.uuid}'] [role=slider]")
        self.number = self.root.locator("xpath=..").locator("input:not([type=hidden])")

    def value(self) -> float:
        return float(self.thumb.get_attribute("aria-valuenow"))

    def number_text(self) -> str:
        return self.number.input_value()

    def type_number(self, value) -> None:
        """Type a value into the number box (one input event), as a user would."""
        self.number.fill(str(value))

    def press(self, key: str = "ArrowRight") -> None:
        """A key on the slider's handle (ArrowRight / ArrowLeft move it one step)."""
        self.thumb.focus()
        self.thumb.press(key)

    def wait_value(self, value: float, tol: float = 1e-9, timeout_s: float = 10.0) -> None:
        self.page.wait_for_function(
            "([sel, v, tol]) => { const e = document.querySelector(sel);"
            " return e && Math.abs(parseFloat(e.getAttribute('aria-valuenow')) - v) <= tol; }",
            arg=[f"[id='{self.uuid}'] [role=slider]", float(value), float(tol)], timeout=timeout_s * 1000)


def pause(seconds: float = 0.12) -> None:
    """viser's browser throttles GUI messages to one per 50 ms per input: pause between inputs."""
    time.sleep(seconds)
