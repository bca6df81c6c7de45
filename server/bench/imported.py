"""``gaitdeck bench``'s imported-robot section: analysing a robot imported from its URDF.

The imported robot is CHARLI-2 itself, written out as URDF (``gaitdeck urdf``) and imported
back (``gaitdeck profile import``): a closed-form robot whose analysis must cost what the
shipped profile's does, since both run the same kernels. The two are timed alternately in the
same process (medians), on the same forward_walk set, with the import's own cost.
"""

from __future__ import annotations

import statistics
import time

#: the issue's target: an imported closed-form robot within this factor of CHARLI-2's figure
TARGET_CLOSED_FORM_RATIO = 1.5


def time_imported(repeat: int) -> dict:
    from ...gait.analysis import analyze
    from ...gait.presets import get_preset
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
    analyze(params, shipped), analyze(params, imported)  # models built
    a, b = [], []
    for _ in range(repeat):  # alternating: the machine's speed drifts by more than the difference sought
        for profile, out in ((shipped, a), (imported, b)):
            t0 = time.perf_counter()
            analyze(params, profile)
            out.append(time.perf_counter() - t0)
    ma, mb = statistics.median(a), statistics.median(b)
    return {"robot": "CHARLI-2 through its own URDF", "kinematics": imported.source_file.imported.kinematics,
            "repeats": repeat, "shipped_ms": ma * 1e3, "imported_ms": mb * 1e3, "ratio": mb / ma,
            "import_ms": statistics.median(imports) * 1e3, "target_ratio": TARGET_CLOSED_FORM_RATIO,
            "met": mb / ma <= TARGET_CLOSED_FORM_RATIO, "numerical": None}


def format_imported(r: dict) -> str:
    return (f"imported robot ({r['robot']}, {r['kinematics']}): analyze forward_walk {r['imported_ms']:.3f} ms "
            f"against the shipped profile's {r['shipped_ms']:.3f} ms (medians of {r['repeats']} alternating): "
            f"{r['ratio']:.2f}x, target <= {r['target_ratio']:g}x: {'met' if r['met'] else 'MISSED'}; "
            f"the import itself {r['import_ms']:.1f} ms. Numerical-IK robot: not built yet (no numerical path)")


__all__ = ["time_imported", "format_imported", "TARGET_CLOSED_FORM_RATIO"]
