"""Where gaitdeck keeps a user's files: its folder in the XDG base directories."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

#: kind -> (environment variable, its default below the home folder), per the XDG Base Directory spec
_XDG = {"config": ("XDG_CONFIG_HOME", (".config",)), "data": ("XDG_DATA_HOME", (".local", "share"))}


def user_dir(kind: Literal["config", "data"]) -> Path:
    """gaitdeck's folder of that kind: ``$XDG_CONFIG_HOME/gaitdeck`` (default ``~/.config/gaitdeck``:
    the bridge token) or ``$XDG_DATA_HOME/gaitdeck`` (default ``~/.local/share/gaitdeck``: saved sets)."""
    variable, default = _XDG[kind]
    return Path(os.environ.get(variable) or Path.home().joinpath(*default)) / "gaitdeck"
