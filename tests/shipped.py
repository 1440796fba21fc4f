"""The shipped tasks and example scenes whose plans several test modules check (the plans
are made once per test session by the ``shipped`` fixture of ``tests/conftest.py``)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Every shipped task and example scene.
SHIPPED = ("puzzle_flip", "puzzle_flip_ur5", "packing", "packing_order", "assembly", "tool")


def plan_shipped(name: str, folder: Path) -> Path:
    """Plan the shipped task or example scene ``name`` (motion on) into ``folder``; returns
    the plan file."""
    from tamp.tools.cli import main

    if name.startswith("puzzle_flip"):
        scene = ROOT / "examples" / "scenes" / f"{name}.toml"
        out = folder / "plan.json"
        argv = ["reorient", str(scene), "--object", "puzzle_l", "--json", str(out)]
    else:
        argv = ["solve", str(ROOT / "domains" / name), "--out", str(folder), "--quiet"]
    assert main(argv) == 0
    return folder / "plan.json"
