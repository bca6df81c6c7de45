"""The preset store: files, names, built-ins, schema versions, corrupt files, atomic saves
(and a save loop killed with SIGKILL at random moments loses nothing)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time

import pytest

from gaitdeck.gait.params import SCHEMA_VERSION
from gaitdeck.gait.params_io import load_params, params_document
from gaitdeck.gait.presets import get_preset, preset_names
from gaitdeck.server import store as store_mod
from gaitdeck.server.store import (PresetNameError, PresetNotFoundError, PresetStore, PresetUnreadableError,
                                   ReadOnlyPresetError)


@pytest.fixture
def store(tmp_path):
    return PresetStore(tmp_path / "data")


def test_save_get_round_trip_and_the_file_is_a_parameter_file(store):
    info, created = store.save("my_walk", get_preset("turn_left"), "slow turn")
    assert created and info.name == "my_walk" and not info.builtin and info.description == "slow turn"
    p = store.get("my_walk")
    assert p.params == get_preset("turn_left") and p.info.description == "slow turn"
    path = store.directory / "my_walk.json"
    doc = json.loads(path.read_text())
    assert doc["gaitdeck"] == "gait-params" and doc["schema_version"] == SCHEMA_VERSION and doc["name"] == "my_walk"
    assert doc["units"]["hip_height"] == "m" and doc["description"] == "slow turn"
    assert load_params(path) == get_preset("turn_left")  # `gaitdeck analyze FILE` reads it
    _, created = store.save("my_walk", get_preset("march_in_place"))
    assert not created and store.params("my_walk") == get_preset("march_in_place")
    assert store.get("my_walk").info.description == ""


def test_listing_builtins_first_then_saved_by_name(store):
    assert [i.name for i in store.list()] == preset_names()  # no data dir yet: just the built-ins
    for name in ("zeta", "alpha", "Mid.1"):
        store.save(name, get_preset("forward_walk"))
    listed = store.list()
    assert [i.name for i in listed] == preset_names() + sorted(["zeta", "alpha", "Mid.1"])
    assert all(i.builtin for i in listed[:len(preset_names())]) and not any(i.builtin for i in listed[len(preset_names()):])
    assert all(i.readable for i in listed)


def test_builtins_are_read_only(store):
    for name in preset_names():
        assert store.get(name).params == get_preset(name) and store.get(name).info.builtin
        with pytest.raises(ReadOnlyPresetError, match="built-in"):
            store.save(name, get_preset("turn_left"))
        with pytest.raises(ReadOnlyPresetError, match="built-in"):
            store.delete(name)
    assert not store.directory.exists() or not list(store.directory.iterdir())


@pytest.mark.parametrize("name", ["", ".", "..", ".hidden", "../x", "a/b", "a\\b", "x" * 65, "sp ace", "tab\t",
                                  "new\nline", "abc\n", "naïve", "nul\x00", "star*", None, 3])
def test_unsafe_names_are_refused(store, name):
    with pytest.raises(PresetNameError) as e:
        store.save(name, get_preset("turn_left"))
    assert e.value.field == "name"
    with pytest.raises(PresetNameError):
        store.get(name)
    with pytest.raises(PresetNameError):
        store.delete(name)


def test_unknown_and_deleted(store):
    with pytest.raises(PresetNotFoundError):
        store.get("nothing")
    store.save("gone", get_preset("turn_left"))
    store.delete("gone")
    with pytest.raises(PresetNotFoundError):
        store.get("gone")
    with pytest.raises(PresetNotFoundError):
        store.delete("gone")


def _write(store, name: str, content) -> None:
    store.directory.mkdir(parents=True, exist_ok=True)
    path = store.directory / f"{name}.json"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())


def _envelope(version=SCHEMA_VERSION, params=None) -> dict:
    return {"gaitdeck": "gait-params", "schema_version": version, "units": {},
            "params": params if params is not None else get_preset("forward_walk").model_dump(mode="json")}


@pytest.mark.parametrize("content, reason", [
    ('{"gaitdeck": "gait-params", "schema_version": 1, "params": {"frequ', "not valid JSON"),
    ("", "not valid JSON"),
    (b"\x89PNG\r\n\x1a\n\x00\x00", "not valid JSON"),
    ("[1, 2, 3]", "not a gaitdeck parameter file"),
    (json.dumps(get_preset("forward_walk").model_dump(mode="json")), "not a gaitdeck parameter file"),
    (json.dumps(_envelope(params={"frequency": 0.5})), "params.x"),
    (json.dumps(_envelope(params={**get_preset("forward_walk").model_dump(mode="json"), "frequency": 50})),
     "params.frequency"),
    (json.dumps(_envelope(version="1")), "not an integer"),
    (json.dumps(_envelope(version=99)), "newer gaitdeck"),
    (json.dumps(_envelope(version=0)), "no migration from version 0"),
])
def test_corrupt_files_are_listed_as_unreadable_never_a_crash(store, content, reason):
    store.save("fine", get_preset("turn_left"))
    _write(store, "bad", content)
    listed = {i.name: i for i in store.list()}
    assert listed["fine"].readable
    assert not listed["bad"].readable and reason in listed["bad"].error, listed["bad"].error
    with pytest.raises(PresetUnreadableError) as e:
        store.get("bad")
    assert str(store.directory / "bad.json") in str(e.value) and reason in str(e.value)
    store.save("bad", get_preset("march_in_place"))  # a broken file can be overwritten
    assert store.params("bad") == get_preset("march_in_place")


def test_older_schema_version_message_names_the_file_and_the_version(store):
    _write(store, "old", json.dumps(_envelope(version=0)))
    with pytest.raises(PresetUnreadableError) as e:
        store.get("old")
    msg = str(e.value)
    assert "old.json" in msg and "schema version 0" in msg


def test_older_schema_version_loads_through_a_migration(store, monkeypatch):
    def from_v0(doc):  # an imaginary version 0 called the stance width "feet_apart"
        params = dict(doc["params"])
        params["stance_width"] = params.pop("feet_apart")
        params.pop("schema_version", None)
        return {**doc, "schema_version": 1, "params": params}

    old = get_preset("turn_left").model_dump(mode="json")
    old["feet_apart"] = old.pop("stance_width")
    old.pop("schema_version")
    _write(store, "legacy", json.dumps(_envelope(version=0, params=old)))
    monkeypatch.setitem(store_mod.MIGRATIONS, 0, from_v0)
    assert store.params("legacy") == get_preset("turn_left")
    assert {i.name: i.readable for i in store.list()}["legacy"]


def test_a_broken_migration_is_reported_not_raised(store, monkeypatch):
    _write(store, "legacy", json.dumps(_envelope(version=0)))
    monkeypatch.setitem(store_mod.MIGRATIONS, 0, lambda doc: 1 / 0)
    listed = {i.name: i for i in store.list()}["legacy"]
    assert not listed.readable and "ZeroDivisionError" in listed.error
    monkeypatch.setitem(store_mod.MIGRATIONS, 0, lambda doc: {**doc, "schema_version": 5})
    assert "produced version 5" in {i.name: i for i in store.list()}["legacy"].error


def test_odd_directory_entries(store):
    store.save("ok", get_preset("turn_left"))
    (store.directory / "adir.json").mkdir()
    (store.directory / "notes.txt").write_text("hello")
    (store.directory / ".ok.json.abcd.tmp").write_text("{half a fi")
    (store.directory / "forward_walk.json").write_text(json.dumps(params_document(get_preset("turn_left"))))
    (store.directory / "huge.json").write_bytes(b" " * (store_mod.MAX_FILE_BYTES + 1))
    entries = store.list()
    assert sorted(i.name for i in entries) == sorted(preset_names() + ["forward_walk", "huge", "ok"])
    shadowed = [i for i in entries if i.name == "forward_walk" and not i.builtin]
    assert len(shadowed) == 1 and not shadowed[0].readable and shadowed[0].error.endswith("rename the file")
    assert store.params("forward_walk") == get_preset("forward_walk")  # the built-in wins
    huge = next(i for i in entries if i.name == "huge")
    assert not huge.readable and "bytes" in huge.error


def test_temp_files_of_killed_saves_are_removed_when_the_store_opens(tmp_path):
    """With no save under way anywhere (the writer lock is free), every temp file is a killed
    save's, however fresh; while a save holds the lock, only the old ones are removed."""
    s = PresetStore(tmp_path)
    s.save("a", get_preset("turn_left"))
    stale, fresh = s.directory / ".a.json.old.tmp", s.directory / ".a.json.new.tmp"
    past = time.time() - 2 * store_mod.STALE_TEMP_S
    for f in (stale, fresh):
        f.write_text("{")
    os.utime(stale, (past, past))
    with store_mod._writers_lock(s.directory, exclusive=False) as held:  # a save in another process
        assert held
        PresetStore(tmp_path)
    assert not stale.exists() and fresh.exists()  # the fresh one may be that save's
    PresetStore(tmp_path)
    assert not fresh.exists()
    assert s.get("a").params == get_preset("turn_left")


