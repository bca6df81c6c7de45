"""Parameter files and saved sets around the live session: the one set of rules that the
HTTP API (``server/api/files.py``, ``presets.py``) and the dashboard's Files tab share.

- export: the live set (file name ``NAME-vVERSION.FMT``: the set's name and the session
  version) or a preset (``NAME.FMT``), as JSON / YAML (the params_io envelope) or an MCAP
  of the analysed cycle;
- read: the bytes of a JSON or YAML parameter file (bare set or envelope) into a set;
  ParamsError names the field;
- import, save as, delete: through the preset store (names, read-only built-ins) and the
  session (the live set and its name).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..gait.analysis import AnalysisOptions, analyze
from ..gait.errors import ParamsError
from ..gait.params import GaitParams
from ..gait.params_io import KIND, PARAMS_LIMITS, load_document_text, parse_params_document
from ..kinematics.documents import DocumentTooLargeError
from ..kinematics.errors import InputError
from .export import Exported, export_mcap, export_params, safe_file_stem


def store_of(ctx):
    """The preset store of the context (opened on the data directory if main did not)."""
    if ctx.store is None:
        from .store import PresetStore

        ctx.store = PresetStore(ctx.data_dir, ctx.profile)
    return ctx.store


def analysis_options(ctx, rate_hz: float | None = None) -> AnalysisOptions:
    """The session's analysis options, at another sample rate [Hz] if given."""
    base = ctx.session.options
    return base if rate_hz is None else base.model_copy(update={"sample_rate_hz": float(rate_hz)})


# --- export ------------------------------------------------------------------------------

def export_set(ctx, fmt: str, preset: str | None = None, sample_rate_hz: float | None = None) -> Exported:
    """The live set (named ``NAME-vVERSION``) or a preset (``NAME``) as a json / yaml / mcap file."""
    if preset is not None:
        params, name, version = store_of(ctx).params(preset), preset, None
    else:
        state = ctx.session.state()
        params, name, version = state.params, state.name, state.version
    if fmt == "mcap":
        return export_mcap(analyze(params, ctx.profile, analysis_options(ctx, sample_rate_hz)), name, version)
    return export_params(params, fmt, name, version)


# --- reading a file ------------------------------------------------------------------------

@dataclass(frozen=True)
class ParamsFile:
    """A parameter file read and validated."""

    params: GaitParams
    format: str  # how it was read: json, yaml or auto
    name: str  # the envelope's name, else the file's (safe as a preset name)
    description: str  # the envelope's description ('' if none)
    envelope: bool  # the file is the export envelope (not a bare set)


def format_of_filename(filename: str | None) -> str | None:
    low = (filename or "").lower()
    if low.endswith(".json"):
        return "json"
    if low.endswith((".yaml", ".yml")):
        return "yaml"
    return None


def _stem(filename: str | None) -> str | None:
    if not filename:
        return None
    base = filename.replace("\\", "/").rsplit("/", 1)[-1]
    return base.rsplit(".", 1)[0] if "." in base else base


def read_params_document(doc, fmt: str = "auto", filename: str | None = None) -> ParamsFile:
    """A parsed document (bare set or envelope) validated as a set. Its name: the envelope's,
    else the file name's stem, else "imported" (made safe as a preset name)."""
    params = parse_params_document(doc)
    envelope = doc if doc.get("gaitdeck") == KIND else {}
    name, description = envelope.get("name"), envelope.get("description")
    name = safe_file_stem(name if isinstance(name, str) else None, "") or safe_file_stem(_stem(filename), "imported")
    return ParamsFile(params, fmt, name, description if isinstance(description, str) else "", bool(envelope))


def read_params_bytes(content: bytes, fmt: str = "auto", field: str = "", filename: str | None = None) -> ParamsFile:
    """A JSON or YAML parameter file's bytes; ParamsError (the whole file: ``field``) says what is wrong."""
    if len(content) > PARAMS_LIMITS.max_bytes:
        raise DocumentTooLargeError(field, f"the file is {len(content)} bytes; at most {PARAMS_LIMITS.max_bytes} "
                                           "are read (a parameter file is a few kB)")
    if not content.strip():
        raise ParamsError(field, "the file is empty")
    try:
        text = content.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ParamsError(field, f"the file is not UTF-8 text: {e}") from e
    try:
        return read_params_document(load_document_text(text, fmt), fmt, filename)
    except RecursionError as e:
        raise ParamsError(field, "the document is nested too deeply") from e
    except InputError:  # ParamsError, or a DocumentError naming the place
        raise
    except (ValueError, TypeError) as e:  # e.g. a YAML tag PyYAML refuses in a way it does not wrap
        raise ParamsError(field, f"not a parameter file: {e}") from e


# --- the live set and the saved sets ----------------------------------------------------------

def apply_set(ctx, params: GaitParams, label: str, name: str | None = None, if_version: int | None = None):
    """Make ``params`` the live set; returns the session state after its analysis."""
    version = ctx.session.set_params(params, label, name=name, if_version=if_version)
    return ctx.session.wait_for(version)


def save_set(ctx, name: str, params: GaitParams | None = None, description: str = ""):
    """Save ``params`` as preset ``name`` (store rules: the name, read-only built-ins).
    With no params the live set is saved, and from then on it bears that name."""
    live = params is None
    saved = ctx.session.params if live else params
    info, created = store_of(ctx).save(name, saved, description)
    if live:
        ctx.session.rename(name, saved)  # unless the live set moved on meanwhile
    return info, created


def delete_set(ctx, name: str) -> None:
    store_of(ctx).delete(name)


def import_set(ctx, file: ParamsFile, *, apply: bool = False, save_as: str | None = None,
               description: str = "", label: str = "import"):
    """Save and / or apply a file's set (saving first: a refused name changes nothing live).
    Returns (saved info or None, created or None, the session state or None)."""
    info = created = state = None
    if save_as is not None:
        info, created = store_of(ctx).save(save_as, file.params, description or file.description)
    if apply:
        state = apply_set(ctx, file.params, label, name=save_as or file.name)
    return info, created, state


def field_errors(exc: Exception) -> list[dict]:
    """The ``[{field, reason}]`` of a refusal: what the API's error bodies list and the page shows."""
    from .session import VersionConflictError
    from .store import PresetUnreadableError, StoreError

    if isinstance(exc, InputError):
        return getattr(exc, "errors", None) or [exc.to_dict()]
    if isinstance(exc, PresetUnreadableError):
        return [{"field": "name", "reason": exc.reason}]
    if isinstance(exc, StoreError):
        return [{"field": "name", "reason": str(exc)}]
    if isinstance(exc, VersionConflictError):
        return [{"field": "version", "reason": str(exc)}]
    return [{"field": "", "reason": str(exc)}]
