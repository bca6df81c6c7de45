"""The dashboard's physics worker (server/physics_service.py): a real spawned worker process
following a real session; latest change wins, a rollout under way is cancelled, a dead worker
is replaced."""

from __future__ import annotations

import os
import signal
import time

import pytest

from gaitdeck.gait.presets import get_preset
from gaitdeck.server.physics_service import PhysicsService
from gaitdeck.server.session import TuningSession


@pytest.fixture(scope="module")
def service(profile):
    svc = PhysicsService(profile, walk_s=3.0)
    yield svc
    svc.close()


@pytest.fixture
def session(profile, service):
    s = TuningSession(profile)
    service.follow_session(s)
    yield s
    s.close()


def test_every_analysed_set_is_walked_in_two_stages(service, session):
    version = session.state().version
    first = service.wait_for(version, ("stage2", "done"))
    assert first.version == version and first.report["result"]["simulated_s"] > 3.0
    done = service.wait_for(version)
    assert done.status == "done" and done.report["verdict"]["value"] in ("walks_robustly", "marginal", "falls")
    assert done.report["robustness"]["total"] == 11 and done.report["gate"]["policy"] == "physics"
    assert set(done.latency_ms) == {"stage1", "stage2"} and done.latency_ms["stage1"] <= done.latency_ms["stage2"]
    assert done.report["analytic"]["ok"] == session.state().result.summary.ok


def test_the_latest_change_wins(service, session):
    seen = []
    unsubscribe = service.subscribe(lambda st: seen.append((st.version, st.status)))
    try:
        versions = [session.set_params(get_preset(name)) for name in
                    ("march_in_place", "turn_left", "side_step_left", "march_in_place", "forward_walk")]
        session.wait_for(versions[-1])
        done = service.wait_for(versions[-1])
    finally:
        unsubscribe()
    assert done.version == versions[-1]
    assert done.report["result"]["planned_distance_m"] > 0.1  # forward_walk's, not a march's
    # once the newest version is announced no older one is reported
    newest = [i for i, (v, _) in enumerate(seen) if v == versions[-1]][0]
    assert all(v == versions[-1] for v, _ in seen[newest:])
    # a page is told the reports, not the queue: stage 1's and stage 2's of the newest version
    assert [s for v, s in seen if v == versions[-1]] == ["stage2", "done"]


def test_a_change_cancels_the_rollout_under_way(profile):
    svc = PhysicsService(profile, walk_s=60.0, settle_s=0.0)  # a minute of walking: seconds of CPU
    try:
        svc.follow(1, get_preset("forward_walk").model_dump(mode="json"))
        svc.wait_for(1, ("stage1",), timeout=30)
        time.sleep(0.3)  # into the rollout
        t0 = time.monotonic()
        svc.follow(2, get_preset("march_in_place").model_dump(mode="json"))
        st = svc.wait_for(2, ("stage2", "done"), timeout=60)
        assert st.version == 2 and st.status in ("stage2", "done")
        # the minute-long rollout of version 1 stopped at a chunk: version 2's walk came first
        assert time.monotonic() - t0 < 30
    finally:
        svc.close()


def test_a_killed_worker_is_replaced(profile):
    svc = PhysicsService(profile, walk_s=2.0, settle_s=0.0)
    try:
        svc.follow(1, get_preset("march_in_place").model_dump(mode="json"))
        svc.wait_for(1)
        pid = next(iter(svc._pool._processes))
        os.kill(pid, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while not getattr(svc._pool, "_broken", False) and time.monotonic() < deadline:
            time.sleep(0.05)
        svc.follow(2, get_preset("turn_left").model_dump(mode="json"))
        st = svc.wait_for(2, timeout=60)
        assert st.status == "done" and st.version == 2
        assert pid not in svc._pool._processes
    finally:
        svc.close()


def test_the_worker_yields_the_cpu(service):
    pids = list(service._pool._processes)
    assert pids and all(os.sched_getscheduler(p) == os.SCHED_IDLE for p in pids)  # Linux: only idle CPU


def test_the_worker_pauses_while_the_dashboard_is_busy(profile):
    svc = PhysicsService(profile, walk_s=2.0, settle_s=0.0)
    try:
        svc.follow(1, get_preset("march_in_place").model_dump(mode="json"))
        svc.wait_for(1)  # warm
        t0 = time.monotonic()
        svc.ui_busy(1.5)
        svc.follow(2, get_preset("turn_left").model_dump(mode="json"))
        st = svc.wait_for(2, ("stage2", "done"), timeout=30)
        assert st.version == 2 and time.monotonic() - t0 >= 1.4  # it waited for the dashboard
        assert st.latency_ms["stage1"] >= 1400
    finally:
        svc.close()


def test_the_worker_exits_when_the_server_is_killed(tmp_path):
    """kill -9 of the process that owns the service: its worker goes too (it would block on the
    pool's queue for ever)."""
    import subprocess
    import sys

    code = ("import sys, time\n"
            "from gaitdeck.kinematics.profile import default_profile\n"
            "from gaitdeck.server.physics_service import PhysicsService\n"
            "if __name__ == '__main__':\n"
            "    svc = PhysicsService(default_profile())\n"
            "    svc.follow(1, __import__('gaitdeck.gait.presets', fromlist=['x']).get_preset('march_in_place')"
            ".model_dump(mode='json'))\n"
            "    svc.wait_for(1, ('stage2', 'done'), timeout=60)\n"
            "    print(*svc._pool._processes, flush=True)\n"
            "    time.sleep(600)\n")
    script = tmp_path / "owner.py"
    script.write_text(code)
    owner = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        workers = [int(p) for p in owner.stdout.readline().split()]
        assert workers
        owner.kill()
        owner.wait(timeout=10)
        deadline = time.monotonic() + 10
        alive = workers
        while alive and time.monotonic() < deadline:
            alive = [p for p in alive if _running(p)]
            time.sleep(0.1)
        assert not alive, f"workers {alive} outlived their server"
    finally:
        owner.kill()


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
