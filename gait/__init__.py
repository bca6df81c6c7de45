"""The sinusoidal gait method (J. Han, section 4.3): parameters, presets, trajectories,
world integration and ``analyze(params, profile) -> GaitResult``.

Public names load on first use (the schema does not need pinocchio; the analysis does).
"""

from importlib import import_module

_EXPORTS = {
    "AnalysisOptions": "analysis_options", "GaitResult": "analysis", "GaitWarning": "checks", "Summary": "checks",
    "analyze": "analysis", "ParamsError": "errors", "GaitParams": "params", "SineTerm": "params",
    "AxisTrajectory": "params", "dump_params": "params_io", "load_params": "params_io",
    "parse_params_document": "params_io", "get_preset": "presets", "preset_names": "presets",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
