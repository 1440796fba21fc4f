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


#: What the independent validator may import of the project: the file formats, the error
#: type and itself (never the planners' models: midlevel, tamp.world, the motion planners,
#: the robot registry, the collision scene).
VALIDATOR_MAY_IMPORT = ("tamp.formats", "lowlevel.errors", "tamp.validate")


def project_imports(path: Path) -> set[str]:
    """Every project module ``path`` imports (absolute imports, at any depth of the file)."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path.name}: relative import"
            if node.module == "tamp":  # from tamp import world
                out |= {f"tamp.{a.name}" for a in node.names}
            else:
                out.add(node.module or "")
    return {m for m in out if m.split(".")[0] in ("lowlevel", "midlevel", "tamp")}


def forbidden_imports(path: Path) -> set[str]:
    """The project modules ``path`` imports that the validator may not import."""
    return {
        name
        for name in project_imports(path)
        if not any(name == m or name.startswith(m + ".") for m in VALIDATOR_MAY_IMPORT)
    }


def test_validator_imports_nothing_of_the_planners():
    modules = sorted((ROOT / "tamp" / "validate").rglob("*.py"))
    assert len(modules) >= 5
    for path in modules:
        bad = forbidden_imports(path)
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_validator_import_check_catches_a_planner_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text(
        "def f():\n    from midlevel.gripper import get_gripper\n    import tamp.world\n"
        "    from tamp import motion\n"
    )
    assert forbidden_imports(bad) == {"midlevel.gripper", "tamp.world", "tamp.motion"}
