"""Two shape rules of the source, kept by a scan: no function takes more than 8 parameters (a
long signature is a group of options that wants a dataclass), and a module over 500 lines
says why in its docstring (the words "500 lines" or "~N lines").

The scan reads the package folders' Python modules and the Cython kernels' ``def``
signatures (their typed buffers split at top-level commas).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = ("gait", "kinematics", "hardware", "server", "web_assets")
MAX_PARAMETERS = 8
MAX_LINES = 500


def _sources(*suffixes: str) -> list[Path]:
    return sorted(p for d in PACKAGE_DIRS for s in suffixes for p in (ROOT / d).rglob(f"*{s}"))


def _python_signatures(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            a = node.args
            names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs if x.arg not in ("self", "cls")]
            yield node.name, node.lineno, len(names)


def _cython_signatures(path: Path):
    text = path.read_text()
    for m in re.finditer(r"^(?:cpdef|cdef|def)\s+[\w\s\[\]]*?(\w+)\((.*?)\)\s*(?:noexcept\s*)?(?:nogil\s*)?:",
                         text, re.M | re.S):
        depth, count = 0, 1 if m.group(2).strip() else 0
        for ch in m.group(2):
            depth += (ch == "[") - (ch == "]")
            count += ch == "," and depth == 0
        yield m.group(1), text.count("\n", 0, m.start()) + 1, count


def _too_long(signatures, path: Path) -> list[str]:
    return [f"{path.relative_to(ROOT)}:{line} {name}() takes {n}" for name, line, n in signatures if n > MAX_PARAMETERS]


def test_the_scan_counts_parameters(tmp_path):
    py = tmp_path / "m.py"
    py.write_text("def f(a, b, *, c, d=1, **kw):\n    pass\nclass C:\n    def g(self, x):\n        pass\n")
    assert sorted(_python_signatures(py)) == [("f", 1, 4), ("g", 4, 1)]
    pyx = tmp_path / "k.pyx"
    pyx.write_text("def k(const double[:, :, ::1] a, double[::1] b,\n      Py_ssize_t n=0):\n    pass\n"
                   "cdef inline double _c(double x, double y) nogil:\n    return x\n")
    assert sorted(_cython_signatures(pyx)) == [("_c", 4, 2), ("k", 1, 3)]


def test_no_function_takes_more_than_eight_parameters():
    found = [x for p in _sources(".py") for x in _too_long(_python_signatures(p), p)]
    found += [x for p in _sources(".pyx") for x in _too_long(_cython_signatures(p), p)]
    assert not found, "group these parameters into an options dataclass:\n" + "\n".join(found)


@pytest.mark.parametrize("suffix", [".py", ".pyx"])
def test_a_module_over_500_lines_says_why(suffix):
    unexplained = []
    for p in _sources(suffix):
        text = p.read_text()
        docstring = re.search(r'"""(.*?)"""', text, re.S)
        if text.count("\n") > MAX_LINES and not (docstring and re.search(r"500 lines|~\d+ lines", docstring.group(1))):
            unexplained.append(f"{p.relative_to(ROOT)} ({text.count(chr(10))} lines)")
    assert not unexplained, "over 500 lines with no reason in the module docstring:\n" + "\n".join(unexplained)
