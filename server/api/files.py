"""Parameter files in and out: GET /api/export (JSON, YAML or MCAP download) and
POST /api/import (a JSON or YAML parameter file, raw or uploaded)."""

from __future__ import annotations

from email import policy
from email.parser import BytesParser
from typing import Literal

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response
from pydantic import BaseModel, Field

from ...gait.errors import ParamsError
from ...gait.params import GaitParams
from ..context import AppContext
from ..files import ParamsFile, export_set, format_of_filename, import_set, read_params_bytes
from ..limits import MAX_BODY_BYTES as MAX_IMPORT_BYTES
from ..store import MAX_DESCRIPTION, NAME_PATTERN
from .analysis import MAX_RATE_HZ, MIN_RATE_HZ, RATE_DESCRIPTION
from .bodies import GAIT_PARAMS_REF, PARAMS_FILE_SCHEMA, YAML_FILE_SCHEMA
from .deps import get_ctx
from .errors import ErrorBody, PayloadTooLargeError, error_responses
from .params import LiveSet, state_doc
from .presets import PresetInfoModel

router = APIRouter(tags=["files"])
_JSON_TYPES = ("application/json",)
_YAML_TYPES = ("application/yaml", "application/x-yaml", "text/yaml", "text/x-yaml")


# --- export ------------------------------------------------------------------------------

@router.get("/export", response_class=Response, responses={
    200: {"description": "the file, as a download (Content-Disposition: attachment)",
          "content": {"application/json": {"schema": PARAMS_FILE_SCHEMA}, "application/yaml": {"schema": PARAMS_FILE_SCHEMA},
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
    scene, frames, joints, torques, balance, summary; see ``server/export.py``). File name:
    ``NAME-vVERSION.FMT`` for the session's set (its name and the session version),
    ``NAME.FMT`` for a preset."""
    out = export_set(ctx, format, preset, sample_rate_hz)
    return Response(out.content, media_type=out.media_type,
                    headers={"Content-Disposition": f'attachment; filename="{out.filename}"'})


# --- import ------------------------------------------------------------------------------

class ImportResult(BaseModel):
    params: GaitParams = Field(description="the parameter set read from the file")
    format: str = Field(description="how the file was read: json, yaml or auto (JSON or YAML)")
    applied: LiveSet | None = Field(default=None, description="the session state after making it live (like PUT /api/params)")
    saved: PresetInfoModel | None = Field(default=None, description="the saved preset's entry (like PUT /api/presets/{name})")
    created: bool | None = Field(default=None, description="whether the saved preset is new")


IMPORT_BODY = {
    "requestBody": {
        "required": True,
        "description": "a JSON or YAML parameter file (bare set or envelope): as the raw body "
                       "(application/json, application/yaml), or uploaded as the multipart field 'file' with the "
                       f"X-Gaitdeck-CSRF header (GET /api/csrf); at most {MAX_IMPORT_BYTES} bytes. text/plain and "
                       "forms are refused (415): a browser sends them cross-site without asking",
        "content": {
            "application/json": {"schema": {"anyOf": [PARAMS_FILE_SCHEMA, GAIT_PARAMS_REF]}},
            "application/yaml": {"schema": YAML_FILE_SCHEMA},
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
    by_name = format_of_filename(filename)
    if by_name:
        return by_name
    if media_type in _JSON_TYPES or media_type.endswith("+json"):
        return "json"
    if media_type in _YAML_TYPES:
        return "yaml"
    return "auto"


def _uploaded_file(body: bytes, content_type: str) -> tuple[bytes, str, str | None]:
    """The 'file' part of a multipart/form-data body (stdlib parser), its format and file name."""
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
    return payload, _format_of(media if media != "text/plain" else "", filename), filename


def read_params_file(body: bytes, content_type: str) -> ParamsFile:
    """An uploaded (multipart 'file') or raw parameter file; ParamsError names the field."""
    media = _media_type(content_type)
    if media == "multipart/form-data":
        body, fmt, filename = _uploaded_file(body, content_type)
        return read_params_bytes(body, fmt, "file", filename)
    return read_params_bytes(body, _format_of(media))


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
    file = read_params_file(*upload)
    info, created, state = import_set(ctx, file, apply=apply, save_as=save_as, description=description)
    return ImportResult(params=file.params, format=file.format,
                        saved=info.to_dict() if info is not None else None, created=created,
                        applied=state_doc(state) if state is not None else None)
