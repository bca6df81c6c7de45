"""The session, playback and view controls of the dashboard's left panel: presets and saved
sets, undo / redo / reset, the comparison set, the cycle scrubber, the scene's layers."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Callable

import viser

from ...gait.params import GaitParams
from ...gait.presets import PRESET_DESCRIPTIONS, preset_names
from ...gait.scaled_presets import fitted_preset
from ...kinematics.errors import GaitdeckError
from ._props import assign

if TYPE_CHECKING:
    from ..store import PresetStore

def _saved_sets(store: PresetStore | None) -> dict[str, Callable[[], GaitParams]]:
    """The store's loadable saved sets (not the built-ins), each as a loader."""
    if store is None:
        return {}
    try:
        names = store.names()
    except OSError:  # the folder unreadable: the built-ins still are offered
        return {}
    return {name: (lambda name=name: store.params(name)) for name in names if name not in PRESET_DESCRIPTIONS}


NO_COMPARE = "(none)"
SNAPSHOT = "(pinned snapshot)"


class SessionControls:
    """Preset picker, undo / redo / reset, and the comparison set."""

    def __init__(self, gui: viser.GuiApi, session, store: PresetStore | None = None):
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
        return fitted_preset(name, self.session.profile)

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
            "physics": gui.add_checkbox("physics: measured COP and COM", layers.physics),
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
