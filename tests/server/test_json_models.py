"""The response models made from the domain's dataclasses (server/api/json_models.py)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from pydantic import ValidationError

from gaitdeck.gait.analysis import ARRAY_FIELDS, analyze
from gaitdeck.gait.analysis_options import AnalysisOptions
from gaitdeck.gait.checks import GaitWarning, Summary
from gaitdeck.gait.jsonable import to_jsonable
from gaitdeck.gait.presets import get_preset
from gaitdeck.kinematics.profile import default_profile
from gaitdeck.server.api.analysis import CycleAnalysis
from gaitdeck.server.api.json_models import ARRAY_SHAPES, SummaryModel, WarningModel


@pytest.mark.parametrize("cls, model", [(Summary, SummaryModel), (GaitWarning, WarningModel)])
def test_a_model_names_every_field_of_its_dataclass(cls, model):
    assert list(model.model_fields) == [f.name for f in dataclasses.fields(cls)]


def test_a_float_that_is_not_finite_is_null_and_other_fields_are_refused():
    w = GaitWarning("c", "warning", "m", time_s=0.1, value=math.nan)
    assert WarningModel.model_validate(to_jsonable(w.to_dict())).value is None
    with pytest.raises(ValidationError):
        WarningModel.model_validate({**w.to_dict(), "extra": 1})
    with pytest.raises(ValidationError):
        WarningModel.model_validate({**w.to_dict(), "time_s": "soon"})


def test_the_cycle_model_takes_an_analysed_cycle_with_every_array():
    assert set(ARRAY_SHAPES) == set(ARRAY_FIELDS)
    result = analyze(get_preset("forward_walk"), default_profile(), AnalysisOptions(sample_rate_hz=20.0))
    doc = {**result.to_dict(arrays=True), "session_version": None}
    CycleAnalysis.model_validate(doc)
    with pytest.raises(ValidationError):  # an array with a dimension too few
        CycleAnalysis.model_validate({**doc, "joint_angles": doc["joint_angles"][0]})
