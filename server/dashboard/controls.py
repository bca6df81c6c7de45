"""The parameter GUI: a slider with its number box for every number field of
:class:`GaitParams` (:mod:`.param_fields`), terms added and removed per axis. The session,
playback and view controls are in :mod:`.session_controls`.

What a slider allows is the robot's range where the robot sets one: the stance fields
(hip height, stance width, x offset, torso pitch) are bounded by what the legs reach
(:func:`gaitdeck.gait.bounds.stance_bounds`), shown in a line under the slider; the schema
stays the outer limit. With "fine sliders" on (the default), a continuous slider spans a
window of 1/``FINE_DIVISIONS`` of that range around its value, so a pixel of drag is a
fraction of a millimetre; the window follows the value (:func:`slider_window`,
:func:`needs_recentre`): when a value arrives from elsewhere or is typed outside it, at once;
when a drag holds the handle near a window edge, after ``RECENTRE_QUIET_S`` without a change,
so it never moves under a moving drag. A browser value outside the allowed range is refused
with its reason written under the control (``FieldNotes``).

The server holds the truth. A browser edit goes to the session as an atomic edit of one
field (``session.update``), reading the handle's *latest* value so out-of-order pool
threads cannot land a stale one. The session's values are written back to the handles by
:meth:`ParamControls.sync` (render thread only). Setting ``handle.value`` fires the update
callbacks with ``event.client is None``; those are ignored, so a write-back never loops.
A handle a browser changed in the last ``EDIT_GRACE_S`` is left alone (its change is in
flight); the next sync fixes it if the session refused it.
"""

from __future__ import annotations

import html
import math
import threading
import time
from typing import Any, Callable

import viser

from ...gait.bounds import BOUND_TOL, STANCE_FIELDS
from ...gait.errors import ParamsError
from ...gait.params import AXES, MAX_MULTIPLE, MAX_TERMS, GaitParams
from ...kinematics.errors import GaitdeckError
from .param_fields import (RECENTRE_QUIET_S, FieldSpec, get_path, needs_recentre, scalar_specs, set_path, slider_window,
                           term_specs, to_gui)
from .stance_limits import NOTE_STYLE, StanceBounds, range_note

EDIT_GRACE_S = 0.3
#: Fine sliders span this fraction of the allowed range (x amplitude: 50 mm of 300 mm).
FINE_DIVISIONS = 6
#: A refusal note stays this long unless a later edit of its field replaces it [s]; an
#: accepted value at a slider end within NOTE_HOLD_S of the refusal (the number box
#: clamping on blur) leaves it.
NOTE_S = 15.0
NOTE_HOLD_S = 1.0
LEGS_OPTIONS = ("in_phase", "anti_phase")
TERM_LEGS_OPTIONS = ("axis", "in_phase", "anti_phase")  # "axis" = follow the axis (None)
GROUPS = (("timing", "Timing"), ("body", "Body"), ("offsets", "Offsets"), ("stabiliser", "Stabiliser (IMU, section 4.4)"))
AXIS_TITLES = {"x": "x terms: forward [m]", "y": "y terms: lateral [m]", "z": "z terms: lift [m]",
               "yaw": "yaw terms: turn [rad]"}



