"""Walking from the page survives a busy machine: the shorter version of ``gaitdeck bench
--load`` (4 CPU hogs, each its own session, the real ``gaitdeck serve`` with its built-in robot,
real Chromium rendering the dashboard; a walk started from the page, a second page opened
halfway; Ctrl-C at the end).

What must hold whatever else the machine runs: the robot walks in every poll, no watchdog trip,
Ctrl-C exits 0 without a traceback with the robot standing. The sim lag is printed, not
asserted: the simulation gives up time whenever the machine cannot give the robot's process
the ~17 % of a core it needs, which depends on the neighbours (on a shared 2-core machine at
load 21 before the hogs it gave up 8.5 s of a 20 s walk, with no watchdog trip); the benchmark
reports it.
"""

from __future__ import annotations


def test_a_walk_started_from_the_page_goes_on_under_four_cpu_hogs(browser):
    from gaitdeck.server.bench.load import format_load_benchmark, run_load_benchmark

    r = run_load_benchmark(seconds=20.0, hogs=4, browser=browser)
    print(format_load_benchmark(r))
    assert r["watchdog_trips"] == 0, format_load_benchmark(r)
    assert r["polls"] >= 3 and r["walking_polls"] == r["polls"], format_load_benchmark(r)
    assert r["sigint"]["exit_code"] == 0 and not r["sigint"]["traceback"], format_load_benchmark(r)
    assert "standing" in (r["sigint"]["robot_closed"] or ""), format_load_benchmark(r)
