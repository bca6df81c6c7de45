"""Schema-driven fuzzing of the whole HTTP API (schemathesis over the app's own OpenAPI).

Every operation gets inputs generated from the spec, valid ones (positive mode) and
invalid ones (negative mode: wrong types, out-of-range numbers, missing or extra fields,
bad names); whatever comes in, the answer must not be a 5xx. The app is the real one from
``server.main.build`` over a temporary data directory, driven through its ASGI transport.

The operations are driven one by one with hypothesis (``operation.as_strategy``) rather
than through schemathesis' pytest plugin, whose lazy fixture loader does not run under
pytest 9. Bounded: MAX_EXAMPLES per operation and mode, well under a minute in all.
"""

from __future__ import annotations

import time

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable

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


def _operations():
    # The labels are fixed by the app; listing them here keeps the test ids readable and
    # makes a forgotten endpoint fail test_every_operation_is_fuzzed.
    return ["GET /api/health", "GET /api/csrf", "GET /api/profile", "GET /api/urdf", "GET /api/params", "PUT /api/params",
            "POST /api/params/undo", "POST /api/params/redo", "POST /api/params/reset", "POST /api/analyze",
            "POST /api/ik", "GET /api/bounds", "POST /api/bounds", "GET /api/presets", "GET /api/presets/{name}", "PUT /api/presets/{name}",
            "DELETE /api/presets/{name}", "GET /api/export", "POST /api/import",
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
def test_no_input_makes_a_server_error(api, script_auth, label, mode):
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

    try:
        run()
    except Unsatisfiable:
        if mode is schemathesis.GenerationMode.NEGATIVE and not seen:
            pytest.skip(f"{label} takes no input that could be made invalid")
        raise
    assert seen, "no case was generated"
    assert not all(code in (401, 403) for code, _ in seen), "every case was refused at the door (token / Host)"