def test_a_failed_save_keeps_the_old_file_and_leaves_no_temp(store, monkeypatch):
    store.save("keep", get_preset("turn_left"))

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(store_mod.os, "replace", boom)
    with pytest.raises(OSError):
        store.save("keep", get_preset("march_in_place"))
    monkeypatch.undo()
    assert store.params("keep") == get_preset("turn_left")
    assert sorted(p.name for p in store.directory.iterdir() if p.name != store_mod.WRITERS_LOCK) == ["keep.json"]


def test_save_fsyncs_the_file_and_the_directory(store, monkeypatch):
    synced = []
    real = os.fsync

    def spy(fd):
        synced.append(os.path.isdir(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd") else None)
        return real(fd)

    store.save("first", get_preset("turn_left"))  # creates the directory (and syncs its parent)
    monkeypatch.setattr(store_mod.os, "fsync", spy)
    store.save("s", get_preset("turn_left"))
    assert len(synced) == 2
    if synced[0] is not None:
        assert synced[0] is False and True in synced[1:]  # the file first, then its directory


# --- kill -9 during saves ----------------------------------------------------------------------------

CHILD = r"""
import sys
from gaitdeck.server.store import PresetStore
sys.path.insert(0, sys.argv[3])
from test_store_sets import big_set

store = PresetStore(sys.argv[1])
i = int(sys.argv[2])
names = ["big_0", "big_1", "big_2"]
while True:
    name = names[i % 3]
    p, desc = big_set(i)
    print("start", name, i, flush=True)
    store.save(name, p, desc)
    print("done", name, i, flush=True)
    i += 1
"""

SETS = r'''
from gaitdeck.gait.params import GaitParams
from gaitdeck.gait.presets import get_preset


def big_set(i):
    """The largest sets the schema allows (6 terms on every axis) with a 500-character description, distinct per i."""
    d = get_preset("forward_walk").model_dump(mode="json")
    bound = {"x": 0.02, "y": 0.02, "z": 0.01, "yaw": 0.09}
    for k, axis in enumerate(("x", "y", "z", "yaw")):
        d[axis]["terms"] = [{"amplitude": round(bound[axis] * (((i * 7 + j * 13 + k) % 997) / 997.0), 9),
                             "multiple": j + 1, "phase": round(((i + j) % 6283) / 1000.0 - 3.14, 6)} for j in range(6)]
    d["x_offset"] = round((i % 20001) * 1e-5 - 0.1, 6)
    return GaitParams.model_validate(d), (f"set {i} " * 60)[:500]
'''


def test_kill_9_during_saves_loses_nothing(tmp_path):
    (tmp_path / "test_store_sets.py").write_text(SETS)
    sys.path.insert(0, str(tmp_path))
    try:
        from test_store_sets import big_set
    finally:
        sys.path.remove(str(tmp_path))
    data = tmp_path / "data"
    rng = random.Random(20261214)
    last_done: dict[str, int] = {}
    mid_save_kills = 0
    saves = 0
    for round_ in range(8):
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(data), str(round_ * 100_000), str(tmp_path)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(child.stdout), daemon=True)
        reader.start()
        deadline = time.monotonic() + 30
        while not any(ln.startswith("done") for ln in list(lines)):  # wait for the first save (start-up ~1 s)
            assert child.poll() is None, child.stderr.read()
            assert time.monotonic() < deadline, "the saving process never saved"
            time.sleep(0.01)
        time.sleep(rng.uniform(0.02, 0.4))
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
        reader.join(timeout=10)
        assert child.returncode == -signal.SIGKILL
        started: dict[str, int] = {}
        for ln in lines:
            if not ln.endswith("\n"):
                continue  # the kill cut this line
            kind, name, i = ln.split()
            if kind == "start":
                started[name] = int(i)
            else:
                last_done[name] = int(i)
                saves += 1
        in_flight = {n: i for n, i in started.items() if i != last_done.get(n)}
        mid_save_kills += bool(in_flight)

        # Every file parses and holds the old or the new set; temp files are never listed.
        s = PresetStore(data)
        listed = [i for i in s.list() if not i.builtin]
        assert {i.name for i in listed} <= {"big_0", "big_1", "big_2"}
        assert all(i.readable for i in listed), [i.error for i in listed if not i.readable]
        for name in set(last_done) | set(in_flight):
            allowed = {i for i in (last_done.get(name), in_flight.get(name)) if i is not None}
            if name not in last_done and not s.path_of(name).exists():
                continue  # its first save was killed before the rename: nothing there, which is right
            got = s.get(name)
            assert any(got.params == big_set(i)[0] and got.info.description == big_set(i)[1] for i in allowed), \
                (name, allowed)
        for f in data.joinpath("presets").iterdir():
            if not f.name.startswith("."):
                json.loads(f.read_text())  # every non-temp file is whole JSON
    temps = [f.name for f in data.joinpath("presets").iterdir() if f.name.endswith(store_mod.TEMP_SUFFIX)]
    print(f"kill -9 test: {saves} saves, {mid_save_kills}/8 kills inside a save, temp files left: {len(temps)}")
    assert temps == []  # the store opened after each kill removed the killed save's temp file
    assert saves > 20
    assert mid_save_kills >= 1, "no kill landed inside a save; the test did not test anything"


def test_names_are_the_loadable_saved_presets(store):
    store.save("b", get_preset("turn_left"))
    store.save("a", get_preset("turn_left"))
    _write(store, "broken", "{")
    assert store.names() == ["a", "b"]
