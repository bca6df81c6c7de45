"""Physics in the loop for the dashboard: every set the session analyses is also walked on
the bridge's MuJoCo robot (``hardware/physics_verdict.judge``), off the UI's interpreter.

One worker process (spawned, so no lock or thread of the server is inherited) that yields the
CPU to the dashboard: it runs under Linux's SCHED_IDLE policy where it can (only on a core
nobody else wants; ``nice`` 19 otherwise), and it waits before a job and pauses between
rollout chunks while the dashboard says it is busy (:meth:`PhysicsService.ui_busy`: an edit
arriving, a redraw under way), so a drag is drawn first and walked after. (SCHED_IDLE alone
is not enough on two vCPUs: the worker then runs on the core the page leaves idle, and that
cost the page 10-20 % at p95.) On a busy 2-core machine the page keeps the
CPU and the rollouts take what is left. Each analysed version is two jobs: stage 1 (the nominal walk,
~0.1 s of CPU for 10 s of walking) and stage 2 (the disturbance set, ~1 s), each reported
when it lands. The latest change wins: a new version bumps a generation counter in shared
memory that the rollouts check between chunks (``PhysicsRobot.rollout``'s ``cancelled``),
and jobs not yet started are cancelled; changes closer together than ``settle_s`` (a slider
being dragged) only submit the last one.

POST /api/simulate uses the same worker for a set from its body (never cancelled by the
session's changes; it waits its turn).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import threading
import time
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from typing import Callable

log = logging.getLogger(__name__)

#: changes closer together than this coalesce into the last one before a rollout starts [s]
SETTLE_S = 0.05
#: the worker's niceness where SCHED_IDLE is not available (higher: yields more readily)
WORKER_NICE = 19
#: how long an edit or a redraw keeps the worker paused between chunks [s]
UI_BUSY_S = 0.2
#: simulated time of one rollout chunk [s]: the worker notices a pause or a newer change
#: between chunks, so a chunk is what it may still run while the page draws (the eleven
#: variants of stage 2 at 0.25 s: 20-30 ms of CPU here; at the rollout's default 1 s: 70-120 ms)
CHUNK_S = 0.25

# --- the worker process --------------------------------------------------------------------
_W: dict = {}


def _exit_with(parent_pid: int, every_s: float = 0.5) -> None:
    """Exit this worker once its server is gone: a `kill -9` of ``gaitdeck serve`` leaves the
    pool's queue open in the worker itself, so nothing else would ever wake it."""
    while os.getppid() == parent_pid:
        time.sleep(every_s)
    os._exit(0)


def _init_worker(profile, generation, busy_until, nice: int) -> None:
    threading.Thread(target=_exit_with, args=(os.getppid(),), name="gaitdeck-physics-parent", daemon=True).start()
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):  # not Linux, or not allowed: a plain nice
        try:
            os.nice(nice)
        except OSError:  # not allowed either: the worker still runs, at the server's priority
            pass
    _W.update(profile=profile, generation=generation, busy_until=busy_until, robots={}, stage1={})


def _robot(threads: int):
    from ..hardware.physics_rollout import PhysicsRobot, RolloutSettings

    robots = _W["robots"]
    if threads not in robots:
        robots[threads] = PhysicsRobot(_W["profile"], RolloutSettings(chunk_s=CHUNK_S, threads=threads))
    return robots[threads]


def _cancelled_for(gen: int | None) -> Callable[[], bool]:
    """Between chunks: wait while the dashboard is busy, then say whether a newer change came
    (never, for ``gen`` None: a one-off request)."""
    generation, busy_until = _W["generation"], _W["busy_until"]

    def cancelled() -> bool:
        while time.monotonic() < busy_until.value and (gen is None or generation.value == gen):
            time.sleep(0.01)
        return gen is not None and generation.value != gen
    return cancelled


def warm_up() -> None:
    """Import the physics stack and build the robot's models (~1 s) before the first change."""
    _robot(1)
    _robot(2)


