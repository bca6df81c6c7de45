"""gaitdeck's folders in the XDG base directories (hardware/user_dirs.py)."""

import pytest

from gaitdeck.hardware.user_dirs import user_dir


@pytest.mark.parametrize(("kind", "variable"), [("config", "XDG_CONFIG_HOME"), ("data", "XDG_DATA_HOME")])
def test_the_xdg_variable_names_the_base_folder(kind, variable, tmp_path, monkeypatch):
    monkeypatch.setenv(variable, str(tmp_path / "base"))
    assert user_dir(kind) == tmp_path / "base" / "gaitdeck"


@pytest.mark.parametrize(("kind", "below_home"), [("config", ".config"), ("data", ".local/share")])
@pytest.mark.parametrize("unset", [True, False], ids=["unset", "empty"])
def test_without_the_variable_the_folder_is_the_specs_default_below_home(kind, below_home, unset, tmp_path,
                                                                         monkeypatch):
    variable = {"config": "XDG_CONFIG_HOME", "data": "XDG_DATA_HOME"}[kind]
    if unset:
        monkeypatch.delenv(variable, raising=False)
    else:
        monkeypatch.setenv(variable, "")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert user_dir(kind) == tmp_path / below_home / "gaitdeck"


def test_the_served_dashboard_keeps_its_sets_in_the_data_folder(tmp_path, monkeypatch):
    from gaitdeck.server.main import build

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    _, ctx = build("127.0.0.1", None, None, dashboard=False)
    assert ctx.data_dir == tmp_path / "gaitdeck"
