"""A ``.urdf.xacro`` expanded to URDF text without ROS: the PyPI ``xacro`` processor, with
``$(find PACKAGE)`` resolved by xacrodoc's package search (the directories above the file).

xacro evaluates ``${...}`` expressions in Python, so a xacro file is a program: only files the
user names on the command line are expanded here, never an upload from the dashboard (which
takes plain URDF). The expansion's output is held to the URDF reader's size limit.
"""

from __future__ import annotations

from pathlib import Path

from .documents import clip
from .urdf_file import MAX_BYTES, UrdfError


def is_xacro(path: str | Path) -> bool:
    return str(path).endswith(".xacro")


def expand_xacro(path: str | Path, args: dict[str, str] | None = None) -> str:
    """The URDF text of the xacro file ``path`` with ``args`` as its ``<xacro:arg>`` values.
    Raises :class:`UrdfError` with xacro's reason."""
    import xacro
    from xacrodoc import packages

    p = Path(path)
    if not p.is_file():
        raise UrdfError("", f"cannot read {p}: no such file")
    try:
        packages.walk_up_from(p)  # $(find pkg) for the packages around the file
        doc = xacro.process_file(str(p), mappings=dict(args or {}))
        text = doc.toprettyxml(indent="  ")
    except RecursionError:
        raise UrdfError("", f"xacro: {p.name}: macros nest without end") from None
    except Exception as e:  # xacro raises its own XacroException, and whatever its expressions raise
        raise UrdfError("", f"xacro: {p.name}: {type(e).__name__}: {clip(str(e), 160)}") from None
    if len(text) > MAX_BYTES:
        raise UrdfError("", f"xacro: {p.name} expands to more than {MAX_BYTES // (1024 * 1024)} MB")
    return text


__all__ = ["expand_xacro", "is_xacro"]
