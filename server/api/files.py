"""Parameter files in and out: GET /api/export (JSON, YAML or MCAP download) and
POST /api/import (a JSON or YAML parameter file, raw or uploaded)."""

from __future__ import annotations

from email import policy
from email.parser import BytesParser
from typing import Literal

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response
from pydantic import BaseModel, Field

from ...gait.analysis import analyze
from ...gait.errors import ParamsError
from ...gait.params_io import parse_params_text
from ..context import AppContext
from ..export import export_mcap, export_params
from ..store import MAX_DESCRIPTION, NAME_PATTERN
from .analysis import MAX_RATE_HZ, MIN_RATE_HZ, RATE_DESCRIPTION, analysis_options
from .deps import get_ctx, get_store
from .errors import ErrorBody, PayloadTooLargeError, error_responses
from .params import apply_params

router = APIRouter(tags=["files"])

MAX_IMPORT_BYTES = 1 << 20  # a parameter file is ~2 kB
_JSON_TYPES = ("application/json",)
_YAML_TYPES = ("application/yaml", "application/x-yaml", "text/yaml", "text/x-yaml")


# --- export ------------------------------------------------------------------------------

@router.get("/export", response_class=Response, responses={
    200: {"description": "the file, as a download (Content-Disposition: attachment)",
          "content": {"application/json": {}, "application/yaml": {"schema": {"type": "string"}},
                      "application/octet-stream": {"schema": {"type": "string", "format": "binary"}}}},
    **error_responses(404, 409, 422)})
def export(format: Literal["json", "yaml", "mcap"] = Query(default="json", description="file format"),
           preset: str | None = Query(default=None, pattern=NAME_PATTERN,
                                      description="a built-in or saved preset; omitted: the session's current set"),
           sample_rate_hz: float | None = Query(default=None, ge=MIN_RATE_HZ, le=MAX_RATE_HZ, allow_inf_nan=False,
                                                description="MCAP only: " + RATE_DESCRIPTION),
           ctx: AppContext = Depends(get_ctx)) -> Response:
    """The session's current set, or a preset, as a parameter file (json / yaml: the envelope
    with units and schema version) or as an MCAP of the whole analysed cycle (Foxglove
    scene, frames, joints, torques, balance, summary; see ``server/export.py``)."""
    if preset is not None:
        params, name = get_store(ctx).params(preset), preset
    else:
        params, name = ctx.session.params, "gaitdeck-session"
    if format == "mcap":
        out = export_mcap(analyze(params, ctx.profile, analysis_options(ctx, sample_rate_hz)), name)
    else:
        out = export_params(params, format, name)
    return Response(out.content, media_type=out.media_type,
                    headers={"Content-Disposition": f'attachment; filename="{out.filename}"'})


# --- import ------------------------------------------------------------------------------

class ImportResult(BaseModel):
    params: dict = Field(description="the parameter set read from the file")
    format: str = Field(description="how the file was read: json, yaml or auto (JSON or YAML)")
    applied: dict | None = Field(default=None, description="the session state after making it live (like PUT /api/params)")
    saved: dict | None = Field(default=None, description="the saved preset's entry (like PUT /api/presets/{name})")
    created: bool | None = Field(default=None, description="whether the saved preset is new")


IMPORT_BODY = {
    "requestBody": {
        "required": True,
        "description": "a JSON or YAML parameter file (bare set or envelope): as the raw body "
                       "(application/json, application/yaml), or uploaded as the multipart field 'file' with the "
                       f"X-Gaitdeck-CSRF header (GET /api/csrf); at most {MAX_IMPORT_BYTES} bytes. text/plain and "
                       "forms are refused (415): a browser sends them cross-site without asking",
        "content": {
            "application/json": {"schema": {"type": "object"}},
            "application/yaml": {"schema": {"type": "string"}},
            "multipart/form-data": {"schema": {"type": "object", "required": ["file"],
                                               "properties": {"file": {"type": "string", "format": "binary"}}}},
        },
    }
}


async def raw_body(request: Request) -> tuple[bytes, str]:
    """The request body (at most MAX_IMPORT_BYTES) and its content type."""
    data = bytearray()
    async for chunk in request.stream():
        data += chunk
        if len(data) > MAX_IMPORT_BYTES:
            raise PayloadTooLargeError("", f"the file is larger than {MAX_IMPORT_BYTES} bytes; a parameter file is a few kB")
    return bytes(data), request.headers.get("content-type", "")


