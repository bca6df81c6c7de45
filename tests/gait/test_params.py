"""Parameter schema and its errors (gait/params.py, gait/errors.py, analysis.coerce_params).

Every kind of bad input must come back as a ParamsError naming the dotted field path and a
reason, from the schema directly, from coerce_params and from analyze alike.
"""

import json
import math

import pytest
from pydantic import ValidationError

from gaitdeck.gait.analysis import analyze, coerce_params
from gaitdeck.gait.errors import InputError, ParamsError, params_error_from_validation
from gaitdeck.gait.params import AMPLITUDE_BOUND, AXES, MAX_MULTIPLE, MAX_TERMS, AxisTrajectory, GaitParams, SineTerm, params_json_schema
from gaitdeck.kinematics.errors import GaitdeckError


def _doc():
    """A valid parameter document (forward walking, written out here, not read from the presets)."""
    return {
        "frequency": 0.666667,
        "x": {"legs": "anti_phase", "terms": [
            {"amplitude": 0.0641, "multiple": 1, "phase": -3.1416},
            {"amplitude": 0.0224, "multiple": 2, "phase": 0.0},
            {"amplitude": 0.0073, "multiple": 3, "phase": 3.1416},
        ]},
        "y": {"legs": "in_phase", "terms": [{"amplitude": 0.07, "multiple": 1, "phase": 1.5708}]},
        "z": {"legs": "anti_phase", "terms": [
            {"amplitude": 0.0093, "multiple": 1, "phase": -1.5708},
            {"amplitude": 0.0074, "multiple": 2, "phase": 1.5708},
        ]},
        "yaw": {"legs": "anti_phase", "terms": []},
        "stance_width": 0.18,
        "hip_height": 0.61,
        "x_offset": 0.02,
        "z_ground_offset": 0.003,
    }


def _set(path, value):
    """A mutation setting the dotted ``path`` (list indices as ints) of the document."""
    def apply(d):
        keys = path.split(".")
        cur = d
        for k in keys[:-1]:
            cur = cur[int(k)] if isinstance(cur, list) else cur[k]
        last = keys[-1]
        if isinstance(cur, list):
            cur[int(last)] = value
        else:
            cur[last] = value
    return apply


def _drop(path):
    def apply(d):
        keys = path.split(".")
        cur = d
        for k in keys[:-1]:
            cur = cur[k]
        del cur[keys[-1]]
    return apply


def _mutated(fn):
    d = _doc()
    fn(d)
    return d


# --------------------------------------------------------------------------- valid documents


def test_valid_document_round_trips():
    p = coerce_params(_doc())
    assert isinstance(p, GaitParams)
    assert p.frequency == 0.666667
    assert p.schema_version == 1
    assert p.period_s == pytest.approx(1 / 0.666667, rel=1e-15)
    assert [t.multiple for t in p.axis("x").terms] == [1, 2, 3]
    assert p.axis("y").legs == "in_phase"
    # defaults of the optional fields
    d = _doc()
    for k in ("x_offset", "z_ground_offset"):
        del d[k]
    q = coerce_params(d)
    assert q.x_offset == 0.0 and q.z_ground_offset == 0.0 and q.torso_pitch == 0.0
    # dump -> validate gives the same object, and the dump is plain JSON
    again = coerce_params(json.loads(json.dumps(p.model_dump(mode="json"))))
    assert again == p
    assert coerce_params(p) is p


def test_params_are_read_only():
    p = coerce_params(_doc())
    with pytest.raises(ValidationError):
        p.frequency = 1.0
    with pytest.raises(ValidationError):
        p.x.terms[0].amplitude = 0.0


def test_term_leg_override_defaults_to_axis():
    p = coerce_params(_doc())
    assert all(t.legs is None for a in AXES for t in p.axis(a).terms)
    d = _doc()
    d["y"]["terms"].append({"amplitude": 0.02, "multiple": 1, "phase": 0.0, "legs": "anti_phase"})
    assert coerce_params(d).y.terms[1].legs == "anti_phase"


