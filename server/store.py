"""The preset store: saved parameter sets, one JSON file per set, beside the built-ins.

Files live in ``DATA_DIR/presets/NAME.json`` and hold the params_io envelope (``gaitdeck``,
``schema_version``, ``name``, ``units``, ``params``) plus an optional ``description``, so a
saved preset is also a parameter file ``gaitdeck analyze`` reads.

- Writes are atomic: a temp file in the same directory (``.NAME.json.*.tmp``), fsync,
  ``os.replace``, fsync of the directory. A crash mid-save leaves the old file or the new
  one, never a broken one; a temp file left behind is never listed (names cannot start with
  a dot) and is removed the next time the store opens, unless a save is under way then.
- Built-in presets (``gait.presets``) are listed with the saved ones and are read-only.
- A file of an older schema version loads if a migration to the current version exists
  (``MIGRATIONS``), else it is refused with a message naming the file and its version.
- A corrupt or unreadable file is listed as unreadable with the reason; it never crashes
  the listing, and it can be overwritten or deleted.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..gait.errors import ParamsError
from ..gait.params import SCHEMA_VERSION, GaitParams
from ..gait.params_io import KIND, parse_params_document, params_document
from ..gait.presets import PRESET_DESCRIPTIONS, get_preset, preset_names
from ..gait.scaled_presets import fitted_preset
from ..kinematics.errors import GaitdeckError, InputError

#: A preset name: letters, digits, ``_ . -``, 1-64 characters, not starting with a dot
#: (so no ``..``, no hidden files, no path separators: the name is the file's stem).
NAME_PATTERN = r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$"
_NAME_RE = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}")  # used with fullmatch: Python's $ allows a final newline
MAX_DESCRIPTION = 500
MAX_FILE_BYTES = 1 << 20  # a saved set is ~2 kB; anything this big is not ours
TEMP_SUFFIX = ".tmp"
WRITERS_LOCK = ".writers.lock"
STALE_TEMP_S = 600.0  # with a save under way elsewhere, temp files older than this are a crash's

#: Migrations of a stored document, keyed by the version they upgrade *from*: each takes the
#: whole envelope of version v and returns the envelope of version v + 1. None exist yet
#: (schema version 1 is the first); an older file with no path to the current version is refused.
MIGRATIONS: dict[int, Callable[[dict], dict]] = {}


class StoreError(GaitdeckError):
    """Base of the preset store's errors (each names the preset)."""

    def __init__(self, name: str, message: str):
        self.name = name
        super().__init__(message)


class PresetNotFoundError(StoreError):
    """No built-in and no saved preset has this name."""


class ReadOnlyPresetError(StoreError):
    """Built-in presets cannot be overwritten or deleted."""


class PresetUnreadableError(StoreError):
    """The saved file exists but cannot be used (corrupt, wrong or unknown schema version)."""

    def __init__(self, name: str, path: Path, reason: str):
        self.path = path
        self.reason = reason
        super().__init__(name, f"preset {name!r} ({path}) is unreadable: {reason}")


class PresetNameError(InputError):
    """A preset name outside the safe pattern."""


def check_name(name) -> str:
    """The name if it is a safe preset name, else :class:`PresetNameError`."""
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        shown = name if isinstance(name, str) and len(name) <= 80 else (repr(name)[:80] + "...")
        raise PresetNameError("name", f"invalid preset name {shown!r}: use 1-64 of A-Z a-z 0-9 _ . - "
                                      "(not starting with a dot)")
    return name


@dataclass(frozen=True)
class PresetInfo:
    """One entry of the listing."""

    name: str
    builtin: bool
    description: str
    readable: bool = True
    error: str | None = None  # why a saved file cannot be used
    modified_s: float | None = None  # file mtime (epoch seconds) of a saved preset

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Preset:
    info: PresetInfo
    params: GaitParams


