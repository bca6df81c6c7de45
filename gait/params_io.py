"""Reading and writing parameter files (JSON or YAML).

A file holds either the bare parameter set or the envelope gaitdeck exports::

    {"gaitdeck": "gait-params", "schema_version": 1, "name": "...", "units": {...}, "params": {...}}

Both load the same way; a bad document raises :class:`ParamsError` naming the field.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml
from pydantic import ValidationError

from ..kinematics.documents import Limits, parse_document, quote
from .errors import ParamsError, params_error_from_validation
from .params import AXIS_UNITS, SCHEMA_VERSION, GaitParams

KIND = "gait-params"
#: a parameter file is 1-4 kB; 64 kB leaves room for comments and long descriptions
PARAMS_LIMITS = Limits(max_bytes=64 << 10, max_depth=12, max_nodes=20_000, max_aliases=50)


def parse_params_document(data) -> GaitParams:
    """Validate a parsed document (bare set or envelope)."""
    if not isinstance(data, dict):
        raise ParamsError("", f"a parameter document must be a mapping, got {type(data).__name__}")
    prefix = ""
    if "params" in data and data.get("gaitdeck") == KIND:
        version = data.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ParamsError("schema_version", f"file is schema version {quote(version)}; this gaitdeck reads version "
                                                f"{SCHEMA_VERSION}")
        data = data["params"]
        prefix = "params."
        if not isinstance(data, dict):
            raise ParamsError("params", "must be a mapping of parameter fields")
    try:
        return GaitParams.model_validate(data)
    except ValidationError as e:
        raise params_error_from_validation(e, prefix) from e


def load_document_text(text: str | bytes, fmt: str = "auto"):
    """The parsed JSON or YAML document (``fmt`` 'json', 'yaml' or 'auto') within
    :data:`PARAMS_LIMITS`, not yet validated; a document over a limit raises
    :class:`~gaitdeck.kinematics.documents.DocumentError`."""
    return parse_document(text, fmt, PARAMS_LIMITS, what="parameter file")


def parse_params_text(text: str | bytes, fmt: str = "auto") -> GaitParams:
    """Parse JSON or YAML text (``fmt`` 'json', 'yaml' or 'auto') within :data:`PARAMS_LIMITS`."""
    return parse_params_document(load_document_text(text, fmt))


def load_params(path: str | Path) -> GaitParams:
    p = Path(path)
    try:
        with p.open("rb") as f:  # never more than the limit (plus one byte, to tell it was over)
            text = f.read(PARAMS_LIMITS.max_bytes + 1)
    except OSError as e:
        raise ParamsError("", f"cannot read {p}: {e.strerror or e}") from e
    fmt = "json" if p.suffix.lower() == ".json" else ("yaml" if p.suffix.lower() in (".yaml", ".yml") else "auto")
    return parse_params_text(text, fmt)


def load_params_or_preset(arg: str, profile=None) -> GaitParams:
    """A parameter file (.json / .yaml / .yml, or any existing path) or a built-in preset name,
    as the command line takes them (a preset fitted to ``profile``, ``gait/scaled_presets.py``);
    ParamsError names the presets otherwise."""
    from .presets import get_preset, preset_names
    from .scaled_presets import fitted_preset

    if Path(arg).exists() or any(arg.endswith(s) for s in (".json", ".yaml", ".yml")):
        return load_params(arg)
    if arg in preset_names():
        return get_preset(arg) if profile is None else fitted_preset(arg, profile)
    raise ParamsError("", f"{arg!r} is neither a parameter file nor a preset (presets: {', '.join(preset_names())})")


def params_document(params: GaitParams, name: str | None = None) -> dict:
    """The export envelope: the set, its schema version and the unit of every field."""
    units = {"frequency": "Hz", "stance_width": "m", "x_offset": "m", "z_ground_offset": "m", "hip_height": "m",
             "torso_pitch": "rad"}
    for axis, unit in AXIS_UNITS.items():
        units[f"{axis}.terms[].amplitude"] = unit
        units[f"{axis}.terms[].phase"] = "rad"
        units[f"{axis}.terms[].multiple"] = "multiple of frequency"
    doc = {"gaitdeck": KIND, "schema_version": SCHEMA_VERSION}
    if name:
        doc["name"] = name
    doc["units"] = units
    doc["params"] = params.model_dump(mode="json")
    return doc


def dump_params(params: GaitParams, fmt: str = "json", name: str | None = None) -> str:
    doc = params_document(params, name)
    if fmt == "yaml":
        return yaml.safe_dump(doc, sort_keys=False)
    return json.dumps(doc, indent=2) + "\n"
