"""The parameter GUI, generated from the schema, and the session / playback / view controls.

Every number field of :class:`GaitParams` gets a slider with its number box: bounds, step
and unit come from ``GaitParams.model_json_schema()`` (the per-axis amplitude bound from
``AMPLITUDE_BOUND``), the description becomes the hover hint. Terms can be added and
removed per axis.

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
from dataclasses import dataclass
from typing import Any, Callable

import viser

from ...gait.bounds import BOUND_TOL, STANCE_FIELDS, FieldBound, stance_bounds
from ...gait.errors import ParamsError
from ...gait.params import AMPLITUDE_BOUND, AXES, AXIS_UNITS, MAX_MULTIPLE, MAX_TERMS, GaitParams
from ...gait.presets import PRESET_DESCRIPTIONS, get_preset, preset_names
from ...kinematics.errors import GaitdeckError
from ._props import assign

EDIT_GRACE_S = 0.3
#: Fine sliders span this fraction of the allowed range (x amplitude: 50 mm of 300 mm).
FINE_DIVISIONS = 6
#: A drag held this long within EDGE_FRACTION of a window edge moves the window [s].
RECENTRE_QUIET_S = 0.6
EDGE_FRACTION = 0.1
#: A refusal note stays this long unless a later edit of its field replaces it [s]; an
#: accepted edit within NOTE_HOLD_S of the refusal (the number box clamping) leaves it.
NOTE_S = 15.0
NOTE_HOLD_S = 1.0
LEGS_OPTIONS = ("in_phase", "anti_phase")
TERM_LEGS_OPTIONS = ("axis", "in_phase", "anti_phase")  # "axis" = follow the axis (None)
GROUPS = (("timing", "Timing"), ("body", "Body"), ("offsets", "Offsets"), ("stabiliser", "Stabiliser (IMU, section 4.4)"))
AXIS_TITLES = {"x": "x terms: forward [m]", "y": "y terms: lateral [m]", "z": "z terms: lift [m]",
               "yaw": "yaw terms: turn [rad]"}


@dataclass(frozen=True)
class FieldSpec:
    """One number input of the parameter GUI (from the schema)."""

    path: str  # dotted path in the parameter document: "hip_height", "x.terms.0.amplitude"
    label: str  # with the unit: "hip height [m]"
    minimum: float
    maximum: float
    step: float
    integer: bool
    description: str
    group: str


def _label(title: str, unit: str) -> str:
    return f"{title.lower()} [{unit}]" if unit else title.lower()


def scalar_specs(schema: dict | None = None) -> list[FieldSpec]:
    """The top-level number fields, in schema order, with their group (timing / offsets / body)."""
    schema = schema or GaitParams.model_json_schema()
    out = []
    for name, prop in schema["properties"].items():
        if prop.get("type") not in ("number", "integer") or "group" not in prop:
            continue
        out.append(FieldSpec(name, _label(prop.get("title", name), prop.get("unit", "")), float(prop["minimum"]),
                             float(prop["maximum"]), float(prop.get("step", 0.001)), prop["type"] == "integer",
                             prop.get("description", ""), prop["group"]))
    return out


def term_specs(axis: str, index: int, schema: dict | None = None) -> list[FieldSpec]:
    """The number fields of term ``index`` of ``axis`` (amplitude bounded by the axis)."""
    schema = schema or GaitParams.model_json_schema()
    props = schema["$defs"]["SineTerm"]["properties"]
    out = []
    for name in ("amplitude", "multiple", "phase"):
        p = props[name]
        lo, hi = float(p["minimum"]), float(p["maximum"])
        unit = p.get("unit", "")
        if name == "amplitude":
            lo, hi, unit = -AMPLITUDE_BOUND[axis], AMPLITUDE_BOUND[axis], AXIS_UNITS[axis]
        label = f"{axis}{index + 1} {name}" + (f" [{unit}]" if unit else "")
        out.append(FieldSpec(f"{axis}.terms.{index}.{name}", label, lo, hi, float(p.get("step", 0.001)),
                             p["type"] == "integer", p.get("description", ""), axis))
    return out


def get_path(doc: Any, path: str) -> Any:
    for key in path.split("."):
        doc = doc[int(key)] if isinstance(doc, list) else doc[key]
    return doc


def set_path(doc: dict, path: str, value: Any) -> dict:
    """Set ``path`` in the JSON document (in place) and return it; a path that no longer
    exists (a term removed meanwhile) leaves the document as it is."""
    keys = path.split(".")
    node: Any = doc
    try:
        for key in keys[:-1]:
            node = node[int(key)] if isinstance(node, list) else node[key]
        last = keys[-1]
        if isinstance(node, list):
            node[int(last)] = value
        elif last in node or isinstance(node, dict):
            node[last] = value
    except (KeyError, IndexError, ValueError, TypeError):
        pass
    return doc


def _to_gui(spec: FieldSpec, value: float) -> float | int:
    return int(value) if spec.integer else float(value)


def slider_window(value: float, lo: float, hi: float, width: float, step: float) -> tuple[float, float]:
    """The slider range for ``value``: ``width`` wide around it inside [lo, hi] (whole steps
    from ``lo``), or [lo, hi] when that is narrower; always holding ``value``, so a value from
    elsewhere outside the allowed range is shown as it is."""
    lo, hi = min(lo, value), max(hi, value)
    if width >= hi - lo:
        return lo, hi
    start = min(max(value - width / 2, lo), hi - width)
    start = lo + math.floor((start - lo) / step + 1e-9) * step
    end = min(start + math.ceil(width / step - 1e-9) * step, hi)
    return round(start, 12), round(end, 12)


def needs_recentre(value: float, window: tuple[float, float], quiet_s: float) -> bool:
    """Whether a window should move to ``value``: it is outside, or it sits within
    EDGE_FRACTION of an edge and the field has had no browser change for RECENTRE_QUIET_S."""
    lo, hi = window
    if value < lo or value > hi:
        return True
    edge = EDGE_FRACTION * (hi - lo)
    return quiet_s >= RECENTRE_QUIET_S and (value - lo < edge or hi - value < edge)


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


_NOTE_STYLE = "font-size:0.75em;line-height:1.25;margin:-0.35em 0 0.45em 0.6em;"


def _range_note(b: FieldBound) -> str:
    """The line under a stance slider: the robot's range, each end's cause on hover."""
    def end(value, why):
        return f'<span title="{html.escape(why)}">{value:.3f}</span>'
    return (f'<div class="gd-range" style="{_NOTE_STYLE}color:#555">robot range {end(b.minimum, b.min_reason)} – {end(b.maximum, b.max_reason)} '
            f'{b.unit}</div>')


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
        lo, hi = self.window(spec.path, _to_gui(spec, value))
        self._windows[spec.path] = (lo, hi)
        h = self.gui.add_slider(spec.label, kind(lo), kind(hi), kind(spec.step), _to_gui(spec, value),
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
                return f'<div class="gd-refused" role="status" style="{_NOTE_STYLE}color:#c92a2a">✗ {html.escape(why, quote=False)}</div>'
            with self._lock:
                if self._refusals.get(path) is refusal:
                    del self._refusals[path]
        b = self._stance.get(path) if hasattr(self, "_stance") else None
        return _range_note(b) if b is not None else ""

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
                value = _to_gui(spec, value)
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


def _saved_sets(store) -> dict[str, Callable[[], GaitParams]]:
    """Saved parameter sets of the preset store (``server/store.py``), if it offers them.

    The store is built beside the dashboard; this accepts ``names()`` / ``list_names()`` /
    ``list()`` for the names and ``get(name)`` / ``load(name)`` for a set (a GaitParams or
    a mapping), and shows nothing when it has neither.
    """
    if store is None:
        return {}
    names = None
    for attr in ("names", "list_names", "list"):
        fn = getattr(store, attr, None)
        if callable(fn):
            try:
                names = list(fn())
                break
            except Exception:
                return {}
    if names is None:
        return {}
    getter = next((getattr(store, a) for a in ("get", "load") if callable(getattr(store, a, None))), None)
    if getter is None:
        return {}
    out = {}
    for item in names:
        name = item if isinstance(item, str) else getattr(item, "name", None) or (item.get("name") if isinstance(item, dict) else None)
        if not name or name in PRESET_DESCRIPTIONS:
            continue

        def load(name=name):
            got = getter(name)
            got = getattr(got, "params", got)
            if isinstance(got, dict) and "params" in got and "gaitdeck" in got:
                got = got["params"]
            return got if isinstance(got, GaitParams) else GaitParams.model_validate(got)
        out[name] = load
    return out


NO_COMPARE = "(none)"
SNAPSHOT = "(pinned snapshot)"


class SessionControls:
    """Preset picker, undo / redo / reset, and the comparison set."""

    def __init__(self, gui: viser.GuiApi, session, store=None):
        self.gui = gui
        self.session = session
        self.store = store
        self._base = (session.params, session.name)
        self._snapshot: GaitParams | None = None
        names = preset_names()
        self.preset = gui.add_dropdown("preset", names, initial_value="forward_walk" if "forward_walk" in names else names[0],
                                       hint="built-in parameter sets (and the saved ones); 'load' makes it current")
        self.preset_info = gui.add_markdown(self._describe(self.preset.value))
        self.load = gui.add_button("load preset", icon=viser.Icon.DOWNLOAD)
        self.undo = gui.add_button("undo", icon=viser.Icon.ARROW_BACK_UP, disabled=True)
        self.redo = gui.add_button("redo", icon=viser.Icon.ARROW_FORWARD_UP, disabled=True)
        self.reset = gui.add_button("reset", icon=viser.Icon.RESTORE, hint="back to the last loaded set")
        self.compare = gui.add_dropdown("compare with", (NO_COMPARE, SNAPSHOT, *names), initial_value=NO_COMPARE,
                                        hint="draw another set's feet paths, ZMP and footprints as grey ghosts, "
                                             "with its summary beside the current one")
        self.pin = gui.add_button("pin current for comparison", icon=viser.Icon.PIN)
        self.preset.on_update(self._on_preset_pick)
        self.load.on_click(self._on_load)
        self.undo.on_click(lambda e: e.client is not None and self.session.undo())
        self.redo.on_click(lambda e: e.client is not None and self.session.redo())
        self.reset.on_click(self._on_reset)
        self.compare.on_update(self._on_compare)
        self.pin.on_click(self._on_pin)
        self.refresh_sources()

    def _describe(self, name: str) -> str:
        return f"<small>{PRESET_DESCRIPTIONS.get(name, 'saved parameter set')}</small>"

    def refresh_sources(self) -> None:
        """Offer the store's saved sets beside the built-in presets."""
        self._saved = _saved_sets(self.store)
        names = list(preset_names()) + [f"saved: {n}" for n in self._saved]
        if tuple(self.preset.options) != tuple(names):
            self.preset.options = names
        opts = (NO_COMPARE, SNAPSHOT, *names)
        if tuple(self.compare.options) != opts:
            self.compare.options = opts

    def _params_of(self, name: str) -> GaitParams:
        if name.startswith("saved: "):
            return self._saved[name[len("saved: "):]]()
        return get_preset(name)

    def _on_preset_pick(self, event) -> None:
        self.preset_info.content = self._describe(self.preset.value)

    def _on_load(self, event) -> None:
        if event.client is None:
            return
        name = self.preset.value
        try:
            params = self._params_of(name)
            self._base = (params, name)
            self.session.set_params(params, f"preset {name}", name=name.removeprefix("saved: "))
        except (GaitdeckError, KeyError, ValueError) as e:
            event.client.add_notification("Cannot load", str(e), color="red", auto_close_seconds=6.0)

    def _on_reset(self, event) -> None:
        if event.client is None:
            return
        params, name = self._base
        self.session.set_params(params, f"reset to {name}", name=name.removeprefix("saved: "))

    def _on_compare(self, event) -> None:
        if event.client is None:
            return
        name = self.compare.value
        try:
            if name == NO_COMPARE:
                self.session.set_compare(None)
            elif name == SNAPSHOT:
                self.session.set_compare(self._snapshot or self.session.params, "pinned snapshot")
            else:
                self.session.set_compare(self._params_of(name), name)
        except (GaitdeckError, KeyError, ValueError) as e:
            event.client.add_notification("Cannot compare", str(e), color="red", auto_close_seconds=6.0)

    def _on_pin(self, event) -> None:
        if event.client is None:
            return
        self._snapshot = self.session.params
        try:
            self.session.set_compare(self._snapshot, "pinned snapshot")
        except GaitdeckError as e:
            event.client.add_notification("Cannot compare", str(e), color="red", auto_close_seconds=6.0)
            return
        self.compare.value = SNAPSHOT  # fires _on_compare with client None: ignored

    def sync(self, state) -> None:
        assign(self.undo, "disabled", not state.can_undo)
        assign(self.redo, "disabled", not state.can_redo)


