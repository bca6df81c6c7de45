"""The shared tuning session: the server's truth for every browser and API client.

One session holds the current parameter set, its last good analysis, the last error (if
the current set cannot be analysed), the undo / redo history and an optional comparison
set. Changes may come from any thread (viser callbacks run on a thread pool, HTTP handlers
on another); they are applied in order under a lock, and the analysis runs on one worker
thread that always takes the latest set: changes arriving faster than the analysis coalesce,
latest wins, never a backlog. Listeners are called from the worker after each analysis.

An invalid *combination* (hip height out of reach, a foot pose the leg cannot reach) is
accepted as the current set, keeps the last good result and reports the error with its
location; a set the schema refuses (NaN, out of range, wrong type) is rejected outright
with :class:`ParamsError` and changes nothing.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from ..gait.analysis import AnalysisOptions, GaitResult, analyze, coerce_params
from ..gait.params import GaitParams
from ..gait.scaled_presets import fitted_preset
from ..kinematics.errors import GaitdeckError, InputError, UnreachablePoseError
from ..kinematics.profile import RobotProfile, default_profile

HISTORY_LIMIT = 200
START_NAME = "forward_walk"  # the set a session starts with when given none
UNNAMED = "gaitdeck-session"  # the name of a set whose origin is not known (a bare set from a client)


class VersionConflictError(GaitdeckError):
    """A change made against a version of the live set that is no longer current (HTTP 409)."""

    def __init__(self, expected: int, current: int, set_version: int, label: str):
        self.expected, self.current, self.set_version, self.label = expected, current, set_version, label
        if expected > current:
            why = f"version {expected} is newer than the session's {current} (was the server restarted?)"
        else:
            why = f"the live set changed since version {expected} (changed at version {set_version} by {label!r})"
        super().__init__(f"{why}; GET /api/params again and re-apply the change to that set")


def error_info(exc: Exception) -> dict:
    """A JSON-ready description of an analysis error: kind, message and where."""
    if isinstance(exc, UnreachablePoseError):
        return {"kind": "unreachable_pose", "message": str(exc), **exc.to_dict()}
    if isinstance(exc, InputError):
        d = {"kind": "invalid_params", "message": str(exc), "field": exc.field, "reason": exc.reason}
        if hasattr(exc, "errors"):
            d["errors"] = exc.errors
        return d
    return {"kind": "analysis_failed", "message": f"{type(exc).__name__}: {exc}"}


@dataclass(frozen=True)
class SessionState:
    """What every view shows: the current set, its version, the last good result and error."""

    version: int  # increments with every accepted change
    params: GaitParams
    name: str  # the set's name: the preset, file or saved set it came from (edits keep it)
    set_version: int  # the version at which the set itself last changed (a comparison set does not count)
    label: str  # what made the change ("slider x.terms.0.amplitude", "PUT /api/params", "undo", ...)
    result: GaitResult | None  # the last good analysis (of this version if error is None)
    result_version: int  # the version the result belongs to
    error: dict | None  # why the current version could not be analysed
    compare: GaitResult | None  # the comparison set's analysis, if one is chosen
    compare_label: str | None
    can_undo: bool
    can_redo: bool
    analysis_ms: float  # time of the last analysis


@dataclass
class _History:
    entries: list = field(default_factory=list)  # [params, label, name]
    index: int = -1

    def push(self, params: GaitParams, label: str, name: str) -> None:
        del self.entries[self.index + 1:]
        self.entries.append([params, label, name])
        if len(self.entries) > HISTORY_LIMIT:
            del self.entries[0]
        self.index = len(self.entries) - 1


class TuningSession:
    """The shared session. Thread-safe; ``close()`` stops its worker."""

    def __init__(self, profile: RobotProfile | None = None, params: GaitParams | None = None,
                 options: AnalysisOptions | None = None, name: str | None = None):
        self.profile = profile or default_profile()
        self.options = options or AnalysisOptions()
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._listeners: list[Callable[[SessionState], None]] = []
        self._history = _History()
        initial = params or fitted_preset(START_NAME, self.profile)
        self._history.push(initial, "start", name or (START_NAME if params is None else UNNAMED))
        self._version = 1
        self._set_version, self._set_label = 1, "start"
        self._label = "start"
        self._pending = True
        self._result: GaitResult | None = None
        self._result_version = 0
        self._error: dict | None = None
        self._compare: GaitResult | None = None
        self._compare_label: str | None = None
        self._analysis_ms = 0.0
        self._closed = False
        self._worker = threading.Thread(target=self._run, name="gaitdeck-analysis", daemon=True)
        self._worker.start()

    # --- reading -----------------------------------------------------------------------
    @property
    def params(self) -> GaitParams:
        with self._lock:
            return self._history.entries[self._history.index][0]

    @property
    def name(self) -> str:
        with self._lock:
            return self._history.entries[self._history.index][2]

    def state(self) -> SessionState:
        with self._lock:
            return SessionState(
                version=self._version, params=self.params, name=self.name, set_version=self._set_version,
                label=self._label, result=self._result,
                result_version=self._result_version, error=self._error, compare=self._compare,
                compare_label=self._compare_label, can_undo=self._history.index > 0,
                can_redo=self._history.index < len(self._history.entries) - 1, analysis_ms=self._analysis_ms,
            )

    def subscribe(self, listener: Callable[[SessionState], None]) -> Callable[[], None]:
        """Call ``listener(state)`` after every analysis (from the worker thread); returns unsubscribe."""
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe():
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    # --- changing ------------------------------------------------------------------------
    def set_params(self, params, label: str = "set", name: str | None = None, if_version: int | None = None) -> int:
        """Make ``params`` (a GaitParams or a mapping) the current set; returns its version.

        ``name`` names the new set (None: it keeps the current set's name, as an edit does).
        ``if_version``: refuse with :class:`VersionConflictError` if the set changed after
        that version (optimistic concurrency). Raises ParamsError (nothing changes) if the
        schema refuses it. Setting the set the session already holds is a no-op that returns
        the current version (the name stays too).
        """
        params = coerce_params(params)
        with self._lock:
            if if_version is not None and not (self._set_version <= if_version <= self._version):
                raise VersionConflictError(if_version, self._version, self._set_version, self._set_label)
            if params == self.params:
                return self._version
            self._history.push(params, label, name if name is not None else self.name)
            return self._changed(label, set_changed=True)

    def rename(self, name: str, params: GaitParams | None = None) -> bool:
        """Name the current set (e.g. after saving it under that name): not a change of the set.
        With ``params``, only if the current set still is that set; returns whether it was named."""
        with self._lock:
            entry = self._history.entries[self._history.index]
            if params is not None and entry[0] != params:
                return False
            entry[2] = name
            return True

    def update(self, label: str, fn: Callable[[dict], dict]) -> int:
        """Apply ``fn`` to the current set as a JSON dict and make the result current (atomic:
        two concurrent slider changes both land, neither overwrites the other)."""
        with self._lock:
            doc = self.params.model_dump(mode="json")
            return self.set_params(fn(doc), label)

    def undo(self) -> int:
        with self._lock:
            if self._history.index > 0:
                self._history.index -= 1
                return self._changed("undo", set_changed=True)
            return self._version

    def redo(self) -> int:
        with self._lock:
            if self._history.index < len(self._history.entries) - 1:
                self._history.index += 1
                return self._changed("redo", set_changed=True)
            return self._version

    def set_compare(self, params: GaitParams | None, label: str | None = None) -> None:
        """Analyse ``params`` as the ghost set drawn beside the current one (None clears it)."""
        result = None
        if params is not None:
            try:
                result = analyze(params, self.profile, self.options)
            except GaitdeckError as e:
                raise InputError("compare", f"the comparison set cannot be analysed: {e}") from e
        with self._lock:
            self._compare, self._compare_label = result, (label if params is not None else None)
            self._version += 1
            self._label = f"compare {label}" if params is not None else "compare off"
            self._pending = True
            self._wake.notify_all()

    def _changed(self, label: str, set_changed: bool = False) -> int:
        self._version += 1
        if set_changed:
            self._set_version, self._set_label = self._version, label
        self._label = label
        self._pending = True
        self._wake.notify_all()
        return self._version

    # --- the worker ---------------------------------------------------------------------
    def wait_for(self, version: int, timeout: float = 5.0) -> SessionState:
        """Block until the analysis of ``version`` (or a later one) is done; returns the state."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while (self._result_version < version and not (self._error and self._error.get("version", 0) >= version)):
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"analysis of version {version} did not finish within {timeout} s")
                self._wake.wait(left)
            return self.state()

    def _run(self) -> None:
        while True:
            with self._lock:
                while not self._pending and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                self._pending = False
                version, params = self._version, self.params
            t0 = time.perf_counter()
            try:
                result, error = analyze(params, self.profile, self.options), None
            except GaitdeckError as e:
                result, error = None, {**error_info(e), "version": version}
            except Exception as e:  # a bug must not kill the session: report it, keep the last good result
                result, error = None, {**error_info(e), "version": version}
            ms = (time.perf_counter() - t0) * 1000
            with self._lock:
                self._analysis_ms = ms
                if result is not None:
                    self._result, self._result_version, self._error = result, version, None
                else:
                    self._error = error
                self._wake.notify_all()
                if self._pending:  # a newer change arrived meanwhile: skip notifying stale state
                    continue
                state = self.state()
                listeners = list(self._listeners)
            for listener in listeners:
                try:
                    listener(state)
                except Exception:  # one broken view must not stop the others
                    pass

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._wake.notify_all()
        self._worker.join(timeout=2.0)
