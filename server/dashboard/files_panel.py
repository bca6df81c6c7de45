"""The Files tab: export the live set as a download, import a parameter file by upload
(apply it, or save it under a name), save the live set as a name, delete a saved set, and
make a profile for another robot from its URDF (``server/robot_import.py``, the rule of
``POST /api/profile/import``): what was found shown, the profile offered as a download.

Every action goes through ``server/files.py``, the functions behind ``GET /api/export``,
``POST /api/import`` and ``PUT`` / ``DELETE /api/presets/{name}``: the same names, file
names, read-only built-ins and field errors. A refusal is shown in the tab in words (the
action, then each field and its reason), never only logged.

Callbacks run on viser's thread pool; the render thread calls :meth:`FilesPanel.sync` with
each drawn state (the live set's name and version, hence the export file name) and
:meth:`refresh_sources` with the preset pickers.
"""

from __future__ import annotations

import html
import logging
import threading
from typing import Callable

import viser

from ...kinematics.errors import GaitdeckError
from ..export import FORMATS, export_filename
from ..files import (ParamsFile, delete_set, export_set, field_errors, format_of_filename, import_set,
                     read_params_bytes, save_set, store_of)
from ._props import assign
from .panels import BAD, GOOD

log = logging.getLogger("gaitdeck.dashboard")
NO_SAVED = "(no saved sets)"
#: What the upload dialog offers (the browser's ``accept``): parameter files.
ACCEPT = ".yaml,.yml,.json,application/json,application/yaml,text/yaml"
#: ... and for a robot: its URDF
ACCEPT_URDF = ".urdf,.xml,application/xml,text/xml"


def _e(text) -> str:
    return html.escape(str(text))


def live_html(name: str, version: int, fmt: str) -> str:
    return (f'<div class="gd-panel gd-files-live"><p>Live set <b>{_e(name)}</b>, version {version}: '
            f'exports as <code class="gd-files-filename">{_e(export_filename(name, fmt, version))}</code></p></div>')


def done_html(text: str) -> str:
    return f'<div class="gd-panel gd-files-message" data-kind="done"><p style="color:{GOOD}">✓ {_e(text)}</p></div>'


def refusal_html(action: str, exc: Exception) -> str:
    """``action`` refused: the reason and each field with its reason (as the API lists them)."""
    rows = "".join(f"<li>{'<code>' + _e(e['field']) + '</code>: ' if e.get('field') else ''}"
                   f"{_e(str(e.get('reason', ''))[:300])}</li>" for e in field_errors(exc)[:12])
    return (f'<div class="gd-panel gd-files-message" data-kind="refused"><p><b style="color:{BAD}">✗ {_e(action)} '
            f'refused:</b></p><ul>{rows}</ul></div>')


def robot_html(filename: str, report: dict) -> str:
    """What the import of a robot's URDF found (``server/robot_import.py``'s report)."""
    legs = "".join(f"<li>{_e(side)} leg: " + ", ".join(f"{_e(role)} <code>{_e(joint)}</code>"
                                                      for role, joint in roles.items()) + "</li>"
                   for side, roles in report["legs"].items())
    links = report["links_m"]
    notes = "".join(f"<li>{_e(kind)}: {_e(item)}</li>" for kind in ("assumed", "warnings")
                    for item in report[kind][:12])
    return (f'<div class="gd-panel gd-robot-import" data-kinematics="{_e(report["kinematics"])}"><p>Read '
            f'<code>{_e(filename)}</code>: robot <b>{_e(report["robot"])}</b>, trunk link '
            f'<code>{_e(report["trunk_link"])}</code>, {report["mass_kg"]:.3f} kg; l3 {links["l3"]:.4f} m, '
            f'l4 {links["l4"]:.4f} m, l6 {links["l6"]:.4f} m; kinematics <b>{_e(report["kinematics"])}</b> '
            f'({_e(report["kinematics_reason"])}).</p><ul>{legs}{notes}</ul><p>Download the profile and run '
            f'<code>gaitdeck serve --profile {_e(report["profile_file"])}</code> (this page stays on its robot).</p>'
            '</div>')


