"""Presets: the read-only built-ins and the sets saved in the data directory.

GET /api/presets lists both (a corrupt saved file is listed as unreadable with the reason);
GET / PUT / DELETE /api/presets/{name}. Built-ins cannot be overwritten or deleted (409);
names are 1-64 of ``A-Z a-z 0-9 _ . -`` not starting with a dot (422 otherwise). PUT takes
``{params, description}`` (either may be omitted: no params saves the live set) or the exact
file ``GET /api/export?format=json|yaml`` wrote (or any parameter file, bare or envelope).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Body, Depends, Path, Response
from pydantic import BaseModel, ConfigDict, Field

from ...gait.params import GaitParams
from ..context import AppContext
from ..files import delete_set, save_set
from ..store import MAX_DESCRIPTION, NAME_PATTERN
from .bodies import GAIT_PARAMS_REF, PARAMS_FILE_SCHEMA, YAML_FILE_SCHEMA, read_set_body, schema_ref
from .deps import get_ctx, get_store
from .errors import error_responses

router = APIRouter(tags=["presets"])

NAME = Path(pattern=NAME_PATTERN, description="preset name: 1-64 of A-Z a-z 0-9 _ . - , not starting with a dot")


class PresetInfoModel(BaseModel):
    name: str
    builtin: bool = Field(description="built-in presets are read-only")
    description: str
    readable: bool = Field(description="false for a saved file that cannot be used (see error)")
    error: str | None = Field(default=None, description="why a saved file cannot be used")
    modified_s: float | None = Field(default=None, description="last save (epoch seconds) of a saved preset")


class PresetList(BaseModel):
    presets: list[PresetInfoModel]
    directory: str = Field(description="where saved presets are kept (one JSON file per set)")


class PresetDoc(PresetInfoModel):
    params: GaitParams = Field(description="the parameter set")


class PresetSave(BaseModel):
    """What to save: a parameter set (omitted: the session's current set) and a description."""

    model_config = ConfigDict(extra="forbid")

    params: GaitParams | None = Field(default=None, description="the set to save; omitted: the session's current set")
    description: str = Field(default="", max_length=MAX_DESCRIPTION, description="what the set is for")


@router.get("/presets", response_model=PresetList)
def list_presets(ctx: AppContext = Depends(get_ctx)) -> PresetList:
    """Built-in presets first, then the saved ones by name."""
    store = get_store(ctx)
    return PresetList(presets=[PresetInfoModel(**i.to_dict()) for i in store.list()], directory=str(store.directory))


@router.get("/presets/{name}", response_model=PresetDoc, responses=error_responses(404, 409, 422))
def get_preset(name: str = NAME, ctx: AppContext = Depends(get_ctx)) -> PresetDoc:
    """One preset with its parameter set."""
    p = get_store(ctx).get(name)
    return PresetDoc(**p.info.to_dict(), params=p.params)


PUT_BODY = {
    "requestBody": {
        "required": False,
        "description": "{params, description} (no params: the live set, which then bears this name), or a "
                       "parameter file exactly as GET /api/export?format=json|yaml wrote it (bare sets too)",
        "content": {
            "application/json": {"schema": {"anyOf": [
                schema_ref(PresetSave), PARAMS_FILE_SCHEMA, GAIT_PARAMS_REF]}},
            "application/yaml": {"schema": YAML_FILE_SCHEMA},
        },
    }
}


@router.put("/presets/{name}", response_model=PresetInfoModel, status_code=200, openapi_extra=PUT_BODY,
            responses={201: {"model": PresetInfoModel, "description": "created"}, **error_responses(409, 422)})
def put_preset(response: Response, name: str = NAME, body: Any = Body(default=None),
               ctx: AppContext = Depends(get_ctx)) -> PresetInfoModel:
    """Save a set under ``name`` (atomically; replaces a saved preset of that name). 201 when
    new, 200 when replaced; 409 for a built-in name."""
    got = read_set_body(body, PresetSave)
    if got.file is not None:
        params, description = got.file.params, got.file.description
    else:
        params, description = got.params, (got.wrapper.description if got.wrapper is not None else "")
    info, created = save_set(ctx, name, params, description)
    if created:
        response.status_code = 201
    return PresetInfoModel(**info.to_dict())


@router.delete("/presets/{name}", status_code=204, response_class=Response,
               responses=error_responses(404, 409, 422))
def delete_preset(name: str = NAME, ctx: AppContext = Depends(get_ctx)) -> Response:
    """Delete a saved preset (also an unreadable one); built-ins cannot be deleted (409)."""
    delete_set(ctx, name)
    return Response(status_code=204)
