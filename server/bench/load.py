"""``gaitdeck bench --load``: a walk started from the page survives a busy machine.

What runs (a report, not a test; the suite has a shorter version, tests/server/test_load.py):

- ``hogs`` CPU hogs (``while True: pass`` in Python), each in a session of its own so each
  competes as an independent job would (Linux's autogroup shares CPU between sessions first);
  each ends by itself after the run's length plus a margin, and all are killed at the end;
- the real ``gaitdeck serve`` (a subprocess: dashboard, link process, built-in MuJoCo robot);
- a real headless Chromium rendering the dashboard (the animation plays); the walk is started
  from the page (Robot tab, "Push this set to the robot", "Start"), and halfway a second page
  is opened (it once stopped a walking robot);
- ``GET /api/robot`` once a second: the robot must walk throughout; the loop statistics
  (missed ticks, sim lag), the link's heartbeat statistics, the events (watchdog trips);
- at the end SIGINT to ``gaitdeck serve``: it must exit 0, without a traceback, the built-in
  robot standing.
"""

from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time

HOG = "import time\nt = time.monotonic() + {s}\nwhile time.monotonic() < t: pass"


def start_hogs(n: int, seconds: float) -> list[subprocess.Popen]:
    """``n`` busy processes, each ending by itself after ``seconds`` [s]."""
    return [subprocess.Popen([sys.executable, "-c", HOG.format(s=float(seconds))], start_new_session=True,
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for _ in range(n)]


def stop_hogs(hogs: list[subprocess.Popen]) -> None:
    for h in hogs:
        if h.poll() is None:
            h.kill()
    for h in hogs:
        h.wait(5)


class Serve:
    """``gaitdeck serve`` on a free port with its output collected."""

    def __init__(self, data_dir: str, port: int):
        import threading

        self.port = port
        self.base = f"http://127.0.0.1:{port}"
        self.token_file = os.path.join(data_dir, "dashboard-token")  # serve creates it (0600) with a fresh token
        self.proc = subprocess.Popen([sys.executable, "-m", "gaitdeck.server.cli", "serve", "--port", str(port),
                                      "--data-dir", data_dir, "--token-file", self.token_file],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(ln.rstrip("\n") for ln in self.proc.stdout),
                                        daemon=True)
        self._reader.start()

    @property
    def headers(self) -> dict:
        with open(self.token_file, encoding="utf-8") as f:
            return {"Authorization": f"Bearer {f.read().strip()}"}

    @property
    def page_url(self) -> str:
        """The URL a user opens: the token becomes the page's cookie."""
        return self.base + "/?token=" + self.headers["Authorization"].split(" ", 1)[1]

    def wait_up(self, timeout_s: float) -> None:
        import httpx

        deadline = time.monotonic() + timeout_s
        while True:
            try:
                r = httpx.get(f"{self.base}/api/robot", timeout=2, headers=self.headers)
                if r.status_code == 200 and r.json().get("connected"):
                    return
            except (httpx.HTTPError, OSError):  # OSError: the token file is not written yet
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("gaitdeck serve did not come up with its robot:\n" + "\n".join(self.lines[-20:]))
            time.sleep(0.2)

    def robot(self) -> dict:
        import httpx

        return httpx.get(f"{self.base}/api/robot", timeout=10, headers=self.headers).json()

    def interrupt(self, timeout_s: float = 40.0) -> int:
        self.proc.send_signal(signal.SIGINT)
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(5)
        self._reader.join(5)
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_walk_from_page(page, timeout_s: float = 60.0) -> None:
    """The Robot tab, "Push this set to the robot" (wait for the accepted verdict), "Start";
    every step within ``timeout_s`` (the clicks too: under the suite's hogs plus this run's, a
    starved page took over playwright's default 30 s to settle after a tab click)."""
    from . import browser as br

    ms = timeout_s * 1000
    group = page.get_by_role("tablist").filter(has=page.get_by_role("tab", name="Gait", exact=True))
    group.get_by_role("tab", name="Robot", exact=True).click(timeout=ms)
    page.wait_for_selector(".gd-robot-status[data-connected=true]", timeout=ms)
    br.pause()
    page.get_by_role("button", name="Push this set to the robot", exact=True).click(timeout=ms)
    page.wait_for_selector(".gd-robot-verdict[data-verdict=accepted]", timeout=ms)
    br.pause()
    page.get_by_role("button", name="Start", exact=True).click(timeout=ms)


def run_load_benchmark(seconds: float = 60.0, hogs: int = 4, progress=None, browser=None) -> dict:
    """The run; ``browser``: a playwright Chromium already launched (the tests'), else its own."""
    import contextlib

    from playwright.sync_api import sync_playwright

    from . import browser as br

    say = progress or (lambda msg: None)
    load_before = os.getloadavg()
    tmp = tempfile.mkdtemp(prefix="gaitdeck-load-")
    serve = Serve(tmp, free_port())
    hog_procs: list[subprocess.Popen] = []
    polls: list[dict] = []
    events: dict[str, dict] = {}
    report: dict = {"seconds": seconds, "hogs": hogs, "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                    "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}, "
                               f"Python {platform.python_version()}"}
    try:
        say("starting gaitdeck serve (dashboard, link process, built-in robot)")
        serve.wait_up(180)
        say(f"starting {hogs} CPU hogs, then Chromium on the dashboard")
        hog_procs = start_hogs(hogs, seconds + 240)
        with contextlib.ExitStack() as own:
            if browser is None:
                browser = br.launch(own.enter_context(sync_playwright()))
                own.callback(browser.close)
            page = br.open_dashboard(browser, serve.page_url, timeout_s=120)
            t_click = time.monotonic()
            start_walk_from_page(page, timeout_s=120)
            while serve.robot()["bridge"].get("state") != "walking":
                if time.monotonic() - t_click > 120:
                    raise RuntimeError("the robot did not start walking within 120 s of the click")
                time.sleep(0.2)
            first = serve.robot()
            say(f"walking; measuring for {seconds:g} s (a second page opens halfway)")
            t0 = time.monotonic()
            second, t_open = None, None
            while (t := time.monotonic() - t0) < seconds:
                if second is None and t >= seconds / 2:  # opened without waiting: the polls go on meanwhile
                    t_open = time.monotonic()
                    second = browser.new_page(viewport={"width": 1280, "height": 720})
                    second.goto(serve.page_url, wait_until="commit")
                if t_open is not None and "second_page_ready_s" not in report and second.evaluate(br.JS_READY):
                    report["second_page_ready_s"] = time.monotonic() - t_open
                doc = serve.robot()
                for e in doc.get("events", []):
                    events.setdefault(json.dumps(e, sort_keys=True), e)
                polls.append({"t": t, "state": (doc.get("bridge") or {}).get("state"), "loop": doc.get("loop") or {},
                              "link": doc.get("link") or {}, "connected": doc.get("connected")})
                time.sleep(1.0)
            last = serve.robot()
            if second is not None:
                second.close()
            page.close()
        report["load_during"] = os.getloadavg()
    finally:
        stop_hogs(hog_procs)
        say("Ctrl-C (SIGINT) to gaitdeck serve")
        rc = serve.interrupt() if serve.proc.poll() is None else serve.proc.returncode
        serve.kill()
    out = "\n".join(serve.lines)
    loop0, loop1 = first.get("loop") or {}, last.get("loop") or {}
    link = last.get("link") or {}
    lags = [p["loop"].get("sim_lag_s") for p in polls if isinstance(p["loop"].get("sim_lag_s"), (int, float))]
    kinds = [e.get("event") for e in events.values()]
    report.update({
        "load_before": load_before,
        "walking_polls": sum(p["state"] == "walking" for p in polls), "polls": len(polls),
        "states": sorted({str(p["state"]) for p in polls}),
        "state_at_end": (last.get("bridge") or {}).get("state"),
        "ticks": loop1.get("ticks", 0) - loop0.get("ticks", 0),
        "missed_ticks": loop1.get("missed_ticks", 0) - loop0.get("missed_ticks", 0),
        "sim_lag_s": {"start": loop0.get("sim_lag_s"), "max": max(lags) if lags else None, "end": loop1.get("sim_lag_s"),
                      "given_up_during_walk": (loop1.get("missed_ticks", 0) - loop0.get("missed_ticks", 0))
                      / float((last.get("bridge") or {}).get("rate_hz") or 100.0)},
        "late_p99_ms": loop1.get("late_p99_ms"),
        "heartbeat_rtt_ms": {"p50": link.get("rtt_p50_ms"), "p99": link.get("rtt_p99_ms"), "max": link.get("rtt_max_ms")},
        "heartbeats": {"sent": link.get("heartbeats_sent"), "answered": link.get("heartbeats_answered"),
                       "max_gap_ms": link.get("max_heartbeat_gap_ms"), "dashboard_max_gap_ms": link.get("max_client_gap_ms")},
        "watchdog_trips": kinds.count("watchdog"),
        "events": [k for k in kinds if k not in ("applying", "applied", "staged", "walking")],
        "sigint": {"exit_code": rc, "traceback": "Traceback" in out or "KeyboardInterrupt" in out,
                   "robot_closed": next((ln for ln in serve.lines if "built-in robot closed" in ln), None)},
    })
    report["ok"] = (report["watchdog_trips"] == 0 and report["walking_polls"] == report["polls"] and rc == 0
                    and not report["sigint"]["traceback"])
    return report