def imported_html(filename: str, file: ParamsFile) -> str:
    return (f'<div class="gd-panel gd-files-imported"><p>Read <code>{_e(filename)}</code> ({_e(file.format)}): '
            f'a valid set named <b>{_e(file.name)}</b>. Apply it, or save it under the name below.</p></div>')


class FilesPanel:
    """The Files tab's controls (built inside the tab by the caller)."""

    def __init__(self, ctx, gui: viser.GuiApi, on_sets_changed: Callable[[], None] = lambda: None):
        self.ctx = ctx
        self._on_sets_changed = on_sets_changed
        self._lock = threading.Lock()  # one action at a time: the pending import is shared
        self._pending: tuple[str, ParamsFile] | None = None  # (file name, set) of the last good upload
        state = ctx.session.state()
        self._shown = (state.name, state.version)
        with gui.add_folder("Export"):
            self.format = gui.add_dropdown("file format", FORMATS, initial_value="yaml",
                                           hint="YAML / JSON: the parameter file (units, schema version); "
                                                "MCAP: the whole analysed cycle for Foxglove")
            self.live = gui.add_html(live_html(state.name, state.version, "yaml"))
            self.export = gui.add_button("Export live set", icon=viser.Icon.DOWNLOAD,
                                         hint="download the live set (name and session version in the file name)")
        with gui.add_folder("Import"):
            self.upload = gui.add_upload_button("Import a parameter file", icon=viser.Icon.UPLOAD, mime_type=ACCEPT,
                                                hint="a JSON or YAML parameter file (an export, or a bare set)")
            self.imported = gui.add_html("")
            self.apply = gui.add_button("Apply imported set", icon=viser.Icon.PLAYER_PLAY, disabled=True,
                                        hint="make the imported set the live set (undoable)")
            self.save_imported = gui.add_button("Save imported set as name", icon=viser.Icon.DEVICE_FLOPPY,
                                                disabled=True, hint="save the imported set under the name below")
        with gui.add_folder("Another robot"):
            self.robot_upload = gui.add_upload_button("Import a robot (URDF)", icon=viser.Icon.UPLOAD,
                                                      mime_type=ACCEPT_URDF,
                                                      hint="its URDF: the legs, masses, limits and sole found, "
                                                           "the rest marked assumed (a xacro: on the command line)")
            self.robot_report = gui.add_html("")
            self.robot_download = gui.add_button("Download robot profile", icon=viser.Icon.DOWNLOAD, disabled=True,
                                                 hint="the profile file, for gaitdeck serve --profile FILE")
        self._robot = None  # the last good robot import
        with gui.add_folder("Saved sets"):
            self.name = gui.add_text("set name", "", hint="1-64 of A-Z a-z 0-9 _ . - (not starting with a dot); "
                                                          "built-in preset names are read-only")
            self.save_live = gui.add_button("Save live set as name", icon=viser.Icon.DEVICE_FLOPPY,
                                            hint="save the live set under the name above (replaces a saved set)")
            self.saved = gui.add_dropdown("saved set", (NO_SAVED,), initial_value=NO_SAVED)
            self.delete = gui.add_button("Delete saved set", icon=viser.Icon.TRASH, color="red",
                                         hint="delete the saved set chosen above (built-ins cannot be deleted)")
        self.message = gui.add_html("")
        self.format.on_update(lambda e: self._show_live(force=True))
        self.export.on_click(lambda e: self._act(e, "Export", self._export))
        self.upload.on_upload(lambda e: self._act(e, f"Import of {e.target.value.name}", self._read_upload))
        self.apply.on_click(lambda e: self._act(e, "Apply", self._apply))
        self.robot_upload.on_upload(lambda e: self._act(e, f"Import of {e.target.value.name}", self._read_robot))
        self.robot_download.on_click(lambda e: self._act(e, "Download", self._download_robot))
        self.save_imported.on_click(lambda e: self._act(e, "Save", self._save_imported))
        self.save_live.on_click(lambda e: self._act(e, "Save", self._save_live))
        self.delete.on_click(lambda e: self._act(e, "Delete", self._delete))
        self.refresh_sources()

    # --- from the render thread -------------------------------------------------------------
    def sync(self, state) -> None:
        if (state.name, state.version) != self._shown:
            self._shown = (state.name, state.version)
            self._show_live()

    def refresh_sources(self) -> None:
        """The saved sets of the store in the delete picker."""
        try:
            names = [i.name for i in store_of(self.ctx).list() if not i.builtin]
        except Exception:  # noqa: BLE001 - an unreadable directory shows as no saved sets
            log.exception("listing the saved sets failed")
            names = []
        options = tuple(names) or (NO_SAVED,)
        if tuple(self.saved.options) != options:
            self.saved.options = options

    def _show_live(self, force: bool = False) -> None:
        name, version = self._shown
        assign(self.live, "content", live_html(name, version, self.format.value))

    # --- actions (viser's pool) ------------------------------------------------------------------
    def _act(self, event, action: str, fn) -> None:
        """Run an action from a browser; its outcome (or refusal, in words) goes to the message."""
        if event.client is None:
            return
        with self._lock:
            try:
                out = fn(event.client)
            except Exception as e:  # noqa: BLE001 - shown in the page, never raised into viser
                if not isinstance(e, (GaitdeckError, LookupError)):
                    log.exception("%s failed", action)
                self.message.content = refusal_html(action, e)
                return
            self.message.content = out

    def _export(self, client) -> str:
        out = export_set(self.ctx, self.format.value)
        client.send_file_download(out.filename, out.content, save_immediately=True)
        return done_html(f"exported {out.filename} ({len(out.content)} bytes)")

    def _read_robot(self, client) -> str:
        from ..robot_import import import_robot

        uploaded = self.robot_upload.value
        self._robot = None
        assign(self.robot_download, "disabled", True)
        assign(self.robot_report, "content", "")
        out = import_robot(uploaded.content, uploaded.name)
        self._robot = out
        self.robot_report.content = robot_html(uploaded.name, out.report)
        self.robot_download.disabled = False
        return done_html(f"read {uploaded.name}: a profile for {out.report['robot']}")

    def _download_robot(self, client) -> str:
        out = self._robot
        if out is None:
            raise LookupError("no robot imported yet: import its URDF first")
        client.send_file_download(out.filename, out.yaml_text.encode("utf-8"), save_immediately=True)
        return done_html(f"downloaded {out.filename}")

    def _read_upload(self, client) -> str:
        uploaded = self.upload.value  # viser sets it before calling back
        self._pending = None
        assign(self.apply, "disabled", True)
        assign(self.save_imported, "disabled", True)
        assign(self.imported, "content", "")
        fmt = format_of_filename(uploaded.name) or "auto"
        file = read_params_bytes(uploaded.content, fmt, "file", filename=uploaded.name)
        self._pending = (uploaded.name, file)
        self.imported.content = imported_html(uploaded.name, file)
        self.name.value = file.name
        self.apply.disabled = False
        self.save_imported.disabled = False
        return done_html(f"read {uploaded.name}")

    def _imported(self) -> tuple[str, ParamsFile]:
        if self._pending is None:
            raise LookupError("no imported file: upload a parameter file first")
        return self._pending

    def _apply(self, client) -> str:
        filename, file = self._imported()
        _, _, state = import_set(self.ctx, file, apply=True, label=f"import {filename}")
        note = "" if state.error is None else f", but it cannot be analysed: {state.error.get('message', '')}"
        return done_html(f"applied {filename}: the live set is {state.name}, version {state.version}{note}")

    def _save_imported(self, client) -> str:
        filename, file = self._imported()
        info, created, _ = import_set(self.ctx, file, save_as=self.name.value.strip())
        self._on_sets_changed()
        self.refresh_sources()
        return done_html(f"{'saved' if created else 'replaced'} {info.name} (from {filename})")

    def _save_live(self, client) -> str:
        info, created = save_set(self.ctx, self.name.value.strip())
        self._on_sets_changed()
        self.refresh_sources()
        self._shown = (self.ctx.session.name, self._shown[1])
        self._show_live()
        return done_html(f"{'saved' if created else 'replaced'} the live set as {info.name}")

    def _delete(self, client) -> str:
        name = self.saved.value
        if name == NO_SAVED:
            raise LookupError("no saved set to delete")
        delete_set(self.ctx, name)
        self._on_sets_changed()
        self.refresh_sources()
        return done_html(f"deleted the saved set {name}")
