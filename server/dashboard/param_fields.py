"""The parameter GUI's number fields, read from the schema, and the fine sliders' window.

Every number field of :class:`GaitParams` is a :class:`FieldSpec`: bounds, step and unit come
from ``GaitParams.model_json_schema()`` (the per-axis amplitude bound from
``AMPLITUDE_BOUND``), the description becomes the hover hint. A fine slider spans a window of
its range around its value (:func:`slider_window`), which follows the value
(:func:`needs_recentre`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ...gait.params import AMPLITUDE_BOUND, AXIS_UNITS, GaitParams

#: A drag held this long within EDGE_FRACTION of a window edge moves the window [s].
RECENTRE_QUIET_S = 0.6
EDGE_FRACTION = 0.1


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


def to_gui(spec: FieldSpec, value: float) -> float | int:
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
