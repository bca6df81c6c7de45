"""Built-in parameter sets a humanoid engineer recognises (read-only).

The numbers were fitted offline: target foot paths with Fig. 4.9's timing (1.5 s stride,
0.25 s double support) projected on sums of harmonics, then the sway, hip height and
forward offset searched for the largest ZMP margin the actuators can carry. Each set is a
plain parameter document, validated by the schema like any user file.
"""

from __future__ import annotations

from .errors import ParamsError
from .params import GaitParams

PRESET_DESCRIPTIONS: dict[str, str] = {
    'march_in_place': 'Stepping on the spot: lateral sway (Eq. 4.6) and a soft foot lift, no forward motion.',
    'forward_walk': 'Forward walking at about 0.13 m/s, 1.5 s stride with 0.25 s double support (Fig. 4.9 timing); x and z shaped with harmonics so the feet move together in double support and land softly; no second y term (Fig. 5.14).',
    'turn_left': 'Walking slowly while turning left about 0.2 rad/s: a yaw term in anti-phase (Fig. 4.8).',
    'side_step_left': 'Stepping sideways to the left about 0.03 m/s: in-phase sway plus anti-phase lateral steps, with 0.3 s double supports for the single-servo ankle rolls.',
    'han_figs_4_9_to_4_11': "Shaped like Figs. 4.9-4.11: x and z from the main term plus its 2x and 4x harmonics, y with Fig. 4.10's extra 2x term. Section 5.2 drops that y term for Fig. 5.14; the analysis shows why sums limited to 1x/2x/4x leave the feet fighting in double support.",
}

