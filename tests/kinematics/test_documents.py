"""Bounded JSON / YAML parsing: hostile documents are refused early, cheaply and with short
messages; ordinary ones parse exactly as json / PyYAML parse them."""

from __future__ import annotations

import json
import math
import tracemalloc
from importlib import resources

import pytest
import yaml

from gaitdeck.gait.params_io import dump_params, parse_params_text
from gaitdeck.gait.presets import get_preset, preset_names
from gaitdeck.kinematics.errors import InputError
from gaitdeck.kinematics.documents import (DocumentError, DocumentTooLargeError, Limits, parse_document, quote)

LAUGHS = "".join(f"{c}: &{c} [{', '.join(['*' + p] * 9) if p else ', '.join(['lol'] * 9)}]\n"
                 for p, c in zip([""] + list("abcdefgh"), "abcdefghi"))


def test_ordinary_documents_parse_as_json_and_pyyaml_parse_them():
    for name in preset_names():
        for fmt in ("json", "yaml"):
            text = dump_params(get_preset(name), fmt, name)
            expected = json.loads(text) if fmt == "json" else yaml.safe_load(text)
            assert parse_document(text, fmt) == expected
            assert parse_document(text, "auto") == expected
    profile = resources.files("gaitdeck.kinematics.profiles").joinpath("charli2.yaml").read_text()
    assert parse_document(profile) == yaml.safe_load(profile)


def test_a_billion_laughs_is_refused_before_it_is_built_in_bounded_memory():
    assert len(LAUGHS) < 400  # 9 ** 9 values in a few hundred bytes
    tracemalloc.start()
    try:
        with pytest.raises(DocumentError) as info:
            parse_document(LAUGHS)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "expands to more than" in info.value.reason
    assert peak < 5e6, f"parsing the bomb took {peak / 1e6:.1f} MB"


def test_an_alias_bomb_as_the_schema_version_gives_a_short_error():
    """The reported attack: the bomb in the envelope's schema_version, repr()ed into the error."""
    small_bomb = LAUGHS.split("\n")[:4]  # 9 ** 4 values: within the parameter file's node limit
    text = "\n".join(small_bomb) + "\ngaitdeck: gait-params\nschema_version: *d\nparams: {}\n"
    tracemalloc.start()
    try:
        with pytest.raises(InputError) as info:
            parse_params_text(text)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert info.value.field == "schema_version"
    assert len(str(info.value)) < 300 and peak < 5e6
    with pytest.raises(DocumentError, match="expands to more than"):  # one level more is over the limit
        parse_params_text("\n".join(LAUGHS.split("\n")[:5]) + "\nschema_version: *e\n")


def test_quote_is_bounded_whatever_the_value_shares():
    shared = ["lol"] * 10
    for _ in range(9):
        shared = [shared] * 10  # 10 ** 10 leaves, a few hundred objects
    assert len(quote(shared)) <= 200
    assert "..." in quote("x" * 10_000) and len(quote("x" * 10_000)) <= 200
    assert quote(0.25) == "0.25"


@pytest.mark.parametrize("text, field", [('{"type": "status", "v": 1, "type": "estop"}', "type"),
                                         ("type: status\nv: 1\ntype: estop\n", "type"),
                                         ('{"a": {"b": 1, "b": 2}}', "b")])
def test_a_key_twice_in_one_mapping_is_refused(text, field):
    with pytest.raises(DocumentError) as info:
        parse_document(text)
    assert info.value.field == field and "appears twice" in info.value.reason


def test_yaml_merge_keys_may_override_what_they_merge():
    assert parse_document("base: &b {x: 1, y: 2}\nd:\n  <<: *b\n  y: 3\n") == {"base": {"x": 1, "y": 2},
                                                                             "d": {"x": 1, "y": 3}}


def test_huge_integers_are_refused_naming_the_field_or_the_line():
    with pytest.raises(DocumentError) as info:
        parse_document('{"frequency": ' + "9" * 4301 + "}")
    assert info.value.field == "frequency" and "4301 digits" in info.value.reason
    with pytest.raises(DocumentError) as info:
        parse_document("x:\n  terms:\n  - amplitude: " + "9" * 4301 + "\n")
    assert "line 3" in info.value.reason and "4301 digits" in info.value.reason
    assert parse_document('{"n": ' + "9" * 30 + "}") == {"n": int("9" * 30)}


@pytest.mark.parametrize("text", ["[" * 50 + "]" * 50, "[" * 100_000, "a:\n" + "".join(f"{'  ' * i}- \n" for i in range(1, 60)),
                                  "- " * 60 + "1"])
def test_deep_nesting_is_refused(text):
    with pytest.raises(DocumentError) as info:
        parse_document(text)
    assert "deeper than 32 levels" in str(info.value)


def test_a_document_over_the_size_limit_is_refused_unread():
    with pytest.raises(DocumentTooLargeError) as info:
        parse_document("a: 1\n" * 1000, limits=Limits(max_bytes=4096))
    assert "5000 bytes; at most 4096" in info.value.reason


def test_nan_literals_reach_the_schema_or_are_refused():
    value = parse_document('{"frequency": NaN}')["frequency"]
    assert math.isnan(value)
    with pytest.raises(DocumentError) as info:
        parse_document('{"frequency": NaN}', limits=Limits(allow_nan=False))
    assert "NaN is not JSON" in info.value.reason


def test_too_many_aliases_and_bad_text_are_refused():
    text = "a: &a 1\nb: [" + ", ".join(["*a"] * 300) + "]\n"
    with pytest.raises(DocumentError, match="more than 200 aliases"):
        parse_document(text)
    with pytest.raises(DocumentError, match="not UTF-8"):
        parse_document(b"a: \xff\n")
    with pytest.raises(DocumentError, match="not valid YAML: unacceptable character #x0008"):
        parse_document("\x08")  # refused by PyYAML's reader before any parsing
    with pytest.raises(DocumentError, match=r"not valid YAML: line 2, column"):
        parse_document("a: [1, 2\nb: }")


def test_anchors_within_the_budget_parse_as_pyyaml_parses_them():
    """A file may share a block (one leg's limits for both legs) through an anchor."""
    text = ("limits: &limits {hip_yaw: [-0.5, 0.5], knee: [0.0, 2.2]}\n"
            "legs:\n  right: {limits: *limits}\n  left: {limits: *limits, mirror: true}\n")
    assert parse_document(text) == yaml.safe_load(text)
