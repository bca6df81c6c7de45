"""Every third-party module the package, its build and its tests import is declared.

A fresh install resolves only what ``pyproject.toml`` names. A module that happens to be
installed here because another package pulled it in (``jsonschema`` under schemathesis 3,
``starlette`` under fastapi) breaks the README's commands on the day that package stops
pulling it in. The scan reads every ``import`` in the tree (inside functions too), drops the
standard library and first-party names, and maps each module to the distributions that
provide it.
"""

from __future__ import annotations

import ast
import functools
import re
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("gait", "kinematics", "hardware", "server", "web_assets")
#: the folders of what only ``gaitdeck bench`` (and the browser tests) run: they may import the ``bench`` extra
BENCH_DIRS = ("server/bench/", "hardware/bench/")
#: modules whose distribution's metadata does not list them (cmeel wheels install under a prefix)
KNOWN_PROVIDERS = {"pinocchio": {"pin"}}
#: modules a test writes into its own temp folder and imports from there
WRITTEN_BY_TESTS = {"test_store_sets"}

tomllib = pytest.importorskip("tomllib", reason="tomllib is in the standard library from Python 3.11")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_name(req: str) -> str:
    return _norm(re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", req).group(1))


def declared() -> dict[str, set[str]]:
    """Distribution names per group: ``core``, each extra, and ``build`` (pyproject.toml)."""
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text())
    project = doc["project"]
    groups = {"core": {_requirement_name(r) for r in project["dependencies"]},
              "build": {_requirement_name(r) for r in doc["build-system"]["requires"]}}
    for extra, reqs in project.get("optional-dependencies", {}).items():
        names = set()
        for r in reqs:
            m = re.fullmatch(r"\s*gaitdeck\[([a-z,\s]+)\]\s*", r)
            if m:  # a self-reference such as gaitdeck[bench]
                for other in m.group(1).split(","):
                    names |= {_requirement_name(x) for x in project["optional-dependencies"][other.strip()]}
            else:
                names.add(_requirement_name(r))
        groups[extra] = names
    return groups


def first_party() -> set[str]:
    """Top-level names that are this repository's: the package, and the modules and folders
    pytest puts on the path (tests/ itself, and test files that write helper modules)."""
    names = {"gaitdeck"} | WRITTEN_BY_TESTS
    for base in (ROOT, ROOT / "tests"):
        names |= {p.stem for p in base.iterdir() if p.suffix == ".py" or p.is_dir()}
    return names


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found


@functools.lru_cache(maxsize=1)
def _installed() -> dict[str, list[str]]:
    return metadata.packages_distributions()


def providers(module: str) -> set[str]:
    return {_norm(d) for d in _installed().get(module, [])} | KNOWN_PROVIDERS.get(module, set())


def _shown(f: Path) -> str:
    return str(f.relative_to(ROOT)) if f.is_relative_to(ROOT) else f.name


def undeclared(files: list[Path], allowed: set[str]) -> list[str]:
    local = first_party()
    problems = []
    for f in files:
        for module in sorted(imports_of(f)):
            if module in sys.stdlib_module_names or module in local:
                continue
            dists = providers(module)
            if not dists:
                problems.append(f"{_shown(f)}: imports {module!r}, which no installed distribution provides")
            elif not dists & allowed:
                problems.append(f"{_shown(f)}: imports {module!r} (from {', '.join(sorted(dists))}), "
                                "which pyproject.toml does not declare for it")
    return problems


def test_the_package_imports_only_its_core_dependencies_and_bench_modules_the_bench_extra():
    groups = declared()
    core, bench = [], []
    for d in PACKAGE_DIRS:
        for f in sorted((ROOT / d).rglob("*.py")):
            (bench if str(f.relative_to(ROOT)).startswith(BENCH_DIRS) else core).append(f)
    assert undeclared(core, groups["core"]) == []
    assert undeclared(bench, groups["core"] | groups["bench"]) == []


def test_the_tests_and_docs_scripts_import_only_core_and_test_dependencies():
    groups = declared()
    files = sorted((ROOT / "tests").rglob("*.py")) + sorted((ROOT / "docs").rglob("*.py"))
    assert undeclared(files, groups["core"] | groups["test"]) == []


def test_the_build_imports_only_the_build_requirements():
    """The build runs in pip's isolated environment, so its modules are matched by name."""
    build = declared()["build"]
    assert [m for m in imports_of(ROOT / "setup.py") if m not in sys.stdlib_module_names and _norm(m) not in build] == []


def test_the_scan_catches_an_undeclared_import(tmp_path):
    """The check itself: a module installed here but not declared for the group is reported,
    also when it is imported inside a function; a declared one is not."""
    f = tmp_path / "probe.py"
    f.write_text("def later():\n    import jsonschema\n    import yaml\n    from os import path\n")
    assert undeclared([f], declared()["core"]) == [
        "probe.py: imports 'jsonschema' (from jsonschema), which pyproject.toml does not declare for it"]
    assert undeclared([f], declared()["core"] | declared()["test"]) == []
