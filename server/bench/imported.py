"""``gaitdeck bench``'s imported-robot section: analysing a robot imported from its URDF.

Two imported robots, both CHARLI-2 written out as URDF (``gaitdeck urdf``) and imported back
(``gaitdeck profile import``):

* as it is: a closed-form robot, whose analysis must cost what the shipped profile's does
  (the same kernels);
* with its hip roll axes moved 2 cm down (the hip pitch axes kept): the hip axes no longer
  meet, so the leg takes the numerical IK (``kinematics/leg_ik_numerical.py``).

Each is timed alternately with the shipped profile in the same process (medians), on
forward_walk fitted to it (``gait/scaled_presets.py``; the shipped robot's own set for the
first), with the import's own cost.
"""

from __future__ import annotations

import statistics
import time

#: the issue's targets: an imported robot's analysis within these factors of CHARLI-2's figure
TARGET_CLOSED_FORM_RATIO = 1.5
TARGET_NUMERICAL_RATIO = 10.0
#: the numerical robot: CHARLI-2's hip roll axes this far below the hip's other two [m]
ROLL_DROP_M = 0.02


def hip_roll_dropped(urdf: str, drop_m: float = ROLL_DROP_M) -> str:
    """CHARLI-2's URDF with each hip roll joint ``drop_m`` lower and its hip pitch joint as
    much higher (the pitch axis, the thigh and everything below stay where they were)."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(urdf)
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        shift = -drop_m if name.endswith("_hip_roll") else drop_m if name.endswith("_hip_pitch") else 0.0
        if shift:
            origin = joint.find("origin")
            x, y, z = (float(v) for v in origin.get("xyz").split())
            origin.set("xyz", f"{x!r} {y!r} {z + shift!r}")
    return ET.tostring(root, encoding="unicode")


def _alternating(params_a, profile_a, params_b, profile_b, repeat: int) -> tuple[float, float]:
    from ...gait.analysis import analyze

    analyze(params_a, profile_a), analyze(params_b, profile_b)  # models built
    a, b = [], []
    for _ in range(repeat):  # alternating: the machine's speed drifts by more than the difference sought
        for params, profile, out in ((params_a, profile_a, a), (params_b, profile_b, b)):
            t0 = time.perf_counter()
            analyze(params, profile)
            out.append(time.perf_counter() - t0)
    return statistics.median(a), statistics.median(b)


def time_imported(repeat: int) -> dict:
    from ...gait.presets import get_preset
    from ...gait.scaled_presets import fitted_preset
    from ...kinematics.profile import default_profile, profile_from_dict
    from ...kinematics.robot_model import urdf_from_profile
    from ...kinematics.urdf_import import import_urdf

    shipped = default_profile()
    text = urdf_from_profile(shipped)
    imports = []
    for _ in range(max(3, repeat // 10)):
        t0 = time.perf_counter()
        imported = profile_from_dict(import_urdf(text, "charli2.urdf").document)
        imports.append(time.perf_counter() - t0)
    params = get_preset("forward_walk")
    ma, mb = _alternating(params, shipped, params, imported, repeat)
    out = {"robot": "CHARLI-2 through its own URDF", "kinematics": imported.source_file.imported.kinematics,
           "repeats": repeat, "shipped_ms": ma * 1e3, "imported_ms": mb * 1e3, "ratio": mb / ma,
           "import_ms": statistics.median(imports) * 1e3, "target_ratio": TARGET_CLOSED_FORM_RATIO,
           "met": mb / ma <= TARGET_CLOSED_FORM_RATIO}
    numeric = profile_from_dict(import_urdf(hip_roll_dropped(text), "charli2_roll_dropped.urdf").document)
    fitted = fitted_preset("forward_walk", numeric)
    ma, mn = _alternating(params, shipped, fitted, numeric, repeat)
    out["numerical"] = {"robot": f"CHARLI-2 with its hip roll axes {ROLL_DROP_M * 100:g} cm lower",
                        "kinematics": numeric.source_file.imported.kinematics, "shipped_ms": ma * 1e3,
                        "imported_ms": mn * 1e3, "ratio": mn / ma, "target_ratio": TARGET_NUMERICAL_RATIO,
                        "met": mn / ma <= TARGET_NUMERICAL_RATIO}
    return out


def format_imported(r: dict) -> str:
    lines = [f"imported robot ({r['robot']}, {r['kinematics']}): analyze forward_walk {r['imported_ms']:.3f} ms "
             f"against the shipped profile's {r['shipped_ms']:.3f} ms (medians of {r['repeats']} alternating): "
             f"{r['ratio']:.2f}x, target <= {r['target_ratio']:g}x: {'met' if r['met'] else 'MISSED'}; "
             f"the import itself {r['import_ms']:.1f} ms"]
    n = r.get("numerical")
    if n:
        lines.append(f"imported robot ({n['robot']}, {n['kinematics']}): {n['imported_ms']:.3f} ms against "
                     f"{n['shipped_ms']:.3f} ms: {n['ratio']:.2f}x, target <= {n['target_ratio']:g}x: "
                     f"{'met' if n['met'] else 'MISSED'}")
    return "\n".join(lines)


__all__ = ["time_imported", "format_imported", "hip_roll_dropped", "TARGET_CLOSED_FORM_RATIO", "TARGET_NUMERICAL_RATIO"]