def test_zero_amplitude_allowed_and_bounds_inclusive():
    d = _doc()
    d["z"]["terms"] = [{"amplitude": 0.0, "multiple": 1, "phase": 0.0}]
    for axis, bound in AMPLITUDE_BOUND.items():
        d[axis]["terms"] = d[axis]["terms"][:1] or [{"amplitude": 0.0, "multiple": 1, "phase": 0.0}]
        d[axis]["terms"][0]["amplitude"] = -bound
    p = coerce_params(d)
    assert p.x.terms[0].amplitude == -0.15 and p.yaw.terms[0].amplitude == -0.6
    d["frequency"] = 2.0
    d["x"]["terms"] = [{"amplitude": 0.01, "multiple": MAX_MULTIPLE, "phase": 2 * math.pi}] * MAX_TERMS
    coerce_params(d)


def test_json_schema_documents_units_and_bounds():
    schema = params_json_schema()
    props = schema["properties"]
    for name in ("frequency", "stance_width", "x_offset", "z_ground_offset", "hip_height", "torso_pitch"):
        f = props[name]
        assert f["description"]
        assert "minimum" in f and "maximum" in f
        assert f["unit"] in ("Hz", "m", "rad")
    for axis in AXES:
        assert props[axis]["description"]
    term = schema["$defs"]["SineTerm"]["properties"]
    assert term["multiple"]["minimum"] == 1 and term["multiple"]["maximum"] == MAX_MULTIPLE
    assert schema["$defs"]["AxisTrajectory"]["properties"]["terms"]["maxItems"] == MAX_TERMS


# --------------------------------------------------------------------------- errors

FINITE = "finite"

BAD_INPUTS = [
    # (id, mutation, field, words the reason must contain)
    ("nan_frequency", _set("frequency", float("nan")), "frequency", [FINITE]),
    ("inf_frequency", _set("frequency", float("inf")), "frequency", [FINITE]),
    ("nan_amplitude", _set("y.terms.0.amplitude", float("nan")), "y.terms.0.amplitude", [FINITE]),
    ("minus_inf_amplitude", _set("x.terms.1.amplitude", float("-inf")), "x.terms.1.amplitude", [FINITE]),
    ("nan_phase", _set("z.terms.1.phase", float("nan")), "z.terms.1.phase", [FINITE]),
    ("inf_hip_height", _set("hip_height", float("inf")), "hip_height", [FINITE]),
    ("frequency_5", _set("frequency", 5), "frequency", ["2"]),
    ("frequency_0", _set("frequency", 0.0), "frequency", ["0.2"]),
    ("stance_width_0", _set("stance_width", 0), "stance_width", ["0.06"]),
    ("x_offset_big", _set("x_offset", 0.5), "x_offset", ["0.1"]),
    ("phase_big", _set("x.terms.0.phase", 7.0), "x.terms.0.phase", []),
    ("string_frequency", _set("frequency", "fast"), "frequency", ["number"]),
    ("list_for_axis", _set("y", [0.07, 1, 1.5708]), "y", ["dictionary"]),
    ("list_for_term", _set("y.terms.0", [0.07, 1, 1.5708]), "y.terms.0", ["dictionary"]),
    ("object_for_terms", _set("x.terms", {"amplitude": 0.01}), "x.terms", ["list"]),
    ("unknown_field", _set("frequncy", 1.0), "frequncy", ["extra"]),
    ("unknown_term_field", _set("y.terms.0.phse", 1.0), "y.terms.0.phse", ["extra"]),
    ("multiple_0", _set("z.terms.0.multiple", 0), "z.terms.0.multiple", ["1"]),
    ("multiple_9", _set("z.terms.0.multiple", 9), "z.terms.0.multiple", ["8"]),
    ("multiple_1_5", _set("z.terms.0.multiple", 1.5), "z.terms.0.multiple", ["integer"]),
    ("seven_terms", _set("x.terms", [{"amplitude": 0.01, "multiple": 1, "phase": 0.0}] * 7), "x.terms", ["6"]),
    ("x_amplitude_over_axis_bound", _set("x.terms.0.amplitude", 0.2), "x.terms.0.amplitude", ["0.15", "x"]),
    ("third_x_term_over_bound", _set("x.terms.2.amplitude", -0.16), "x.terms.2.amplitude", ["0.15"]),
    ("y_amplitude_over_axis_bound", _set("y.terms.0.amplitude", 0.13), "y.terms.0.amplitude", ["0.12"]),
    ("z_amplitude_over_axis_bound", _set("z.terms.1.amplitude", -0.121), "z.terms.1.amplitude", ["0.12"]),
    ("yaw_amplitude_over_bound", _set("yaw.terms", [{"amplitude": 0.7, "multiple": 1, "phase": 0.0}]), "yaw.terms.0.amplitude", ["0.6"]),
    ("empty_z_terms", _set("z.terms", []), "z.terms", ["z term"]),
    ("bad_leg_relation", _set("x.legs", "sideways"), "x.legs", ["in_phase", "anti_phase"]),
    ("bad_term_leg_relation", _set("y.terms.0.legs", "both"), "y.terms.0.legs", ["in_phase"]),
    ("missing_frequency", _drop("frequency"), "frequency", ["required"]),
    ("missing_axis_legs", _drop("x.legs"), "x.legs", ["required"]),
    ("missing_axis", _drop("yaw"), "yaw", ["required"]),
    ("schema_version_2", _set("schema_version", 2), "schema_version", ["1"]),
    ("hip_height_below_bound", _set("hip_height", 0.1), "hip_height", ["0.2"]),
]