def run_job(gen: int | None, params_doc: dict, walk_s: float, stage: int, rate_hz: float) -> dict | None:
    """One job in the worker: stage 1 (the nominal walk) or stage 2 (the disturbance set, the
    verdict and the gate; it reuses this generation's stage 1). None if cancelled."""
    from ..gait.analysis import AnalysisOptions, analyze
    from ..gait.params import GaitParams
    from ..hardware.physics_rollout import Cancelled
    from ..hardware.physics_verdict import Judgement, SimulationOptions, robustness, simulate, verdict
    from ..hardware.push_gate import decide, findings_of

    cancelled = _cancelled_for(gen)
    if cancelled():  # wait out the page's drawing before any work (the analysis and the goals
        return None  # before the first chunk cannot pause), and drop a job already superseded
    try:
        t0 = time.perf_counter()
        params = GaitParams.model_validate(params_doc)
        options = SimulationOptions(walk_s=walk_s)
        key = (gen, walk_s, repr(params_doc))
        done = _W["stage1"].get(key)
        if done is None:
            plan = analyze(params, _W["profile"], AnalysisOptions(sample_rate_hz=rate_hz))
            result = simulate(_robot(1), params, plan, options, cancelled)
            _W["stage1"] = {key: (plan, result)}  # only the newest: the next stage 2 reads it
        else:
            plan, result = done
        if stage == 1:
            judgement = Judgement(plan, result, None, verdict(result), None)
        else:
            robust = robustness(_robot(2), params, plan, options, cancelled)
            judged = verdict(result, robust)
            judgement = Judgement(plan, result, robust, judged, decide(findings_of(plan), "physics", judged))
        doc = judgement.to_dict()
        doc["compute_ms"] = (time.perf_counter() - t0) * 1000
        return doc
    except Cancelled:
        return None


# --- the server side -----------------------------------------------------------------------
@dataclass(frozen=True)
class PhysicsState:
    """What the page and GET /api/physics show: the physics of one session version.

    status: "off" (no worker), "waiting" (a change is settling or queued), "stage1" (the
    nominal walk under way), "stage2" (walked or fell; the disturbance set under way), "done",
    "error". report: the newest judgement of this version (``Judgement.to_dict``), or None.
    latency_ms: from the change's analysis to each stage's report {"stage1", "stage2"}.
    """

    version: int
    status: str
    report: dict | None = None
    error: str | None = None
    latency_ms: dict | None = None

    def to_dict(self) -> dict:
        return {"version": self.version, "status": self.status, "report": self.report, "error": self.error,
                "latency_ms": self.latency_ms or {}}


