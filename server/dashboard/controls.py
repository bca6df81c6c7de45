"""The parameter GUI, generated from the schema, and the session / playback / view controls.

Every number field of :class:`GaitParams` gets a slider with its number box: bounds, step
and unit come from ``GaitParams.model_json_schema()`` (the per-axis amplitude bound from
``AMPLITUDE_BOUND``), the description becomes the hover hint. Terms can be added and
removed per axis.

The server holds the truth. A browser edit goes to the session as an atomic edit of one
field (``session.update``), reading the handle's *latest* value so out-of-order pool
threads cannot land a stale one. The session's values are written back to the handles by
:meth:`ParamControls.sync` (render thread only). Setting ``handle.value`` fires the update
callbacks with ``event.client is None``; those are ignored, so a write-back never loops.
A handle a browser changed in the last ``EDIT_GRACE_S`` is left alone (its change is in
flight); the next sync fixes it if the session refused it.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import viser

from ...gait.errors import ParamsError
from ...gait.params import AMPLITUDE_BOUND, AXES, AXIS_UNITS, MAX_MULTIPLE, MAX_TERMS, GaitParams
from ...gait.presets import PRESET_DESCRIPTIONS, get_preset, preset_names
from ...kinematics.errors import GaitdeckError
from ._props import assign

EDIT_GRACE_S = 0.3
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
    if spec.integer:
        return int(value)
    return min(max(float(value), spec.minimum), spec.maximum)


class ParamControls:
    """Sliders for every field of the parameter set, grouped, with term add / remove."""

    def __init__(self, gui: viser.GuiApi, session, on_edit: Callable[[str, int, float], None] | None = None,
                 on_refused: Callable[[], None] | None = None):
        self.gui = gui
        self.session = session
        self.on_edit = on_edit  # (path, version, t_received) for the latency metrics
        self.on_refused = on_refused  # asks for a write-back of the server's values
        self.schema = GaitParams.model_json_schema()
        self.handles: dict[str, Any] = {}  # path -> viser handle
        self.specs: dict[str, FieldSpec] = {}
        self._client_edit: dict[str, float] = {}
        self._lock = threading.Lock()
        self._axis_folders: dict[str, viser.GuiFolderHandle] = {}
        self._term_folders: dict[str, list[viser.GuiFolderHandle]] = {a: [] for a in AXES}
        self._add_buttons: dict[str, viser.GuiButtonHandle] = {}
        self._remove_buttons: dict[str, list[viser.GuiButtonHandle]] = {a: [] for a in AXES}
        params = session.params.model_dump(mode="json")
        specs = scalar_specs(self.schema)
        for group, title in GROUPS:
            with gui.add_folder(title):
                for spec in (s for s in specs if s.group == group):
                    self._add_number(spec, get_path(params, spec.path))
        for axis in AXES:
            folder = gui.add_folder(AXIS_TITLES[axis])
            self._axis_folders[axis] = folder
            with folder:
                path = f"{axis}.legs"
                h = gui.add_dropdown(f"{axis} legs", LEGS_OPTIONS, initial_value=params[axis]["legs"], order=1.0,
                                     hint=self.schema["$defs"]["AxisTrajectory"]["properties"]["legs"]["description"])
                self._bind(path, h, lambda v: v)
                add = gui.add_button(f"add {axis} term", order=1000.0, icon=viser.Icon.PLUS,
                                     hint=f"add a sinusoid term to {axis} (at most {MAX_TERMS})")
                add.on_click(self._adder(axis))
                self._add_buttons[axis] = add
            self._build_terms(axis, params[axis]["terms"])

    # --- building ------------------------------------------------------------------------
    def _add_number(self, spec: FieldSpec, value, order: float | None = None):
        kind = int if spec.integer else float
        h = self.gui.add_slider(spec.label, kind(spec.minimum), kind(spec.maximum), kind(spec.step),
                                _to_gui(spec, value), hint=spec.description, order=order)
        self.specs[spec.path] = spec
        self._bind(spec.path, h, (lambda v: int(v)) if spec.integer else (lambda v: float(v)))
        return h

    def _bind(self, path: str, handle, convert: Callable[[Any], Any]) -> None:
        self.handles[path] = handle

        def on_update(event: viser.GuiEvent) -> None:
            if event.client is None:  # our own write-back
                return
            t_in = time.perf_counter()
            with self._lock:
                self._client_edit[path] = time.monotonic()

            def edit(doc: dict) -> dict:  # runs under the session lock: the latest value wins
                value = handle.value
                if path.endswith(".legs") and ".terms." in path:
                    value = None if value == "axis" else value
                return set_path(doc, path, convert(value) if value is not None else None)

            try:
                version = self.session.update(f"slider {path}", edit)
            except (ParamsError, GaitdeckError) as e:
                event.client.add_notification("Value refused", str(e), color="red", auto_close_seconds=6.0)
                if self.on_refused is not None:
                    self.on_refused()
                return
            if self.on_edit is not None:
                self.on_edit(path, version, t_in)

        handle.on_update(on_update)

    def _build_terms(self, axis: str, terms: list[dict]) -> None:
        for folder in self._term_folders[axis]:
            folder.remove()
        for path in [p for p in self.handles if p.startswith(f"{axis}.terms.")]:
            self.handles.pop(path)
            self.specs.pop(path, None)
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
        """Show ``params`` in every handle (render thread). Returns True when a handle was
        skipped because a browser changed it a moment ago (call again shortly)."""
        doc = params.model_dump(mode="json")
        for axis in AXES:
            if len(doc[axis]["terms"]) != len(self._term_folders[axis]):
                self._build_terms(axis, doc[axis]["terms"])
        now = time.monotonic()
        pending = False
        for path, handle in list(self.handles.items()):
            value = get_path(doc, path)
            if path.endswith(".legs") and ".terms." in path:
                value = value or "axis"
            spec = self.specs.get(path)
            if spec is not None:
                value = _to_gui(spec, value)
            if handle.value == value or (isinstance(value, float) and math.isclose(handle.value, value, abs_tol=1e-12)):
                continue
            with self._lock:
                recent = now - self._client_edit.get(path, -1e9) < EDIT_GRACE_S
            if recent:
                pending = True
                continue
            handle.value = value
        return pending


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