_PRESET_DATA: dict[str, dict] = {
    'march_in_place': {"frequency": 0.666667, "x": {"legs": "anti_phase", "terms": []}, "y": {"legs": "in_phase", "terms": [{"amplitude": 0.075, "multiple": 1, "phase": 1.5708}]}, "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.0134, "multiple": 1, "phase": -1.5708}, {"amplitude": 0.0102, "multiple": 2, "phase": 1.5708}, {"amplitude": 0.0062, "multiple": 3, "phase": -1.5708}, {"amplitude": 0.0028, "multiple": 4, "phase": 1.5708}]}, "yaw": {"legs": "anti_phase", "terms": []}, "stance_width": 0.18, "hip_height": 0.63, "x_offset": 0.0, "z_ground_offset": 0.006},
    'forward_walk': {"frequency": 0.666667, "x": {"legs": "anti_phase", "terms": [{"amplitude": 0.0555, "multiple": 1, "phase": -3.1416}, {"amplitude": 0.0194, "multiple": 2, "phase": 0.0}, {"amplitude": 0.0063, "multiple": 3, "phase": -3.1416}, {"amplitude": 0.0008, "multiple": 4, "phase": 0.0}, {"amplitude": 0.0009, "multiple": 5, "phase": 0.0}]}, "y": {"legs": "in_phase", "terms": [{"amplitude": 0.085, "multiple": 1, "phase": 1.5708}]}, "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.0134, "multiple": 1, "phase": -1.5708}, {"amplitude": 0.0102, "multiple": 2, "phase": 1.5708}, {"amplitude": 0.0062, "multiple": 3, "phase": -1.5708}, {"amplitude": 0.0028, "multiple": 4, "phase": 1.5708}]}, "yaw": {"legs": "anti_phase", "terms": []}, "stance_width": 0.18, "hip_height": 0.59, "x_offset": 0.03, "z_ground_offset": 0.006, "torso_pitch": 0.0},
    'turn_left': {"frequency": 0.666667, "x": {"legs": "anti_phase", "terms": [{"amplitude": 0.0256, "multiple": 1, "phase": -3.1416}, {"amplitude": 0.0089, "multiple": 2, "phase": 0.0}, {"amplitude": 0.0029, "multiple": 3, "phase": 3.1416}, {"amplitude": 0.0004, "multiple": 4, "phase": -0.0}, {"amplitude": 0.0004, "multiple": 5, "phase": -0.0}]}, "y": {"legs": "in_phase", "terms": [{"amplitude": 0.075, "multiple": 1, "phase": 1.5708}]}, "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.0134, "multiple": 1, "phase": -1.5708}, {"amplitude": 0.0102, "multiple": 2, "phase": 1.5708}, {"amplitude": 0.0062, "multiple": 3, "phase": -1.5708}, {"amplitude": 0.0028, "multiple": 4, "phase": 1.5708}]}, "yaw": {"legs": "anti_phase", "terms": [{"amplitude": 0.0854, "multiple": 1, "phase": -3.1416}, {"amplitude": 0.0298, "multiple": 2, "phase": 0.0}, {"amplitude": 0.0097, "multiple": 3, "phase": 3.1416}, {"amplitude": 0.0012, "multiple": 4, "phase": -0.0}, {"amplitude": 0.0014, "multiple": 5, "phase": -0.0}]}, "stance_width": 0.18, "hip_height": 0.63, "x_offset": 0.0, "z_ground_offset": 0.006},
    'side_step_left': {"frequency": 0.666667, "x": {"legs": "anti_phase", "terms": []}, "y": {"legs": "in_phase", "terms": [{"amplitude": 0.09, "multiple": 1, "phase": 1.5708}, {"amplitude": 0.0128, "multiple": 1, "phase": -3.1416, "legs": "anti_phase"}, {"amplitude": 0.0045, "multiple": 2, "phase": 0.0, "legs": "anti_phase"}, {"amplitude": 0.0015, "multiple": 3, "phase": 3.1416, "legs": "anti_phase"}, {"amplitude": 0.0002, "multiple": 4, "phase": -0.0, "legs": "anti_phase"}, {"amplitude": 0.0002, "multiple": 5, "phase": -0.0, "legs": "anti_phase"}]}, "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.0093, "multiple": 1, "phase": -1.5708}, {"amplitude": 0.0074, "multiple": 2, "phase": 1.5708}, {"amplitude": 0.005, "multiple": 3, "phase": -1.5708}, {"amplitude": 0.0027, "multiple": 4, "phase": 1.5708}]}, "yaw": {"legs": "anti_phase", "terms": []}, "stance_width": 0.2, "hip_height": 0.63, "x_offset": 0.0, "z_ground_offset": 0.0035},
    'han_figs_4_9_to_4_11': {"frequency": 0.666667, "x": {"legs": "anti_phase", "terms": [{"amplitude": 0.0641, "multiple": 1, "phase": -3.1416}, {"amplitude": 0.0224, "multiple": 2, "phase": 0.0}, {"amplitude": 0.0009, "multiple": 4, "phase": 0.0}]}, "y": {"legs": "in_phase", "terms": [{"amplitude": 0.075, "multiple": 1, "phase": 1.5708}, {"amplitude": 0.008, "multiple": 2, "phase": 0.0}]}, "z": {"legs": "anti_phase", "terms": [{"amplitude": 0.0134, "multiple": 1, "phase": -1.5708}, {"amplitude": 0.0102, "multiple": 2, "phase": 1.5708}, {"amplitude": 0.0028, "multiple": 4, "phase": 1.5708}]}, "yaw": {"legs": "anti_phase", "terms": []}, "stance_width": 0.18, "hip_height": 0.6, "x_offset": 0.03, "z_ground_offset": -0.0},
}


def preset_names() -> list[str]:
    return list(_PRESET_DATA)


def get_preset(name: str) -> GaitParams:
    """A built-in preset by name; ParamsError lists the known names otherwise."""
    try:
        data = _PRESET_DATA[name]
    except KeyError:
        raise ParamsError("preset", f"unknown preset {name!r}; known: {', '.join(_PRESET_DATA)}") from None
    return GaitParams.model_validate(data)


def all_presets() -> dict[str, GaitParams]:
    return {name: get_preset(name) for name in _PRESET_DATA}