class PlaybackControls:
    """Play / pause, speed and the time scrub of the animation (shared by every browser)."""

    def __init__(self, gui: viser.GuiApi, period_s: float, playing: bool, on_change: Callable[[], None]):
        self.playing = gui.add_checkbox("play", playing, hint="animate the robot along the cycle")
        self.speed = gui.add_slider("playback speed [x]", 0.1, 2.0, 0.05, 1.0, hint="1 = real time")
        self.time = gui.add_slider("time [s]", 0.0, round(period_s, 2), 0.01, 0.0,
                                   hint="scrub through the cycle (pauses the animation)")
        self._on_change = on_change
        self.scrubbed_to: float | None = None
        self.time.on_update(self._on_scrub)
        self.playing.on_update(lambda e: e.client is not None and on_change())
        self._last_sent = 0.0
        # update_timestamp of the time slider when we last wrote it or handled a scrub: a newer
        # one is a user's scrub whose callback has not run yet (viser sets the value first,
        # then calls back from its pool), and the playing animation must not overwrite it.
        self._seen_stamp = self.time.update_timestamp

    def _on_scrub(self, event) -> None:
        if event.client is None:
            return
        self._seen_stamp = self.time.update_timestamp
        self.scrubbed_to = float(self.time.value)
        if self.playing.value:
            self.playing.value = False
        self._on_change()

    def set_period(self, period_s: float) -> None:
        top = round(period_s, 2)
        if self.time.max != top:
            self.time.max = top

    def show_time(self, t_s: float, force: bool = False) -> None:
        """Move the time slider (at most ~8 times a second while playing)."""
        now = time.monotonic()
        if force or now - self._last_sent > 0.12:
            if not force and self.time.update_timestamp > self._seen_stamp:
                return  # a user's scrub is in flight: keep their value for its callback
            self._last_sent = now
            self.time.value = round(min(max(t_s, 0.0), self.time.max), 2)
            self._seen_stamp = self.time.update_timestamp


class ViewControls:
    """Which layers the 3D view shows."""

    def __init__(self, gui: viser.GuiApi, layers, on_change: Callable[[], None]):
        self.layers = layers
        self.boxes = {
            "robot": gui.add_checkbox("robot", layers.robot),
            "com": gui.add_checkbox("COM path", layers.com),
            "zmp_multimass": gui.add_checkbox("ZMP multi-mass (Eq. 4.3)", layers.zmp_multimass),
            "zmp_lipm": gui.add_checkbox("ZMP LIPM (Eq. 4.5)", layers.zmp_lipm),
            "ghosts": gui.add_checkbox("comparison ghosts", layers.ghosts),
            "labels": gui.add_checkbox("warning labels", layers.labels),
        }
        self.opacity = gui.add_slider("robot opacity", 0.1, 1.0, 0.05, layers.robot_opacity,
                                      hint="see the ZMP and the support polygon through the robot")
        for name, box in self.boxes.items():
            def cb(event, name=name, box=box):
                setattr(self.layers, name, bool(box.value))
                on_change()
            box.on_update(cb)

        def on_opacity(event):
            self.layers.robot_opacity = float(self.opacity.value)
            on_change()
        self.opacity.on_update(on_opacity)
