"""The ``gaitdeck`` command line: exit codes, human and JSON output, presets, URDF.

The commands run in-process through ``main(argv)`` (the same code the console script
calls) and once as a real subprocess, so the installed entry point is covered too.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from gaitdeck.gait.analysis import analyze
from gaitdeck.gait.params_io import load_params, parse_params_document
from gaitdeck.gait.presets import get_preset, preset_names
from gaitdeck.server.cli import EXIT_BAD_INPUT, EXIT_NOT_OK, EXIT_OK, main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_analyses_with_the_right_exit_code(capsys, name):
    code, out, _ = run(capsys, "analyze", name)
    ok = analyze(get_preset(name)).summary.ok
    assert code == (EXIT_OK if ok else EXIT_NOT_OK)
    assert out.startswith("gaitdeck analysis, profile CHARLI-2: " + ("OK" if ok else "NOT OK"))
    for heading in ("ZMP margin", "worst torque", "Table 7.1 layout", "total"):
        assert heading in out


def test_not_ok_prints_the_reasons(capsys):
    code, out, _ = run(capsys, "analyze", "han_figs_4_9_to_4_11")
    assert code == EXIT_NOT_OK
    assert "[error] double_support_conflict" in out and "legs fight" in out


def test_json_output_is_the_full_result(capsys):
    code, out, _ = run(capsys, "analyze", "forward_walk", "--json")
    assert code == EXIT_OK
    data = json.loads(out)
    ref = analyze(get_preset("forward_walk"))
    np.testing.assert_allclose(np.array(data["joint_angles"]), ref.joint_angles, atol=1e-12)
    assert data["summary"]["ok"] is True
    assert len(data["time_s"]) == ref.summary.samples
    assert {"zmp_lipm", "zmp_multimass", "margin_multimass", "joint_torques", "footprints", "energy"} <= set(data)


def test_parameter_files_json_and_yaml_round_trip(capsys, tmp_path):
    for fmt in ("json", "yaml"):
        code, text, _ = run(capsys, "presets", "turn_left", "--format", fmt)
        assert code == EXIT_OK
        path = tmp_path / f"turn.{fmt}"
        path.write_text(text)
        assert load_params(path) == get_preset("turn_left")
        code, out, _ = run(capsys, "analyze", str(path))
        assert code == EXIT_OK and "OK: stable and feasible" in out
    doc = yaml.safe_load(text)
    assert doc["units"]["yaw.terms[].amplitude"] == "rad" and doc["schema_version"] == 1


@pytest.mark.parametrize("content, field", [
    ('{"frequency": "fast"}', "frequency"),
    ("frequency: [1, 2\n", ""),  # malformed YAML
    ("- just\n- a list\n", ""),
    ('{"gaitdeck": "gait-params", "schema_version": 99, "params": {}}', "schema_version"),
])
def test_bad_files_exit_2_naming_the_field(capsys, tmp_path, content, field):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    code, out, err = run(capsys, "analyze", str(path))
    assert code == EXIT_BAD_INPUT and out == ""
    assert err.startswith("gaitdeck: bad input: ")
    if field:
        assert f"{field}:" in err


def test_bad_values_exit_2_with_field_path(capsys, tmp_path):
    doc = get_preset("forward_walk").model_dump(mode="json")
    doc["x"]["terms"][0]["amplitude"] = 0.2
    doc["frequency"] = float("nan")
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))  # json writes NaN; the schema refuses it
    code, _, err = run(capsys, "analyze", str(path))
    assert code == EXIT_BAD_INPUT
    assert "frequency" in err and "finite" in err


def test_a_bad_file_lists_every_error_not_only_the_first(capsys, tmp_path):
    """The same list the API's 422 gives: each field with its reason, on a line of its own."""
    doc = get_preset("forward_walk").model_dump(mode="json")
    doc["x"]["terms"][0]["amplitude"] = 0.2
    doc["frequency"] = 9.0
    doc["bogus"] = 1
    del doc["stance_width"]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    code, _, err = run(capsys, "analyze", str(path))
    assert code == EXIT_BAD_INPUT
    lines = err.strip().splitlines()
    assert lines[0] == "gaitdeck: bad input: 4 problems:"
    fields = sorted(line.strip().split(":", 1)[0] for line in lines[1:])
    assert fields == ["bogus", "frequency", "stance_width", "x.terms.0.amplitude"]
    assert "  x.terms.0.amplitude: 0.2 m exceeds the x bound of 0.15" in lines


