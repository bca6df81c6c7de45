"""The sinusoidal gait method (J. Han, section 4.3): parameters, presets, trajectories,
world integration and ``analyze(params, profile) -> GaitResult``.

Public names load on first use (the schema does not need pinocchio; the analysis does).
"""

from ..kinematics.lazy_exports import lazy_getattr

_EXPORTS = {
    "AnalysisOptions": "analysis_options", "GaitResult": "analysis", "GaitWarning": "checks", "Summary": "checks",
    "analyze": "analysis", "ParamsError": "errors", "GaitParams": "params", "SineTerm": "params",
    "AxisTrajectory": "params", "dump_params": "params_io", "load_params": "params_io",
    "parse_params_document": "params_io", "get_preset": "presets", "preset_names": "presets",
}
__all__ = sorted(_EXPORTS)

__getattr__ = lazy_getattr(__name__, _EXPORTS)
