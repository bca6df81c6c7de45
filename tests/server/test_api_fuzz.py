"""Schema-driven fuzzing of the whole HTTP API (schemathesis over the app's own OpenAPI).

Every operation gets inputs generated from the spec, valid ones (positive mode) and
invalid ones (negative mode: wrong types, out-of-range numbers, missing or extra fields,
bad names); whatever comes in, the answer must not be a 5xx, its status must be one the
spec documents, and a JSON answer must have a schema there and conform to it (so a client
generated from /openapi.json reads every answer, errors too). The app is the real one from
``server.main.build`` over a temporary data directory, driven through its ASGI transport.

The operations are driven one by one with hypothesis (``operation.as_strategy``) rather
than through schemathesis' pytest plugin, whose lazy fixture loader does not run under
pytest 9. Bounded: MAX_EXAMPLES per operation and mode, well under a minute in all.
"""

from __future__ import annotations

import json
import time

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.core.failures import FailureGroup
from schemathesis.core.transport import Response
from schemathesis.specs.openapi.checks import response_schema_conformance, status_code_conformance

from gaitdeck.server.main import build

MAX_EXAMPLES = 30
MODES = (schemathesis.GenerationMode.POSITIVE, schemathesis.GenerationMode.NEGATIVE)


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    app, ctx = build("127.0.0.1", None, str(tmp_path_factory.mktemp("fuzz-data")), dashboard=False)
    yield app, ctx
    ctx.session.close()


@pytest.fixture(scope="module")
def script_auth(served):
    """What a script sends: the served origin's Host and the token as a bearer header."""
    policy = served[1].security
    return {"Authorization": f"Bearer {policy.token}", "Host": policy.origin.split("//", 1)[1]}


@pytest.fixture(scope="module")
def api(served, script_auth):
    return schemathesis.openapi.from_asgi("/openapi.json", served[0], headers=script_auth)


CHECKS = [status_code_conformance, response_schema_conformance]


@pytest.fixture(scope="module")
def spec(served):
    return served[0].openapi()


def documented_schema(spec: dict, method: str, path: str, status: int, media_type: str) -> dict | None:
    """The schema the spec gives an answer (by its exact status, else its range such as 4XX)."""
    responses = spec["paths"][path][method.lower()]["responses"]
    entry = responses.get(str(status)) or responses.get(f"{str(status)[0]}XX") or {}
    return (entry.get("content") or {}).get(media_type, {}).get("schema")


def check_answer(spec: dict, case, response) -> None:
    """The answer is documented, and a JSON answer has its schema in the spec and conforms to it."""
    value = response.headers.get("content-type") or ""
    value = value[0] if isinstance(value, list) else value  # schemathesis' responses list a header's values
    media = value.split(";")[0].strip()
    if media == "application/json":
        assert documented_schema(spec, case.method, case.path, response.status_code, media), (
            f"{case.method} {case.path} -> {response.status_code}: no JSON schema in the spec for this answer")
    case.validate_response(response, checks=CHECKS)


def _operations():
    # The labels are fixed by the app; listing them here keeps the test ids readable and
    # makes a forgotten endpoint fail test_every_operation_is_fuzzed.
    return ["GET /api/health", "GET /api/csrf", "GET /api/profile", "GET /api/urdf", "POST /api/profile/import",
            "GET /api/params", "PUT /api/params",
            "POST /api/params/undo", "POST /api/params/redo", "POST /api/params/reset", "POST /api/analyze",
            "POST /api/ik", "GET /api/bounds", "POST /api/bounds", "GET /api/presets", "GET /api/presets/{name}", "PUT /api/presets/{name}",
            "DELETE /api/presets/{name}", "GET /api/export", "POST /api/import",
            # this app runs without the physics worker: 409 (physics off) or 422, never 5xx
            # (test_api_physics.py drives them with the worker)
            "POST /api/simulate", "GET /api/physics",
            # no robot is connected in this app: each must answer 4xx (409 not connected, 422), never 5xx
            "GET /api/robot", "POST /api/robot/push", "POST /api/robot/start", "POST /api/robot/stop",
            "POST /api/robot/estop", "POST /api/robot/reset", "POST /api/robot/disturb", "GET /api/robot/telemetry",
            "POST /api/robot/record", "GET /api/robot/recording"]


#: not fuzzed: connect opens a link to whatever URL it is given (or starts a MuJoCo bridge);
#: its bad inputs are tested in test_robot_e2e.py
NOT_FUZZED = ["POST /api/robot/connect"]


def test_every_operation_is_fuzzed(api):
    assert sorted(op.ok().label for op in api.get_all_operations()) == sorted(_operations() + NOT_FUZZED)


@pytest.mark.parametrize("mode", MODES, ids=lambda m: m.value)
@pytest.mark.parametrize("label", _operations())
def test_no_input_makes_a_server_error(api, spec, script_auth, label, mode):
    operation = next(op.ok() for op in api.get_all_operations() if op.ok().label == label)
    seen = []

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=MAX_EXAMPLES, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    def run(case):
        t0 = time.perf_counter()
        response = case.call(headers=script_auth)
        seen.append((response.status_code, time.perf_counter() - t0))
        assert response.status_code < 500, (
            f"{case.method} {case.formatted_path} -> {response.status_code}: {response.text[:400]}\n"
            f"query={case.query!r} headers={case.headers!r} media_type={case.media_type!r} "
            f"body={case.body!r}"[:3000])
        check_answer(spec, case, response)

    try:
        run()
    except Unsatisfiable:
        if mode is schemathesis.GenerationMode.NEGATIVE and not seen:
            pytest.skip(f"{label} takes no input that could be made invalid")
        raise
    assert seen, "no case was generated"
    assert not all(code in (401, 403) for code, _ in seen), "every case was refused at the door (token / Host)"


@pytest.mark.parametrize("label, change", [
    ("GET /api/health", lambda doc: {**doc, "version": "one"}),  # a field of the wrong type
    ("GET /api/health", lambda doc: {k: v for k, v in doc.items() if k != "profile"}),  # a field missing
    ("GET /api/params", lambda doc: {**doc, "params": {**doc["params"], "frequency": "fast"}}),  # nested
    ("GET /api/presets/{name}", lambda doc: {"detail": 404}),  # an error body of the wrong shape
])
def test_the_checks_catch_an_answer_off_the_spec(api, spec, script_auth, label, change):
    """The checks above can fail: the real answer passes them, the same answer changed does not."""
    operation = next(op.ok() for op in api.get_all_operations() if op.ok().label == label)
    case = operation.Case(path_parameters={"name": "no_such_preset"} if "{name}" in label else None)
    response = case.call(headers=script_auth)
    check_answer(spec, case, response)
    wrong = Response(response.status_code, headers={"content-type": ["application/json"]},
                     content=json.dumps(change(response.json())).encode(), request=response.request,
                     elapsed=response.elapsed, verify=True)
    with pytest.raises((AssertionError, FailureGroup)):
        check_answer(spec, case, wrong)