def migrate_document(doc: dict, source: str = "") -> dict:
    """Upgrade an envelope to ``SCHEMA_VERSION`` through ``MIGRATIONS`` (ParamsError if impossible)."""
    where = f"{source}: " if source else ""
    version = doc.get("schema_version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise ParamsError("schema_version", f"{where}schema_version {version!r} is not an integer version")
    if version > SCHEMA_VERSION:
        raise ParamsError("schema_version", f"{where}schema version {version} was written by a newer gaitdeck; "
                                            f"this one reads up to version {SCHEMA_VERSION}")
    while version < SCHEMA_VERSION:
        step = MIGRATIONS.get(version)
        if step is None:
            raise ParamsError("schema_version", f"{where}schema version {version} is older than {SCHEMA_VERSION} "
                                                f"and no migration from version {version} exists")
        doc = step(dict(doc))
        new = doc.get("schema_version")
        if new != version + 1:  # a migration must advance the version by exactly one
            raise ParamsError("schema_version", f"{where}the migration from version {version} produced version {new!r}")
        version = new
    return doc


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # some file systems / platforms cannot open a directory; the replace is still atomic
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def _writers_lock(directory: Path, exclusive: bool):
    """The directory's writer lock (``.writers.lock``, flock): every save holds it shared for
    its temp file's life; the clean-up at start takes it exclusive without waiting, so it
    removes temp files only when no process, this one or another, is in the middle of a save.
    A killed process's lock goes with it. Yields whether the lock was taken."""
    try:
        fd = os.open(directory / WRITERS_LOCK, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError:
        yield False
        return
    try:
        try:
            fcntl.flock(fd, (fcntl.LOCK_EX | fcntl.LOCK_NB) if exclusive else fcntl.LOCK_SH)
        except OSError:
            yield False
            return
        yield True
    finally:
        os.close(fd)


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so a crash leaves the old file or the new one, never a mix."""
    path = Path(path)
    with _writers_lock(path.parent, exclusive=False):
        _write_replace(path, text)
    _fsync_dir(path.parent)


def _write_replace(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


class PresetStore:
    """Saved presets in ``data_dir/presets`` and the read-only built-ins."""

    def __init__(self, data_dir: str | Path, profile=None):
        self.data_dir = Path(data_dir)
        self.profile = profile  # the built-ins are fitted to it (gait/scaled_presets.py); None: CHARLI-2
        self.directory = self.data_dir / "presets"
        self._lock = threading.Lock()
        self._remove_stale_temp_files()

    # --- paths ---------------------------------------------------------------------------
    def path_of(self, name: str) -> Path:
        return self.directory / f"{check_name(name)}.json"

    @staticmethod
    def is_builtin(name: str) -> bool:
        return name in PRESET_DESCRIPTIONS

    def _saved_names(self) -> list[str]:
        try:
            entries = list(os.scandir(self.directory))
        except FileNotFoundError:
            return []
        except OSError:
            return []
        names = []
        for e in entries:
            if e.name.endswith(".json") and _NAME_RE.fullmatch(e.name[:-5]):
                try:
                    if e.is_file():
                        names.append(e.name[:-5])
                except OSError:
                    continue
        return sorted(names)

    def _remove_stale_temp_files(self) -> None:
        """Temp files of saves that were killed: every one when no save is under way anywhere
        (the writer lock is free), else only those older than STALE_TEMP_S."""
        try:
            entries = [e for e in os.scandir(self.directory) if e.name.startswith(".") and e.name.endswith(TEMP_SUFFIX)]
        except OSError:
            return
        if not entries:
            return
        with _writers_lock(self.directory, exclusive=True) as alone:
            now = time.time()
            for e in entries:
                try:
                    if alone or now - e.stat().st_mtime > STALE_TEMP_S:
                        os.unlink(e.path)
                except OSError:
                    pass

    # --- reading -------------------------------------------------------------------------
    def _read_saved(self, name: str) -> Preset:
        path = self.path_of(name)
        try:
            st = path.stat()
            if st.st_size > MAX_FILE_BYTES:
                raise PresetUnreadableError(name, path, f"the file is {st.st_size} bytes, more than a parameter set can be")
            raw = path.read_bytes()
        except FileNotFoundError:
            raise PresetNotFoundError(name, f"no preset named {name!r}") from None
        except IsADirectoryError:
            raise PresetUnreadableError(name, path, "it is a directory") from None
        except OSError as e:
            raise PresetUnreadableError(name, path, f"cannot read it: {e.strerror or e}") from e
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise PresetUnreadableError(name, path, f"not valid JSON: {e}") from e
        if not isinstance(doc, dict) or doc.get("gaitdeck") != KIND or "params" not in doc:
            raise PresetUnreadableError(name, path, f"not a gaitdeck parameter file (expected \"gaitdeck\": \"{KIND}\" "
                                                    "with \"schema_version\" and \"params\")")
        try:
            doc = migrate_document(doc)
            params = parse_params_document(doc)
        except InputError as e:
            raise PresetUnreadableError(name, path, str(e)) from e
        except Exception as e:  # a broken migration or an odd document must not crash the store
            raise PresetUnreadableError(name, path, f"{type(e).__name__}: {e}") from e
        desc = doc.get("description")
        info = PresetInfo(name=name, builtin=False, description=desc if isinstance(desc, str) else "",
                          modified_s=st.st_mtime)
        return Preset(info=info, params=params)

    def get(self, name: str) -> Preset:
        """A built-in or saved preset; PresetNotFoundError, PresetUnreadableError, PresetNameError."""
        check_name(name)
        if self.is_builtin(name):
            params = get_preset(name) if self.profile is None else fitted_preset(name, self.profile)
            return Preset(PresetInfo(name=name, builtin=True, description=PRESET_DESCRIPTIONS[name]), params)
        return self._read_saved(name)

    def params(self, name: str) -> GaitParams:
        return self.get(name).params

    def names(self) -> list[str]:
        """Names of the saved presets that can be loaded (not the built-ins, not broken files)."""
        return [i.name for i in self.list() if not i.builtin and i.readable]

    def list(self) -> list[PresetInfo]:
        """Built-ins first (in their order), then the saved files by name; broken files are
        listed with ``readable=False`` and the reason."""
        out = [PresetInfo(name=n, builtin=True, description=PRESET_DESCRIPTIONS[n]) for n in preset_names()]
        for name in self._saved_names():
            if self.is_builtin(name):
                out.append(PresetInfo(name=name, builtin=False, description="", readable=False,
                                      error=f"{self.path_of(name)} is shadowed by the built-in preset of that name; "
                                            "rename the file"))
                continue
            try:
                out.append(self._read_saved(name).info)
            except PresetUnreadableError as e:
                out.append(PresetInfo(name=name, builtin=False, description="", readable=False, error=e.reason))
            except PresetNotFoundError:  # deleted between the scan and the read
                continue
        return out

    # --- writing -------------------------------------------------------------------------
    def save(self, name: str, params: GaitParams, description: str = "") -> tuple[PresetInfo, bool]:
        """Save (create or replace) a preset atomically; returns its info and whether it is new."""
        check_name(name)
        if self.is_builtin(name):
            raise ReadOnlyPresetError(name, f"{name!r} is a built-in preset and read-only; save under another name")
        if not isinstance(params, GaitParams):
            raise TypeError("params must be a GaitParams")
        description = description or ""
        if len(description) > MAX_DESCRIPTION:
            raise InputError("description", f"at most {MAX_DESCRIPTION} characters, got {len(description)}")
        doc = params_document(params, name)
        if description:
            doc["description"] = description
        text = json.dumps(doc, indent=2) + "\n"
        path = self.path_of(name)
        with self._lock:
            if not self.directory.is_dir():
                self.directory.mkdir(parents=True, exist_ok=True)
                _fsync_dir(self.directory.parent)  # the new directory's entry survives a crash too
            created = not path.exists()
            atomic_write_text(path, text)
            mtime = path.stat().st_mtime
        return PresetInfo(name=name, builtin=False, description=description, modified_s=mtime), created

    def delete(self, name: str) -> None:
        check_name(name)
        if self.is_builtin(name):
            raise ReadOnlyPresetError(name, f"{name!r} is a built-in preset and cannot be deleted")
        path = self.path_of(name)
        with self._lock:
            try:
                path.unlink()
            except FileNotFoundError:
                raise PresetNotFoundError(name, f"no saved preset named {name!r}") from None
            except IsADirectoryError:
                raise PresetUnreadableError(name, path, "it is a directory; remove it by hand") from None
            _fsync_dir(self.directory)