def test_missing_file_and_unknown_preset_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "analyze", str(tmp_path / "nope.json"))
    assert code == EXIT_BAD_INPUT and "cannot read" in err
    code, _, err = run(capsys, "analyze", "moonwalk")
    assert code == EXIT_BAD_INPUT and "forward_walk" in err  # lists the known presets
    code, _, err = run(capsys, "presets", "moonwalk")
    assert code == EXIT_BAD_INPUT and "unknown preset" in err


def test_bad_profile_and_rate_exit_2(capsys, tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text("schema_version: 1\nname: x\n")
    code, _, err = run(capsys, "analyze", "forward_walk", "--profile", str(bad))
    assert code == EXIT_BAD_INPUT and "dh" in err
    code, _, err = run(capsys, "analyze", "forward_walk", "--rate", "1")
    assert err.strip() == "gaitdeck: bad input: --rate: Input should be greater than or equal to 10"


def test_unreachable_pose_exits_1_with_leg_time_and_deficit(capsys, tmp_path):
    doc = get_preset("march_in_place").model_dump(mode="json")
    doc["hip_height"] = 0.675  # nearly straight legs...
    doc["z"]["terms"] = [{"amplitude": 0.12, "multiple": 1, "phase": 0.0}]  # ...and a big lift
    doc["z_ground_offset"] = 0.0
    doc["x"]["terms"] = [{"amplitude": 0.15, "multiple": 1, "phase": 0.0}]
    path = tmp_path / "far.json"
    path.write_text(json.dumps(doc))
    code, out, _ = run(capsys, "analyze", str(path))
    assert code == EXIT_NOT_OK
    assert "unreachable" in out and " mm" in out and "t = " in out
    code, out, _ = run(capsys, "analyze", str(path), "--json")
    data = json.loads(out)
    assert data["error"] == "unreachable_pose" and data["leg"] in ("right", "left") and data["deficit_m"] > 0


def test_presets_list_and_urdf(capsys, tmp_path):
    code, out, _ = run(capsys, "presets")
    assert code == EXIT_OK
    assert [line.split()[0] for line in out.splitlines()] == preset_names()
    import pinocchio as pin

    target = tmp_path / "charli2.urdf"
    code, _, _ = run(capsys, "urdf", "-o", str(target))
    assert code == EXIT_OK
    model = pin.buildModelFromUrdf(str(target))
    assert model.nq == 12 and abs(sum(i.mass for i in model.inertias) - 12.139) < 1e-9


def test_installed_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "gaitdeck.server.cli", "analyze", "march_in_place"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "OK: stable and feasible" in proc.stdout
    assert parse_params_document(get_preset("march_in_place").model_dump(mode="json")) == get_preset("march_in_place")


def test_physics_walks_the_set_and_the_exit_code_is_the_gate(capsys):
    code, out, _ = run(capsys, "analyze", "march_in_place", "--physics", "--walk", "4")
    assert "Physics (the bridge's MuJoCo robot, from stand through the entry):" in out
    assert "COP vs ZMP" in out and "disturbances     survives" in out and "Bridge gate (physics):" in out
    accepted = "Bridge gate (physics): ACCEPTED" in out
    assert code == (EXIT_OK if accepted else EXIT_NOT_OK)


def test_physics_refuses_what_physics_cannot_excuse(capsys):
    code, out, _ = run(capsys, "analyze", "han_figs_4_9_to_4_11", "--physics", "--walk", "4", "--json")
    doc = json.loads(out)["physics"]
    assert code == EXIT_NOT_OK and doc["gate"]["accepted"] is False
    assert any("legs fight" in r for r in doc["gate"]["reasons"])  # double-support conflict: not excusable
    assert doc["verdict"]["value"] in ("walks_robustly", "marginal", "falls")
    assert doc["robustness"]["total"] == 11


@pytest.mark.parametrize("walk", ["0", "-1", "nan", "1000"])
def test_a_bad_walk_time_is_refused_by_name(capsys, walk):
    code, _, err = run(capsys, "analyze", "forward_walk", "--physics", "--walk", walk)
    assert code == EXIT_BAD_INPUT and "--walk" in err


def test_profile_import_writes_a_profile_that_loads_and_reports_the_legs(capsys, tmp_path):
    from gaitdeck.kinematics.profile import load_profile

    from ..kinematics.urdf_robots import Variant, humanoid_urdf

    urdf = tmp_path / "bot.urdf"
    urdf.write_text(humanoid_urdf(Variant(seed=5, rotated_frames=True, reversed_axes=True, arms_and_head=True)))
    code, out, _ = run(capsys, "profile", "import", str(urdf), "-o", str(tmp_path / "bot.yaml"),
                       "--stance", "r_elbow=-30", "--stance", "l_elbow=-30")
    assert code == EXIT_OK
    assert "right leg: hip_yaw = r_hip_yaw, hip_roll = r_hip_roll" in out and "kinematics: closed_form" in out
    assert "assumed: servo_map: none" in out
    profile = load_profile(tmp_path / "bot.yaml")
    assert profile.name == "testbot" and profile.source_file.imported.stance_deg == {"r_elbow": -30.0,
                                                                                   "l_elbow": -30.0}
    text = (tmp_path / "bot.yaml").read_text()
    assert text.startswith("# Robot profile imported from bot.urdf") and "from bot.urdf link" in text
    # the presets come fitted to the robot (gait/scaled_presets.py): march_in_place passes on it
    code, out, _ = run(capsys, "analyze", "march_in_place", "--profile", str(tmp_path / "bot.yaml"))
    assert code == EXIT_OK and out.startswith("gaitdeck analysis, profile testbot: OK")
    code, out, _ = run(capsys, "presets", "forward_walk", "--profile", str(tmp_path / "bot.yaml"))
    fitted = parse_params_document(json.loads(out))
    assert code == EXIT_OK and fitted.hip_height < get_preset("forward_walk").hip_height * 0.8
    # the same to stdout, with a map file
    (tmp_path / "map.yaml").write_text(yaml.safe_dump({s: {j: f"{s[0]}_{j}" for j in (
        "hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")} for s in ("right", "left")}))
    code, out, err = run(capsys, "profile", "import", str(urdf), "--map", str(tmp_path / "map.yaml"))
    assert code == EXIT_OK and yaml.safe_load(out)["imported"]["trunk_link"] == "trunk"
    assert "left leg: hip_yaw = l_hip_yaw" in err


@pytest.mark.parametrize("variant, args, field", [
    ({"drop_joint": "knee"}, (), "legs."),
    ({"continuous": ("ankle_pitch",)}, (), "joint r_ankle_pitch.limit"),
    ({}, ("--stance", "r_knee=5"), "stance.r_knee"),
    ({}, ("--stance", "r_elbow"), "stance.r_elbow"),
])
def test_profile_import_bad_input_exits_2_naming_the_field(capsys, tmp_path, variant, args, field):
    from ..kinematics.urdf_robots import Variant, humanoid_urdf

    urdf = tmp_path / "bad.urdf"
    urdf.write_text(humanoid_urdf(Variant(arms_and_head=True, **variant)))
    code, out, err = run(capsys, "profile", "import", str(urdf), "-o", str(tmp_path / "bad.yaml"), *args)
    assert code == EXIT_BAD_INPUT and f"bad input: {field}" in err
    assert not (tmp_path / "bad.yaml").exists()  # nothing half-written
