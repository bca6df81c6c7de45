"""The request bodies that carry a parameter set, read one way for every endpoint.

A body that carries a set may be any of:

- nothing (or ``{}``): the endpoint's default (usually the session's live set);
- a parameter file, exactly as ``GET /api/export`` writes it or ``gaitdeck presets`` prints
  it: the envelope ``{"gaitdeck": "gait-params", "schema_version", "name", "units", "params"}``
  or a bare set, as JSON, or as YAML text (any non-JSON content type);
- the endpoint's own wrapper (``{params, description}``, ``{params, sample_rate_hz}``,
  ``{version, params, ...}``): a mapping with ``params`` but no ``gaitdeck`` kind, or one
  whose keys are all the wrapper's.

Whatever the shape, a bad body is a ParamsError naming the field (422).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from ...gait.errors import ParamsError, params_error_from_validation
from ...gait.params import GaitParams
from ...gait.params_io import KIND
from ..files import ParamsFile, read_params_bytes, read_params_document

def schema_ref(model: type[BaseModel]) -> dict:
    """An OpenAPI reference to a model's schema (registered by :func:`install_schemas`)."""
    return {"$ref": f"#/components/schemas/{model.__name__}"}


def install_schemas(app, *models: type[BaseModel]) -> None:
    """Add the models (and the models they hold) to the app's OpenAPI components: the bodies
    read by :func:`read_set_body` are untyped for FastAPI, so nothing else registers them."""
    base = app.openapi

    def openapi() -> dict:
        if app.openapi_schema is None:
            doc = base()
            components = doc.setdefault("components", {}).setdefault("schemas", {})
            for model in models:
                schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
                for name, sub in schema.pop("$defs", {}).items():
                    components.setdefault(name, sub)
                components.setdefault(model.__name__, schema)
        return app.openapi_schema

    app.openapi = openapi


GAIT_PARAMS_REF = schema_ref(GaitParams)
#: The export envelope's JSON schema (as OpenAPI shows it).
PARAMS_FILE_SCHEMA = {
    "type": "object", "title": "ParamsFile", "required": ["gaitdeck", "schema_version", "params"],
    "description": "a parameter file as GET /api/export?format=json writes it",
    "properties": {"gaitdeck": {"type": "string", "enum": [KIND]}, "schema_version": {"type": "integer"},
                   "name": {"type": "string"}, "description": {"type": "string"},
                   "units": {"type": "object", "additionalProperties": {"type": "string"}},
                   "params": GAIT_PARAMS_REF},
}
#: A YAML body: a parameter file (the envelope or a bare set), as GET /api/export?format=yaml writes it.
#: The schema is the document's, as OpenAPI has it for every media type; the wire is YAML text.
YAML_FILE_SCHEMA = {"anyOf": [PARAMS_FILE_SCHEMA, GAIT_PARAMS_REF],
                    "description": "a parameter file as GET /api/export?format=yaml writes it (or a bare set)"}


@dataclass(frozen=True)
class SetBody:
    """What a body said: a file (``file``), the endpoint's wrapper (``wrapper``), or neither (empty)."""

    file: ParamsFile | None = None
    wrapper: BaseModel | None = None

    @property
    def params(self) -> GaitParams | None:
        if self.file is not None:
            return self.file.params
        return getattr(self.wrapper, "params", None)


def read_set_body(body: Any, wrapper: type[BaseModel]) -> SetBody:
    """Dispatch a body (parsed JSON, or the raw bytes of a non-JSON body) by its shape."""
    if body is None or body == {} or body == b"":
        return SetBody()
    if isinstance(body, (bytes, bytearray)):  # application/yaml (text/plain is refused: server/security.py)
        return SetBody(file=read_params_bytes(bytes(body)))
    if not isinstance(body, dict):
        raise ParamsError("", f"the body must be a JSON object (a parameter file, a bare set or "
                              f"{{{', '.join(wrapper.model_fields)}}}), got {type(body).__name__}")
    if body.get("gaitdeck") == KIND or ("params" not in body and not set(body) <= set(wrapper.model_fields)):
        try:
            return SetBody(file=read_params_document(body, "json"))
        except RecursionError as e:
            raise ParamsError("", "the document is nested too deeply") from e
    try:
        return SetBody(wrapper=wrapper.model_validate(body))
    except ValidationError as e:
        raise params_error_from_validation(e) from e
