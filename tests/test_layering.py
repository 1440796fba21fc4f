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


#: Inside ``tamp``: the file formats are a leaf, the independent checks (validator and
#: simulator) read only the file formats, the core (symbolic tier and the end-to-end pipeline)
#: never imports a tool, and the tools may import anything below them.
TAMP_LAYERS = {
    "tamp.formats": ("tamp.formats", "lowlevel.errors"),
    "tamp.checks.validate": ("tamp.checks.validate", "tamp.formats", "lowlevel.errors"),
    "tamp.checks.simulate": ("tamp.checks.simulate", "tamp.formats", "lowlevel.errors"),
    "tamp.core": ("tamp.core", "tamp.formats", "tamp.checks", "midlevel", "lowlevel"),
    "tamp.tools": ("tamp", "midlevel", "lowlevel"),
}


def project_imports(path: Path) -> set[str]:
    """Every project module ``path`` imports (absolute imports, at any depth of the file)."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path.name}: relative import"
            if node.module == "tamp":  # from tamp import core
                out |= {f"tamp.{a.name}" for a in node.names}
            else:  # from tamp.core import motion: the module, and the name as a submodule
                out.add(node.module or "")
                out |= {f"{node.module}.{a.name}" for a in node.names}
    return {m for m in out if m.split(".")[0] in ("lowlevel", "midlevel", "tamp")}


def forbidden_imports(path: Path, allowed: tuple[str, ...]) -> set[str]:
    """The project modules ``path`` imports that are not under one of ``allowed``."""
    return {
        name
        for name in project_imports(path)
        if not any(name == m or name.startswith(m + ".") for m in allowed)
    }


def _modules(layer: str) -> list[Path]:
    folder = ROOT.joinpath(*layer.split("."))
    return sorted(folder.rglob("*.py"))


@pytest.mark.parametrize("layer", sorted(TAMP_LAYERS))
def test_tamp_layers(layer):
    modules = _modules(layer)
    assert len(modules) >= 2, layer
    for path in modules:
        bad = forbidden_imports(path, TAMP_LAYERS[layer])
        assert not bad, f"{path.relative_to(ROOT)} ({layer}) imports {sorted(bad)}"


def test_tamp_has_no_module_outside_its_layers():
    loose = sorted(p.name for p in (ROOT / "tamp").glob("*.py"))
    assert loose == ["__init__.py", "__main__.py"]
    folders = sorted(p.name for p in (ROOT / "tamp").iterdir() if (p / "__init__.py").exists())
    assert folders == ["checks", "core", "formats", "tools"]
    checks = sorted(p.name for p in (ROOT / "tamp" / "checks").iterdir() if p.is_dir())
    assert [c for c in checks if c != "__pycache__"] == ["simulate", "validate"]


def test_the_core_imports_no_tool():
    for path in _modules("tamp.core"):
        assert not {m for m in project_imports(path) if m.startswith("tamp.tools")}, path.name


def test_import_check_catches_a_forbidden_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text(
        "def f():\n    from midlevel.gripper import get_gripper\n    import tamp.core.world\n"
        "    from tamp.core import motion\n    from tamp.tools.view import server\n"
        "    from tamp.formats import parse_plan\n"
    )
    allowed = TAMP_LAYERS["tamp.checks.validate"]
    assert forbidden_imports(bad, allowed) == {
        "midlevel.gripper",
        "midlevel.gripper.get_gripper",
        "tamp.core.world",
        "tamp.core",
        "tamp.core.motion",
        "tamp.tools.view",
        "tamp.tools.view.server",
    }
    assert forbidden_imports(bad, TAMP_LAYERS["tamp.core"]) == {
        "tamp.tools.view",
        "tamp.tools.view.server",
    }


def test_every_module_all_names_exist():
    """Each module's ``__all__`` lists names the module defines or imports."""
    import importlib

    missing = []
    for package in ("lowlevel", "midlevel", "tamp"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if path.name == "__main__.py":
                continue
            tree = ast.parse(path.read_text())
            listed = None
            for node in tree.body:
                if isinstance(node, ast.Assign | ast.AnnAssign):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
                        listed = ast.literal_eval(node.value) if node.value is not None else None
            if not listed:
                continue
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            module = importlib.import_module(".".join(parts))
            missing += [f"{'.'.join(parts)}.{name}" for name in listed if not hasattr(module, name)]
    assert missing == []