def _f(x, spec: str = ".1f") -> str:
    return "-" if not isinstance(x, (int, float)) else format(x, spec)


def format_load_benchmark(r: dict) -> str:
    lag, rtt, hb = r["sim_lag_s"], r["heartbeat_rtt_ms"], r["heartbeats"]
    lines = [
        f"Walking under load: {r['hogs']} CPU hogs on {r['cpus']} CPUs + Chromium rendering the dashboard, "
        f"{r['seconds']:g} s walk started from the page, {r['date']}, {r['machine']}",
        f"  load average (1/5/15 min) before {' '.join(_f(x, '.2f') for x in r['load_before'])}, "
        f"during {' '.join(_f(x, '.2f') for x in r.get('load_during', ()))}",
        f"  walking in {r['walking_polls']} of {r['polls']} polls (states seen: {', '.join(r['states'])}); "
        f"watchdog trips {r['watchdog_trips']}; other events: {', '.join(r['events']) or 'none'}",
        f"  ticks {r['ticks']}, missed (given up) {r['missed_ticks']} = {_f(lag['given_up_during_walk'], '.2f')} s of "
        f"simulated time; sim lag at the start of the walk {_f(lag['start'], '.2f')} s, max {_f(lag['max'], '.2f')} s, "
        f"end {_f(lag['end'], '.2f')} s; tick lateness p99 {_f(r['late_p99_ms'])} ms (last 1000 ticks)",
        f"  heartbeat round trip (link process <-> bridge): p50 {_f(rtt['p50'])} ms, p99 {_f(rtt['p99'])} ms, "
        f"max {_f(rtt['max'])} ms; {hb['answered']} of {hb['sent']} answered; largest gap between heartbeats "
        f"{_f(hb['max_gap_ms'], '.0f')} ms; dashboard silent at most {_f(hb['dashboard_max_gap_ms'], '.0f')} ms",
        f"  second page ready in {_f(r.get('second_page_ready_s'))} s",
        f"  Ctrl-C: exit {r['sigint']['exit_code']}, traceback {'YES' if r['sigint']['traceback'] else 'none'}; "
        f"{r['sigint']['robot_closed'] or 'no word from the built-in robot'}",
        f"  {'OK' if r['ok'] else 'FAILED'}",
    ]
    return "\n".join(lines)
