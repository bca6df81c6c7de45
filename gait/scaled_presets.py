"""The built-in presets for any robot: CHARLI-2's sets scaled to the robot's size, then fitted.

Scaling (:func:`scaled_preset`) keeps the gait dynamically similar (Froude): every length
(the x, y, z amplitudes, stance width, hip height, x offset, ground offset) times
r = leg length / CHARLI-2's leg length, every time times sqrt(r) (the frequency over sqrt(r)),
so the LIPM's ZMP pattern (Eq. 4.5) scales by r too. Yaw amplitudes and phases are kept. A
robot whose soles are wider than similarity gives keeps CHARLI-2's gap between its feet
(scaled): the stance widens so that the soles do not overlap.

A robot of other proportions (sole, hip spacing, mass distribution, servo torques) needs more
than similarity: :func:`fitted_preset` then searches the sway amplitude and the hip height, as
the built-in sets were fitted for CHARLI-2, for the set that passes the analysis with the
largest multi-mass ZMP margin (Eq. 4.3); infeasible sets rank below every feasible one, by
their worst torque ratio. The shipped robot (CHARLI-2 itself) gets its presets unchanged.
"""

from __future__ import annotations

import copy
import math

from ..kinematics.errors import GaitdeckError
from ..kinematics.profile import RobotProfile, default_profile
from .params import GaitParams
from .presets import _PRESET_DATA, get_preset, preset_names

LENGTH_KEYS = ("stance_width", "hip_height", "x_offset", "z_ground_offset")
#: the search: sway amplitude and hip height as fractions of the scaled set's
SWAY_FACTORS = (0.6, 0.7, 0.8, 0.9, 1.0, 1.1)
HIP_FACTORS = (0.94, 0.97, 1.0, 1.03, 1.06)


def size_ratio(profile: RobotProfile) -> float:
    """r: the profile's straight-leg length over CHARLI-2's."""
    return profile.leg_length_m / default_profile().leg_length_m


def _is_reference(profile: RobotProfile) -> bool:
    ref = default_profile()
    return profile is ref or profile.source_file == ref.source_file


def scaled_preset(name: str, profile: RobotProfile, sway: float = 1.0, hip: float = 1.0) -> GaitParams:
    """The preset scaled to the profile's size (module doc); ``sway`` and ``hip`` multiply the
    scaled y amplitudes (the in-phase sway terms) and hip height."""
    get_preset(name)  # an unknown name: the presets' own error
    r = size_ratio(profile)
    doc = copy.deepcopy(_PRESET_DATA[name])
    doc["frequency"] = doc["frequency"] / math.sqrt(r)
    for axis in ("x", "y", "z"):
        for term in doc[axis]["terms"]:
            sway_term = axis == "y" and term.get("legs", doc[axis]["legs"]) == "in_phase"
            term["amplitude"] *= r * (sway if sway_term else 1.0)
    stance = doc["stance_width"]
    for key in LENGTH_KEYS:
        if key in doc:
            doc[key] *= r * (hip if key == "hip_height" else 1.0)
    # wider soles than similarity gives keep CHARLI-2's gap between the feet, scaled
    gap = r * (stance - default_profile().sole_width_m)
    doc["stance_width"] = max(doc["stance_width"], profile.sole_width_m + 2 * profile.sole_centre_of("right")[1] + gap)
    return GaitParams.model_validate(doc)


def _score(params: GaitParams, profile: RobotProfile) -> tuple:
    from .analysis import analyze

    try:
        s = analyze(params, profile).summary
    except GaitdeckError:
        return (0, -math.inf, -math.inf)
    torque = s.worst_joint_torque.get("ratio", math.inf)
    margin = s.min_zmp_margin_m if math.isfinite(s.min_zmp_margin_m) else -1.0
    return (2 if s.ok else 1 if s.feasible else 0, margin if s.feasible else -torque, margin)


def fitted_preset(name: str, profile: RobotProfile) -> GaitParams:
    """The preset for ``profile``: CHARLI-2's own, or scaled and fitted (module doc)."""
    if _is_reference(profile):
        return get_preset(name)
    key = (name, id(profile))
    hit = _FITTED.get(key)
    if hit is None or hit[0] is not profile:
        if len(_FITTED) >= 64:
            _FITTED.clear()
        hit = _FITTED[key] = (profile, _fitted(name, profile))
    return hit[1]


#: (name, id(profile)) -> (the profile, kept so its id is not reused; its fitted set)
_FITTED: dict[tuple[str, int], tuple[RobotProfile, GaitParams]] = {}


def _fitted(name: str, profile: RobotProfile) -> GaitParams:
    best, best_score = None, None
    for hip in HIP_FACTORS:
        for sway in SWAY_FACTORS:
            try:
                params = scaled_preset(name, profile, sway, hip)
            except ValueError:  # the schema's bounds (a hip height beyond its range)
                continue
            score = _score(params, profile)
            if best_score is None or score > best_score:
                best, best_score = params, score
    return best if best is not None else scaled_preset(name, profile)


def presets_for(profile: RobotProfile) -> dict[str, GaitParams]:
    return {name: fitted_preset(name, profile) for name in preset_names()}


__all__ = ["scaled_preset", "fitted_preset", "presets_for", "size_ratio"]