@pytest.mark.parametrize("mutate, field, words", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_names_field_and_reason(mutate, field, words):
    doc = _mutated(mutate)
    with pytest.raises(ParamsError) as info:
        coerce_params(doc)
    e = info.value
    assert isinstance(e, InputError) and isinstance(e, ValueError) and isinstance(e, GaitdeckError)
    assert e.field == field
    assert isinstance(e.reason, str) and e.reason.strip()
    low = e.reason.lower()
    for w in words:
        assert w.lower() in low, (w, e.reason)
    assert e.errors[0] == {"field": field, "reason": e.reason}
    assert field in str(e)
    assert e.to_dict() == {"field": field, "reason": e.reason, "errors": e.errors}
    json.dumps(e.to_dict(), allow_nan=False)


@pytest.mark.parametrize("case", ["nan_amplitude", "frequency_5", "string_frequency", "unknown_field",
                                  "multiple_1_5", "x_amplitude_over_axis_bound", "empty_z_terms"])
def test_analyze_raises_the_same_params_error(case):
    mutate, field = next((c[1], c[2]) for c in BAD_INPUTS if c[0] == case)
    with pytest.raises(ParamsError) as info:
        analyze(_mutated(mutate))
    assert info.value.field == field


def test_non_finite_reason_is_explicit():
    with pytest.raises(ParamsError) as info:
        coerce_params(_mutated(_set("frequency", float("nan"))))
    assert "nan" in info.value.reason.lower() and "infin" in info.value.reason.lower()


@pytest.mark.parametrize("doc", [[1, 2], "frequency: 1", None, 3.0, ("x",)], ids=["list", "str", "none", "float", "tuple"])
def test_non_mapping_document(doc):
    with pytest.raises(ParamsError) as info:
        coerce_params(doc)
    assert info.value.field == ""
    assert "mapping" in info.value.reason
    with pytest.raises(ParamsError):
        analyze(doc)


def test_every_bad_field_is_listed():
    d = _doc()
    d["frequency"] = 5
    d["stance_width"] = float("nan")
    d["x"]["terms"][0]["amplitude"] = 0.2
    d["z"]["terms"][1]["multiple"] = 9
    d["frequncy"] = 1.0
    with pytest.raises(ParamsError) as info:
        coerce_params(d)
    e = info.value
    fields = [err["field"] for err in e.errors]
    assert sorted(fields) == sorted(["frequency", "stance_width", "x.terms.0.amplitude", "z.terms.1.multiple", "frequncy"])
    assert all(err["reason"] for err in e.errors)
    assert e.field == e.errors[0]["field"] and e.reason == e.errors[0]["reason"]
    stance = next(err for err in e.errors if err["field"] == "stance_width")
    assert FINITE in stance["reason"]


def test_params_error_from_validation_prefix():
    try:
        GaitParams.model_validate(_mutated(_set("x.terms.0.amplitude", 0.2)))
    except ValidationError as ve:
        e = params_error_from_validation(ve, prefix="params.")
    assert e.field == "params.x.terms.0.amplitude"
    assert "0.15" in e.reason and not e.reason.startswith("Value error")


def test_models_refuse_unknown_fields_directly():
    with pytest.raises(ValidationError):
        SineTerm(amplitude=0.1, multiple=1, phase=0.0, frequency=1.0)
    with pytest.raises(ValidationError):
        AxisTrajectory(legs="in_phase", terms=[], extra=1)