class PhysicsService:
    """The worker and the newest :class:`PhysicsState`; thread-safe."""

    def __init__(self, profile, walk_s: float = 10.0, rate_hz: float = 100.0, nice: int = WORKER_NICE,
                 settle_s: float = SETTLE_S):
        self.profile, self.walk_s, self.rate_hz, self.settle_s = profile, float(walk_s), float(rate_hz), settle_s
        self._mp = mp.get_context("spawn")
        self._nice = nice
        self._generation = self._mp.Value("q", 0, lock=False)
        self._busy_until = self._mp.Value("d", 0.0, lock=False)  # time.monotonic() is system-wide
        self._pool = self._new_pool()
        self._cond = threading.Condition()
        self._gen = 0
        self._state = PhysicsState(0, "waiting")
        self._futures: list[Future] = []
        self._wanted: tuple[int, dict, float] | None = None  # (version, params doc, when) not yet submitted
        self._listeners: list[Callable[[PhysicsState], None]] = []
        self._closed = False
        self._dispatcher = threading.Thread(target=self._dispatch, name="gaitdeck-physics", daemon=True)
        self._dispatcher.start()
        self._pool.submit(warm_up)  # spawn, import and build the model now, not on the first change

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(1, mp_context=self._mp, initializer=_init_worker,
                                   initargs=(self.profile, self._generation, self._busy_until, self._nice))

    def _pool_for_job(self) -> ProcessPoolExecutor:
        """(under the condition) the worker pool, a new one if the last worker died (killed,
        out of memory): the next change gets a fresh worker rather than a dead dashboard stage."""
        if getattr(self._pool, "_broken", False):
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
        return self._pool

    # --- reading ---------------------------------------------------------------------------
    def state(self) -> PhysicsState:
        with self._cond:
            return self._state

    def subscribe(self, listener: Callable[[PhysicsState], None]) -> Callable[[], None]:
        """Call ``listener(state)`` on every change (from the worker's callback thread); returns
        the function that unsubscribes it."""
        with self._cond:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._cond:
                if listener in self._listeners:
                    self._listeners.remove(listener)
        return unsubscribe

    def wait_for(self, version: int, statuses=("done", "error"), timeout: float = 30.0) -> PhysicsState:
        """Block until the state of ``version`` (or a later one) has one of ``statuses``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not (self._state.version >= version and self._state.status in statuses) and \
                    not (self._state.version > version):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"physics of version {version} not {'/'.join(statuses)} within {timeout} s "
                                       f"(state: version {self._state.version}, {self._state.status})")
                self._cond.wait(left)
            return self._state

    def ui_busy(self, seconds: float = UI_BUSY_S) -> None:
        """The dashboard is busy (an edit came, a redraw runs): the worker pauses between
        chunks until ``seconds`` from now."""
        until = time.monotonic() + seconds
        if until > self._busy_until.value:
            self._busy_until.value = until

    # --- following the session ---------------------------------------------------------------
    def follow_session(self, session) -> None:
        """Walk every set the session analyses (its listener; a comparison change is not a new set)."""
        last = {"set_version": None}

        def on_state(state) -> None:
            if state.result is None or state.error is not None or state.result_version != state.version:
                return
            if last["set_version"] == state.set_version:
                return
            last["set_version"] = state.set_version
            self.follow(state.version, state.params.model_dump(mode="json"))

        session.subscribe(on_state)
        on_state(session.state())

    def follow(self, version: int, params_doc: dict) -> None:
        """A new set to walk (latest wins; see the module doc)."""
        with self._cond:
            if self._closed:
                return
            self._gen += 1
            self._generation.value = self._gen  # a rollout under way stops at its next chunk
            for f in self._futures:
                f.cancel()
            self._futures = []
            self._wanted = (version, params_doc, time.monotonic())
            self._set(PhysicsState(version, "waiting"))  # the page shows "running" for a new version itself

    def _dispatch(self) -> None:
        while True:
            listeners = []
            with self._cond:
                while not self._closed and (self._wanted is None
                                            or time.monotonic() - self._wanted[2] < self.settle_s):
                    wait = None if self._wanted is None else self.settle_s - (time.monotonic() - self._wanted[2])
                    self._cond.wait(wait)
                if self._closed:
                    return
                (version, doc, t0), self._wanted = self._wanted, None
                gen = self._gen
                try:
                    pool = self._pool_for_job()
                    jobs = [pool.submit(run_job, gen, doc, self.walk_s, stage, self.rate_hz) for stage in (1, 2)]
                except (RuntimeError, BrokenProcessPool) as e:
                    jobs = []
                    listeners = self._set(PhysicsState(version, "error", error=f"the physics worker is gone: {e}"))
                else:
                    self._futures = jobs
                    self._set(PhysicsState(version, "stage1"))
            self._tell(listeners)
            for stage, job in zip((1, 2), jobs):
                job.add_done_callback(lambda f, s=stage: self._landed(gen, version, s, f, t0))

    def _landed(self, gen: int, version: int, stage: int, job: Future, t0: float) -> None:
        try:
            doc = job.result()
        except CancelledError:
            return
        except Exception as e:  # noqa: BLE001 - a failing rollout is reported, the dashboard goes on
            log.warning("physics job failed: %r", e)
            with self._cond:
                listeners = self._set(PhysicsState(version, "error", error=f"{type(e).__name__}: {e}")) \
                    if gen == self._gen else []
            self._tell(listeners)
            return
        if doc is None:  # cancelled in the worker
            return
        with self._cond:
            if gen != self._gen:
                return
            latency = dict(self._state.latency_ms or {})
            latency[f"stage{stage}"] = (time.monotonic() - t0) * 1000
            listeners = self._set(replace(self._state, status="stage2" if stage == 1 else "done", report=doc,
                                          latency_ms=latency))
        self._tell(listeners)

    def _set(self, state: PhysicsState) -> list:
        """(under the condition) the new state for the waiters; returns the listeners to tell
        (outside the condition, so a listener may read the state back). Only a report or an
        error is worth telling a page: "waiting" and "stage1" are not told (a page that shows a
        newer version than the report already says it is running)."""
        self._state = state
        self._cond.notify_all()
        return [(listener, state) for listener in self._listeners]

    @staticmethod
    def _tell(calls: list) -> None:
        for listener, state in calls:
            try:
                listener(state)
            except Exception:  # noqa: BLE001 - one broken view must not stop the others
                log.exception("physics listener failed")

    # --- one-off (POST /api/simulate) ---------------------------------------------------------
    def simulate(self, params_doc: dict, walk_s: float, robustness: bool, timeout: float = 60.0) -> dict:
        """Judge a set in the worker and wait for it (never cancelled by the session's changes)."""
        with self._cond:
            pool = self._pool_for_job()
        job = pool.submit(run_job, None, params_doc, walk_s, 2 if robustness else 1, self.rate_hz)
        return job.result(timeout=timeout)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._gen += 1
            self._generation.value = self._gen
            self._cond.notify_all()
        self._pool.shutdown(wait=True, cancel_futures=True)


__all__ = ["CHUNK_S", "PhysicsService", "PhysicsState", "run_job", "SETTLE_S", "UI_BUSY_S", "WORKER_NICE"]