class ParamControls:
    """Sliders for every field of the parameter set, grouped, with term add / remove."""

    def __init__(self, gui: viser.GuiApi, session, on_edit: Callable[[str, int, float], None] | None = None,
                 on_refused: Callable[[], None] | None = None):
        self.gui = gui
        self.session = session
        self.on_edit = on_edit  # (path, version, t_received) for the latency metrics
        self.on_refused = on_refused  # asks for a write-back of the server's values
        self.schema = GaitParams.model_json_schema()
        self.bounds = StanceBounds(session.profile, on_ready=lambda: self.on_refused and self.on_refused())
        self.handles: dict[str, Any] = {}  # path -> viser handle
        self.specs: dict[str, FieldSpec] = {}
        self.notes: dict[str, Any] = {}  # path -> the html line under a number field
        self._note_text: dict[str, str] = {}
        self._windows: dict[str, tuple[float, float]] = {}
        self._client_edit: dict[str, float] = {}
        self._refusals: dict[str, tuple[str, float]] = {}  # path -> (why, monotonic time)
        self._accepted: dict[str, float] = {}  # path -> monotonic time of the last accepted browser edit
        self._lock = threading.Lock()
        self._axis_folders: dict[str, viser.GuiFolderHandle] = {}
        self._term_folders: dict[str, list[viser.GuiFolderHandle]] = {a: [] for a in AXES}
        self._add_buttons: dict[str, viser.GuiButtonHandle] = {}
        self._remove_buttons: dict[str, list[viser.GuiButtonHandle]] = {a: [] for a in AXES}
        self.fine = gui.add_checkbox(
            "fine sliders", True,
            hint=f"each slider spans 1/{FINE_DIVISIONS} of its range around its value and follows it "
                 "(hold the handle at an end to move on); off: the whole range. Arrow keys move one step.")
        self.fine.on_update(lambda e: self.on_refused is not None and e.client is not None and self.on_refused())
        params = session.params
        self._stance = self.bounds.of(params)
        doc = params.model_dump(mode="json")
        specs = scalar_specs(self.schema)
        for group, title in GROUPS:
            with gui.add_folder(title):
                for spec in (s for s in specs if s.group == group):
                    self._add_number(spec, get_path(doc, spec.path))
        for axis in AXES:
            folder = gui.add_folder(AXIS_TITLES[axis])
            self._axis_folders[axis] = folder
            with folder:
                path = f"{axis}.legs"
                h = gui.add_dropdown(f"{axis} legs", LEGS_OPTIONS, initial_value=doc[axis]["legs"], order=1.0,
                                     hint=self.schema["$defs"]["AxisTrajectory"]["properties"]["legs"]["description"])
                self._bind(path, h, lambda v: v)
                add = gui.add_button(f"add {axis} term", order=1000.0, icon=viser.Icon.PLUS,
                                     hint=f"add a sinusoid term to {axis} (at most {MAX_TERMS})")
                add.on_click(self._adder(axis))
                self._add_buttons[axis] = add
            self._build_terms(axis, doc[axis]["terms"])

    # --- ranges ------------------------------------------------------------------------------
    def allowed(self, path: str) -> tuple[float, float]:
        """What a browser may set ``path`` to: the robot's range for a stance field (as of the
        last sync), the schema's otherwise."""
        spec = self.specs[path]
        b = self._stance.get(path) if hasattr(self, "_stance") else None
        if b is None:
            return spec.minimum, spec.maximum
        lo, hi = max(b.minimum, spec.minimum), min(b.maximum, spec.maximum)
        # whole steps inside the reachable range, so the slider's ends are reachable
        lo_s = math.ceil((lo - 2 * BOUND_TOL) / spec.step) * spec.step
        hi_s = math.floor((hi + 2 * BOUND_TOL) / spec.step) * spec.step
        return (round(lo_s, 12), round(hi_s, 12)) if lo_s <= hi_s else (lo, hi)

    def window(self, path: str, value: float) -> tuple[float, float]:
        spec = self.specs[path]
        lo, hi = self.allowed(path)
        if spec.integer or not self.fine.value:
            return min(lo, value), max(hi, value)
        return slider_window(value, lo, hi, (hi - lo) / FINE_DIVISIONS, spec.step)

    # --- building ------------------------------------------------------------------------
    def _add_number(self, spec: FieldSpec, value, order: float | None = None):
        kind = int if spec.integer else float
        self.specs[spec.path] = spec
        lo, hi = self.window(spec.path, to_gui(spec, value))
        self._windows[spec.path] = (lo, hi)
        h = self.gui.add_slider(spec.label, kind(lo), kind(hi), kind(spec.step), to_gui(spec, value),
                                hint=spec.description, order=order)
        self._bind(spec.path, h, (lambda v: int(v)) if spec.integer else (lambda v: float(v)))
        text = self._note_for(spec.path)
        self.notes[spec.path] = self.gui.add_html(text, visible=bool(text))
        self._note_text[spec.path] = text
        return h

    def _bind(self, path: str, handle, convert: Callable[[Any], Any]) -> None:
        self.handles[path] = handle

        def on_update(event: viser.GuiEvent) -> None:
            if event.client is None:  # our own write-back
                return
            t_in = time.perf_counter()
            with self._lock:
                self._client_edit[path] = time.monotonic()
            # the robot's range, from the set as it is now (outside the session lock: a bound
            # not cached yet takes a few ms to compute)
            why = self.bounds.refusal(self.session.params, path, convert(handle.value)) if path in STANCE_FIELDS else ""

            def edit(doc: dict) -> dict:  # runs under the session lock: the latest value wins
                value = handle.value
                if path.endswith(".legs") and ".terms." in path:
                    value = None if value == "axis" else value
                if why:
                    raise ParamsError(path, why.split(": ", 1)[1])
                return set_path(doc, path, convert(value) if value is not None else None)

            try:
                version = self.session.update(f"slider {path}", edit)
            except (ParamsError, GaitdeckError) as e:
                with self._lock:
                    self._refusals[path] = (f"{e}; kept {self._shown(path)}", time.monotonic())
                if self.on_refused is not None:
                    self.on_refused()
                return
            with self._lock:
                self._accepted[path] = time.monotonic()
                # a value at a slider end may be the number box clamping a refused one on blur:
                # its reason stays; any other accepted value replaces it (typing "0.55" sends 0.5 first)
                if path in self._refusals and handle.value not in (handle.min, handle.max):
                    del self._refusals[path]
            if self.on_edit is not None:
                self.on_edit(path, version, t_in)

        handle.on_update(on_update)

    def _shown(self, path: str) -> str:
        """The server's value of ``path`` with its unit, for a refusal note."""
        value = get_path(self.session.params.model_dump(mode="json"), path)
        spec = self.specs.get(path)
        unit = spec.label.rsplit("[", 1)[1].rstrip("]") if spec is not None and "[" in spec.label else ""
        return f"{value:g} {unit}".strip() if isinstance(value, (int, float)) else str(value)

    def _note_for(self, path: str, now: float | None = None) -> str:
        """The line under a number field: a recent refusal with its reason, else the robot's
        range of a stance field, else nothing."""
        now = time.monotonic() if now is None else now
        with self._lock:
            refusal = self._refusals.get(path)
            accepted = self._accepted.get(path, -1e9)
        if refusal is not None:
            why, t = refusal
            if now - t < NOTE_S and not accepted - t > NOTE_HOLD_S:
                return f'<div class="gd-refused" role="status" style="{NOTE_STYLE}color:#c92a2a">✗ {html.escape(why, quote=False)}</div>'
            with self._lock:
                if self._refusals.get(path) is refusal:
                    del self._refusals[path]
        b = self._stance.get(path) if hasattr(self, "_stance") else None
        return range_note(b) if b is not None else ""

    def _build_terms(self, axis: str, terms: list[dict]) -> None:
        for folder in self._term_folders[axis]:
            folder.remove()
        for path in [p for p in self.handles if p.startswith(f"{axis}.terms.")]:
            self.handles.pop(path)
            for table in (self.specs, self.notes, self._note_text, self._windows):
                table.pop(path, None)
        self._term_folders[axis] = []
        self._remove_buttons[axis] = []
        with self._axis_folders[axis]:
            for k, term in enumerate(terms):
                folder = self.gui.add_folder(f"{axis}{k + 1}", order=10.0 + k)
                self._term_folders[axis].append(folder)
                with folder:
                    for spec in term_specs(axis, k, self.schema):
                        self._add_number(spec, term[spec.path.rsplit(".", 1)[1]])
                    path = f"{axis}.terms.{k}.legs"
                    h = self.gui.add_dropdown(f"{axis}{k + 1} legs", TERM_LEGS_OPTIONS,
                                              initial_value=term.get("legs") or "axis",
                                              hint="leg relation of this term: 'axis' follows the axis")
                    self._bind(path, h, lambda v: v)
                    rm = self.gui.add_button(f"remove {axis}{k + 1}", icon=viser.Icon.TRASH, color="gray")
                    rm.on_click(self._remover(axis, k))
                    self._remove_buttons[axis].append(rm)
        self._update_term_buttons(axis, len(terms))

    def _update_term_buttons(self, axis: str, count: int) -> None:
        self._add_buttons[axis].disabled = count >= MAX_TERMS
        for rm in self._remove_buttons[axis]:
            rm.disabled = axis == "z" and count <= 1  # a gait needs a z term to lift the feet

    def _adder(self, axis: str):
        def add(event: viser.GuiEvent) -> None:
            if event.client is None:
                return

            def edit(doc: dict) -> dict:
                terms = doc[axis]["terms"]
                if len(terms) < MAX_TERMS:
                    used = {t["multiple"] for t in terms}
                    m = next((m for m in range(1, MAX_MULTIPLE + 1) if m not in used), 1)
                    terms.append({"amplitude": 0.0, "multiple": m, "phase": 0.0, "legs": None})
                return doc

            self._guarded(event, lambda: self.session.update(f"add {axis} term", edit))
        return add

    def _remover(self, axis: str, index: int):
        def remove(event: viser.GuiEvent) -> None:
            if event.client is None:
                return

            def edit(doc: dict) -> dict:
                terms = doc[axis]["terms"]
                if index < len(terms):
                    del terms[index]
                return doc

            self._guarded(event, lambda: self.session.update(f"remove {axis}{index + 1}", edit))
        return remove

    def _guarded(self, event, fn) -> None:
        try:
            fn()
        except (ParamsError, GaitdeckError) as e:
            event.client.add_notification("Refused", str(e), color="red", auto_close_seconds=6.0)
            if self.on_refused is not None:
                self.on_refused()

    # --- writing the server's values back --------------------------------------------------
    def sync(self, params: GaitParams) -> bool:
        """Show ``params`` in every handle, with its slider range and the line under it (render
        thread). Returns True when something waits on time (a handle a browser changed a moment
        ago, a window to move once a drag rests): call again shortly."""
        doc = params.model_dump(mode="json")
        self._stance = self.bounds.latest(params)
        for axis in AXES:
            if len(doc[axis]["terms"]) != len(self._term_folders[axis]):
                self._build_terms(axis, doc[axis]["terms"])
        now = time.monotonic()
        pending = False
        for path, handle in list(self.handles.items()):
            value = get_path(doc, path)
            if path.endswith(".legs") and ".terms." in path:
                value = value or "axis"
            with self._lock:
                since_edit = now - self._client_edit.get(path, -1e9)
            recent = since_edit < EDIT_GRACE_S
            spec = self.specs.get(path)
            if spec is not None:
                value = to_gui(spec, value)
                pending |= self._sync_range(path, handle, handle.value if recent else value, since_edit)
                self._sync_note(path, now)
            if handle.value == value or (isinstance(value, float) and math.isclose(handle.value, value, abs_tol=1e-12)):
                continue
            if recent:
                pending = True
                continue
            handle.value = value
        return pending

    def _sync_range(self, path: str, handle, value: float, quiet_s: float) -> bool:
        """Move the slider's window when it must (see :func:`needs_recentre`); True when it
        will have to once the drag rests."""
        current = self._windows.get(path)
        target = self.window(path, value)
        if current is None or current == target:
            moved, later = current is None, False
        else:
            same_width = math.isclose(current[1] - current[0], target[1] - target[0], abs_tol=self.specs[path].step / 2)
            lo, hi = self.allowed(path)
            inside = min(lo, value) - 1e-12 <= current[0] and current[1] <= max(hi, value) + 1e-12
            moved = not (same_width and inside) or needs_recentre(value, current, quiet_s)
            later = not moved and needs_recentre(value, current, RECENTRE_QUIET_S)
        if moved:
            self._windows[path] = target
            kind = int if self.specs[path].integer else float
            if handle.min != kind(target[0]):
                handle.min = kind(target[0])
            if handle.max != kind(target[1]):
                handle.max = kind(target[1])
        return later

    def _sync_note(self, path: str, now: float) -> None:
        text = self._note_for(path, now)
        if self._note_text.get(path) == text:
            return
        self._note_text[path] = text
        note = self.notes[path]
        if text:
            note.content = text
        note.visible = bool(text)

    def close(self) -> None:
        self.bounds.close()

    def refusal(self, path: str) -> str:
        """The refusal shown under ``path`` now (empty when none): for tests and the page."""
        with self._lock:
            got = self._refusals.get(path)
        return got[0] if got else ""
