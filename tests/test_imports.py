"""Imports sit at module top; one inside a function says why it is there.

A module imports what it needs at its top. An import inside a function is kept only for an
optional or heavy dependency or to break an import cycle, with a comment on its line (any line
of a statement that spans several) or on the line above, one of::

    # heavy: <library> (<why this module must stay light: who imports it on a light path>)
    # optional: <library> (the <extra>; <what works without it>)
    # cycle: <what imports what>
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lowlevel", "midlevel", "tamp")

#: Paths (relative to the repository root; a folder ends with "/") whose in-function imports
#: are not checked yet: they are being edited elsewhere and are done next.
NOT_YET: list[str] = []

_REASON = re.compile(r"#\s*(heavy|optional|cycle):\s*\S")


def unexplained_imports(source: str) -> list[int]:
    """Line numbers of the imports inside a function (at any depth) of ``source`` that have no
    ``# heavy:``, ``# optional:`` or ``# cycle:`` comment on their lines or the line above."""
    lines = source.splitlines()
    found: list[int] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                visit(child, True)
            elif isinstance(child, ast.Import | ast.ImportFrom):
                if in_function:
                    end = child.end_lineno or child.lineno
                    near = lines[child.lineno - 1 : end]
                    # the reason may stand above a group of imports, on one or more lines
                    i = child.lineno - 2
                    while i >= 0 and lines[i].strip().startswith(("#", "from ", "import ")):
                        near.append(lines[i])
                        i -= 1
                    if not any(_REASON.search(line) for line in near):
                        found.append(child.lineno)
            else:
                visit(child, in_function)

    visit(ast.parse(source), False)
    return found


def _checked(path: Path) -> bool:
    rel = path.relative_to(ROOT).as_posix()
    return not any(rel.startswith(p) if p.endswith("/") else rel == p for p in NOT_YET)


@pytest.mark.parametrize("package", PACKAGES)
def test_imports_in_functions_say_why(package):
    bad = [
        f"{path.relative_to(ROOT).as_posix()}:{line}"
        for path in sorted((ROOT / package).rglob("*.py"))
        if _checked(path)
        for line in unexplained_imports(path.read_text())
    ]
    assert not bad, (
        "imports inside functions without a '# heavy:', '# optional:' or '# cycle:' comment "
        "(move them to the module top, or say why they stay): " + ", ".join(bad)
    )


def test_not_yet_names_existing_paths():
    for entry in NOT_YET:
        path = ROOT / entry
        assert path.is_dir() if entry.endswith("/") else path.is_file(), entry


def test_the_check_finds_an_unexplained_import():
    source = (
        "import os\n"
        "def f():\n"
        "    import json\n"
        "    # heavy: scipy (a light module)\n"
        "    import scipy\n"
        "    import numpy  # optional: numpy (an extra)\n"
        "    from x import (  # cycle: x imports this module\n"
        "        y,\n"
        "    )\n"
        "    class C:\n"
        "        def g(self):\n"
        "            import copy\n"
        "    return lambda: __import__('re')\n"
    )
    assert unexplained_imports(source) == [3, 12]
