"""The sinusoidal gait method (J. Han, section 4.3): parameters, presets, trajectories,
world integration and ``analyze(params, profile) -> GaitResult``."""

from .analysis import AnalysisOptions, GaitResult, GaitWarning, Summary, analyze
from .errors import ParamsError
from .params import GaitParams, SineTerm, AxisTrajectory
from .params_io import dump_params, load_params, parse_params_document
from .presets import get_preset, preset_names

__all__ = [
    "AnalysisOptions", "AxisTrajectory", "GaitParams", "GaitResult", "GaitWarning", "ParamsError", "SineTerm",
    "Summary", "analyze", "dump_params", "get_preset", "load_params", "parse_params_document", "preset_names",
]
