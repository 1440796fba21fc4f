"""Imports point down only: tamp -> midlevel -> lowlevel; public names resolve."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {
    "lowlevel": {"lowlevel"},
    "midlevel": {"midlevel", "lowlevel"},
    "tamp": {"tamp", "midlevel", "lowlevel"},
}


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names & {"lowlevel", "midlevel", "tamp"}


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_imports_point_down(package):
    for path in sorted((ROOT / package).rglob("*.py")):
        bad = imported_packages(path) - ALLOWED[package]
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("package", ["lowlevel", "midlevel"])
def test_public_names_resolve(package):
    module = __import__(package)
    for name in module.__all__:
        assert getattr(module, name) is not None, name
