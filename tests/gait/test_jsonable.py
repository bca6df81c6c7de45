"""to_jsonable (gait/jsonable.py): numpy values become plain JSON types."""

import json
import math

import numpy as np

from gaitdeck.gait.jsonable import to_jsonable


def test_arrays_become_nested_lists_of_python_numbers():
    out = to_jsonable({"a": np.arange(6, dtype=np.int32).reshape(2, 3), "b": np.array([0.5, 1.5]),
                       "c": np.array([True, False])})
    assert out == {"a": [[0, 1, 2], [3, 4, 5]], "b": [0.5, 1.5], "c": [True, False]}
    assert type(out["a"][0][0]) is int and type(out["b"][0]) is float and type(out["c"][0]) is bool


def test_non_finite_floats_become_none_wherever_they_are():
    arr = np.array([[1.0, np.nan], [np.inf, -np.inf]])
    out = to_jsonable({"arr": arr, "x": float("nan"), "y": np.float32(np.inf), "z": [np.float64(2.0), (np.nan,)],
                       "scalar_array": np.array(np.nan)})
    assert out == {"arr": [[1.0, None], [None, None]], "x": None, "y": None, "z": [2.0, [None]], "scalar_array": None}
    json.dumps(out, allow_nan=False)  # strict JSON: no NaN token anywhere


def test_numpy_scalars_become_python_scalars_and_other_values_pass_through():
    out = to_jsonable([np.int64(7), np.bool_(True), np.float64(math.pi), "text", None])
    assert out == [7, True, math.pi, "text", None]
    assert [type(v) for v in out] == [int, bool, float, str, type(None)]