def _media_type(content_type: str) -> str:
    return content_type.split(";", 1)[0].strip().lower()


def _format_of(media_type: str, filename: str | None = None) -> str:
    if filename:
        low = filename.lower()
        if low.endswith(".json"):
            return "json"
        if low.endswith((".yaml", ".yml")):
            return "yaml"
    if media_type in _JSON_TYPES or media_type.endswith("+json"):
        return "json"
    if media_type in _YAML_TYPES:
        return "yaml"
    return "auto"


def _uploaded_file(body: bytes, content_type: str) -> tuple[bytes, str]:
    """The 'file' part of a multipart/form-data body (stdlib parser) and its format."""
    try:
        header = f"Content-Type: {content_type}\r\nMIME-Version: 1.0\r\n\r\n".encode("ascii")
        msg = BytesParser(policy=policy.HTTP).parsebytes(header + body)
    except (UnicodeEncodeError, ValueError, TypeError, IndexError) as e:
        raise ParamsError("file", f"malformed multipart body: {e}") from e
    if not msg.is_multipart():
        raise ParamsError("file", "malformed multipart body (no parts; is the boundary right?)")
    parts = []
    try:
        for part in msg.iter_parts():
            disp_name = part.get_param("name", header="content-disposition")
            parts.append((disp_name, part))
    except Exception as e:  # the stdlib parser is lenient, but a header it cannot decode must stay a 4xx
        raise ParamsError("file", f"malformed multipart body: {e}") from e
    chosen = next((p for n, p in parts if n == "file"), None)
    if chosen is None:
        chosen = next((p for _, p in parts if p.get_filename()), None)
    if chosen is None:
        raise ParamsError("file", "no multipart field named 'file' (upload the parameter file as 'file')")
    try:
        payload = chosen.get_payload(decode=True) or b""
        filename = chosen.get_filename()
        media = chosen.get_content_type()
    except Exception as e:
        raise ParamsError("file", f"malformed multipart part: {e}") from e
    return payload, _format_of(media if media != "text/plain" else "", filename)


def read_params_file(body: bytes, content_type: str):
    """(GaitParams, format) of an uploaded or raw parameter file; ParamsError names the field."""
    media = _media_type(content_type)
    field_prefix = ""
    if media == "multipart/form-data":
        body, fmt = _uploaded_file(body, content_type)
        field_prefix = "file"
    else:
        fmt = _format_of(media)
    if not body.strip():
        raise ParamsError(field_prefix, "the file is empty")
    try:
        text = body.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ParamsError(field_prefix, f"the file is not UTF-8 text: {e}") from e
    try:
        return parse_params_text(text, fmt), fmt
    except RecursionError as e:
        raise ParamsError(field_prefix, "the document is nested too deeply") from e
    except ParamsError:
        raise
    except (ValueError, TypeError) as e:  # e.g. a YAML tag PyYAML refuses in a way it does not wrap
        raise ParamsError(field_prefix, f"not a parameter file: {e}") from e


@router.post("/import", response_model=ImportResult, openapi_extra=IMPORT_BODY,
             responses={413: {"model": ErrorBody, "description": "file too large"}, **error_responses(409, 422, 503)})
def import_file(upload: tuple[bytes, str] = Depends(raw_body),
                apply: bool = Query(default=False, description="make the set the session's live set"),
                save_as: str | None = Query(default=None, pattern=NAME_PATTERN,
                                            description="also save it as this preset (replaces a saved one)"),
                description: str = Query(default="", max_length=MAX_DESCRIPTION,
                                         description="description of the saved preset"),
                ctx: AppContext = Depends(get_ctx)) -> ImportResult:
    """Read a parameter file (JSON or YAML, bare set or the export envelope); optionally make
    it live and / or save it as a preset. A malformed file is 422 naming the field."""
    params, fmt = read_params_file(*upload)
    out = ImportResult(params=params.model_dump(mode="json"), format=fmt)
    if save_as is not None:
        info, created = get_store(ctx).save(save_as, params, description)
        out.saved, out.created = info.to_dict(), created
    if apply:
        out.applied = apply_params(ctx, params, "import")
    return out
