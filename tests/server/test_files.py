"""server/files.py: export file names, reading parameter files (name and errors), save-as
of the live set. The HTTP and browser paths over the same functions are in test_api.py and
test_browser_files.py."""

from __future__ import annotations

import json

import pytest
import yaml

from gaitdeck.kinematics.errors import InputError
from gaitdeck.gait.params_io import dump_params
from gaitdeck.gait.presets import get_preset
from gaitdeck.server.context import AppContext
from gaitdeck.server.export import export_filename, safe_file_stem
from gaitdeck.server.files import export_set, read_params_bytes, save_set
from gaitdeck.server.session import TuningSession
from gaitdeck.server.store import NAME_PATTERN, PresetStore, ReadOnlyPresetError


@pytest.fixture
def ctx(tmp_path, profile):
    session = TuningSession(profile)
    c = AppContext(profile=profile, session=session, data_dir=tmp_path, store=PresetStore(tmp_path))
    yield c
    session.close()


@pytest.mark.parametrize("name, stem", [
    ("forward_walk", "forward_walk"),
    ("my walk (2)", "my_walk_2_"),
    ("../../etc/passwd", "_.._etc_passwd"),  # no separator left: one file name
    (".hidden", "hidden"),
    ("trailing.", "trailing"),
    ("ünïcode wälk", "_n_code_w_lk"),
    ('quote"and\\slash', "quote_and_slash"),
    ("", "gaitdeck-params"),
    ("...", "gaitdeck-params"),
    ("x" * 100, "x" * 64),
])
def test_safe_file_stems_are_portable_and_valid_preset_names(name, stem):
    import re

    assert safe_file_stem(name) == stem
    assert re.fullmatch(NAME_PATTERN.strip("^$"), stem)


def test_export_file_names_carry_the_session_version_only_for_the_live_set():
    assert export_filename("forward_walk", "yaml", 12) == "forward_walk-v12.yaml"
    assert export_filename("turn_left", "json") == "turn_left.json"
    assert export_filename("a/b", "mcap", 3) == "a_b-v3.mcap"


def test_the_live_set_exports_under_its_name_and_version(ctx):
    v = ctx.session.set_params(get_preset("turn_left"), "test", name="turn_left")
    ctx.session.wait_for(v)
    out = export_set(ctx, "yaml")
    assert out.filename == f"turn_left-v{v}.yaml"
    assert yaml.safe_load(out.content)["name"] == "turn_left"
    assert export_set(ctx, "json", preset="march_in_place").filename == "march_in_place.json"


@pytest.mark.parametrize("content, filename, name", [
    (dump_params(get_preset("turn_left"), "yaml", "left").encode(), "whatever.yaml", "left"),
    (dump_params(get_preset("turn_left"), "json", "left turn!").encode(), None, "left_turn_"),
    (json.dumps(get_preset("turn_left").model_dump(mode="json")).encode(), "C:\\sets\\my set.json", "my_set"),
    (json.dumps(get_preset("turn_left").model_dump(mode="json")).encode(), None, "imported"),
])
def test_a_read_file_is_named_by_its_envelope_else_its_file_name(content, filename, name):
    file = read_params_bytes(content, filename=filename)
    assert file.params == get_preset("turn_left") and file.name == name


@pytest.mark.parametrize("content, field, reason", [
    (b"", "file", "empty"),
    (b"\xff\xfe\x00", "file", "not UTF-8"),
    (b"[1, 2", "", "not valid JSON"),
    (b"a: [1, 2", "", "not valid YAML"),
    (b"a: 1\na: 2\n", "a", "appears twice"),
    (b" " * 70_000 + b"{}", "file", "at most 65536"),
    (b"- a\n- b\n", "", "must be a mapping"),
])
def test_bad_files_are_refused_with_the_field(content, field, reason):
    with pytest.raises(InputError) as e:  # ParamsError, or DocumentError from the bounded parser
        read_params_bytes(content, field="file")
    assert e.value.field == field and reason in str(e.value)


def test_saving_the_live_set_names_it_and_a_built_in_name_is_refused(ctx):
    info, created = save_set(ctx, "mine")
    assert created and ctx.session.name == "mine" and ctx.store.params("mine") == ctx.session.params
    with pytest.raises(ReadOnlyPresetError):
        save_set(ctx, "forward_walk")
    assert ctx.session.name == "mine"
    save_set(ctx, "other", get_preset("turn_left"))  # a given set: the live set keeps its name
    assert ctx.session.name == "mine"
