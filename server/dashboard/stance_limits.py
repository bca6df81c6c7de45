"""The stance sliders' robot range: what the legs reach, computed off the render thread.

The stance fields (hip height, stance width, x offset, torso pitch) are bounded by what the
legs reach (:func:`gaitdeck.gait.bounds.stance_bounds`); a line under each slider says the
range and, on hover, each end's cause.
"""

from __future__ import annotations

import html
import threading
import time
from typing import Callable

from ...gait.bounds import STANCE_FIELDS, FieldBound, stance_bounds
from ...gait.params import GaitParams


class StanceBounds:
    """Robot-aware bounds of the stance fields, cached per field on the other three values
    (dragging hip height recomputes the other fields' bounds, not its own).

    :meth:`of` computes what is missing at once; :meth:`latest` never waits: it answers from
    the cache (or the last bounds computed) and has a background thread compute the missing
    ones, at most every ``min_interval_s``, latest set wins, then calls ``on_ready``. The
    render thread uses :meth:`latest`, so a drag of a stance field is drawn as fast as any.
    """

    def __init__(self, profile, on_ready: Callable[[], None] | None = None, min_interval_s: float = 0.2):
        self.profile = profile
        self.on_ready = on_ready
        self.min_interval_s = min_interval_s
        self._cache: dict[tuple, FieldBound] = {}
        self._last: dict[str, FieldBound] = {}
        self._cond = threading.Condition()
        self._wanted: GaitParams | None = None
        self._thread: threading.Thread | None = None
        self._closed = False

    @staticmethod
    def _keys(params: GaitParams) -> dict[str, tuple]:
        values = {k: float(getattr(params, k)) for k in STANCE_FIELDS}
        return {k: (k, *(v for f, v in values.items() if f != k)) for k in STANCE_FIELDS}

    def _lookup(self, params: GaitParams) -> tuple[dict[str, tuple], dict[str, FieldBound | None]]:
        keys = self._keys(params)
        with self._cond:
            return keys, {k: self._cache.get(key) for k, key in keys.items()}

    def of(self, params: GaitParams) -> dict[str, FieldBound]:
        keys, hit = self._lookup(params)
        missing = [k for k, b in hit.items() if b is None]
        if missing:
            fresh = stance_bounds(params, self.profile, missing)
            with self._cond:
                if len(self._cache) > 1024:
                    self._cache.clear()
                for k in missing:
                    self._cache[keys[k]] = hit[k] = fresh[k]
        with self._cond:
            self._last = dict(hit)
        return hit

    def latest(self, params: GaitParams) -> dict[str, FieldBound]:
        _, hit = self._lookup(params)
        if all(b is not None for b in hit.values()):
            return hit
        with self._cond:
            self._wanted = params
            if self._thread is None and not self._closed:
                self._thread = threading.Thread(target=self._run, name="gaitdeck-bounds", daemon=True)
                self._thread.start()
            self._cond.notify_all()
            last = dict(self._last)
        if not last:
            return self.of(params)
        return {k: hit[k] or last[k] for k in STANCE_FIELDS}

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._wanted is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                params, self._wanted = self._wanted, None
            try:
                self.of(params)
            except Exception:  # a bug in the bounds must not stop the dashboard: keep the last ones
                continue
            if self.on_ready is not None:
                self.on_ready()
            time.sleep(self.min_interval_s)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def refusal(self, params: GaitParams, path: str, value: float) -> str:
        """Why a browser value of a stance field is refused (empty when it is allowed)."""
        if path not in STANCE_FIELDS:
            return ""
        b = self.of(params)[path]
        return "" if b.contains(value) else b.describe(value)


NOTE_STYLE = "font-size:0.75em;line-height:1.25;margin:-0.35em 0 0.45em 0.6em;"


def range_note(b: FieldBound) -> str:
    """The line under a stance slider: the robot's range, each end's cause on hover."""
    def end(value, why):
        return f'<span title="{html.escape(why)}">{value:.3f}</span>'
    return (f'<div class="gd-range" style="{NOTE_STYLE}color:#555">robot range {end(b.minimum, b.min_reason)} – {end(b.maximum, b.max_reason)} '
            f'{b.unit}</div>')
