"""Parameter sets several tests share: two gaits with no double support (the feet swap at
one instant), one that walks robustly in gaitdeck's MuJoCo robot and one that falls there.

One-harmonic gaits of the fidelity benchmark's kind (stride 1.5-2 s, sway ~0.1 m,
z_ground_offset 0), found by rolling out random ones (seed 0 of that generator, sets 21 and 19).
"""

from __future__ import annotations

from gaitdeck.gait.presets import get_preset


def no_double_support(frequency: float, step: float, sway: float, lift: float, hip: float) -> dict:
    doc = get_preset("march_in_place").model_dump(mode="json")
    doc.update(frequency=frequency, hip_height=hip, z_ground_offset=0.0, x_offset=0.0, stance_width=0.18)
    doc["x"] = {"legs": "anti_phase", "terms": [{"amplitude": step, "multiple": 1, "phase": 0.0}]}
    doc["y"] = {"legs": "in_phase", "terms": [{"amplitude": sway, "multiple": 1, "phase": 1.5708}]}
    doc["z"] = {"legs": "anti_phase", "terms": [{"amplitude": lift, "multiple": 1, "phase": -1.5708}]}
    return doc


WALKS = no_double_support(0.6498, 0.02214, 0.05121, 0.02162, 0.6012)  # 4.4 cm steps, 2.2 cm lift
FALLS = no_double_support(0.5109, 0.00744, 0.05349, 0.05560, 0.6076)  # a 5.6 cm lift over 2 s
