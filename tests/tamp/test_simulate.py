"""The physics simulator (`tamp simulate`): independence, bad input, shipped plans, plans
that must fail.

Shipped plans are made once per session (motion planned) and simulated in MuJoCo. Today's
plans close and open the jaws within one 5 mm Cartesian step while the arm keeps moving
(issue 9 item 6); the simulator follows the plan's times, so the hand lifts before the
fingers reach the object and the grasps do not hold. Those tests are strict xfails naming the
defect, so they turn into failures once it is fixed.
"""

from __future__ import annotations

import ast
import copy
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tamp.cli import main
from tamp.formats import parse_plan
from tamp.simulate import (
    FINAL_MAX_MM,
    HELD_MAX_MM,
    simulate_plan,
)

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = ("midlevel", "tamp.world", "tamp.motion", "tamp.oracle", "tamp.scene",
             "tamp.plan_io", "tamp.validate")  # fmt: skip
ITEM6 = (
    "the jaws close and open within one Cartesian step while the arm keeps moving, so the "
    "grasp does not hold in physics, issue 9 item 6"
)


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_simulator_imports_no_planner_code():
    files = sorted((ROOT / "tamp" / "simulate").glob("*.py"))
    assert len(files) >= 4
    for path in files:
        for name in _imports(path):
            bad = name.startswith(FORBIDDEN) or (
                name.startswith("lowlevel") and name != "lowlevel.errors"
            )
            assert not bad, f"{path.name} imports {name}"


def test_import_is_lazy():
    code = "import sys, tamp.simulate, tamp.commands.simulate; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture(scope="session")
def flip_plan(tmp_path_factory) -> Path:
    """The Panda puzzle_flip scene's plan (reorient, motion planned)."""
    out = tmp_path_factory.mktemp("flip") / "plan.json"
    scene = ROOT / "examples" / "scenes" / "puzzle_flip.toml"
    assert main(["reorient", str(scene), "--object", "puzzle_l", "--json", str(out)]) == 0
    return out


def _plan(path: Path) -> dict:
    return json.loads(path.read_text())


def _simulate(data: dict, folder: Path):
    return simulate_plan(parse_plan(data), base_dir=folder)


def test_bad_input_is_one_line(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error (input): ") and "missing.json" in err[0]
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["simulate", str(bad)]) == 2
    assert "not JSON" in capsys.readouterr().err


def test_plan_without_times_is_an_input_error(flip_plan, tmp_path, capsys):
    data = _plan(flip_plan)
    data["actions"][0]["trajectory"]["times"] = None
    path = tmp_path / "untimed.json"
    path.write_text(json.dumps(data))
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "trajectory.times" in err[0] and "time-parameterised" in err[0]
    assert main(["simulate", str(flip_plan), "--friction", "-1"]) == 2
    assert "--friction" in capsys.readouterr().err


def test_grasp_closed_in_the_air_fails(flip_plan):
    """The plan edited so that the grasp closes 3 cm above the object (the object lies 3 cm
    lower than planned: the table is lowered with it): the object stays behind."""
    data = _plan(flip_plan)
    for obj in data["objects"].values():
        obj["start_pose"][2][3] -= 0.03
    for obs in data["world"]["obstacles"]:
        obs["pose"][2][3] -= 0.03
    data["world"]["table_z"] -= 0.03
    report = _simulate(data, flip_plan.parent)
    first = report.actions[0].transfers[0]
    assert not first.held
    assert first.grasp.mm > HELD_MAX_MM
    assert not report.ok
    assert any("not held in transfer 1" in f and "puzzle_l" in f for f in report.failures)


def test_release_above_the_table_fails(flip_plan):
    """The goal and the whole trajectory stay; the table is 5 cm lower, so every release is
    5 cm above its support and the object falls."""
    data = _plan(flip_plan)
    data["world"]["table_z"] -= 0.05
    for obj in data["objects"].values():
        obj["start_pose"][2][3] -= 0.05
    report = _simulate(data, flip_plan.parent)
    assert not report.ok
    assert report.actions[0].final.mm > FINAL_MAX_MM


def test_unstable_goal_fails(flip_plan, tmp_path):
    """An object standing on a table-less goal (table removed): the released object falls."""
    data = _plan(flip_plan)
    data["world"]["table_z"] = None
    report = _simulate(data, flip_plan.parent)
    assert not report.ok
    assert report.actions[0].final.mm > FINAL_MAX_MM


def test_deterministic(flip_plan):
    data = _plan(flip_plan)
    a = _simulate(data, flip_plan.parent).to_json()
    b = _simulate(copy.deepcopy(data), flip_plan.parent).to_json()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b


def test_cli_reports_and_records(flip_plan, tmp_path, capsys):
    png, rep = tmp_path / "strip.png", tmp_path / "report.json"
    code = main(["simulate", str(flip_plan), "--png", str(png), "--json", str(rep)])
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("action 1 reorient puzzle_l: puzzle_l")
    report = json.loads(rep.read_text())
    assert code == (0 if report["ok"] else 1)
    fails = [line for line in out.splitlines() if line.startswith("FAIL ")]
    assert len(fails) == len(report["actions"][0]["failures"])
    assert png.stat().st_size > 1000
    assert main(["simulate", str(flip_plan), "--video", str(tmp_path / "x.mp4")]) == 2


@pytest.mark.xfail(strict=True, reason=ITEM6)
def test_puzzle_flip_panda_passes(flip_plan):
    report = _simulate(_plan(flip_plan), flip_plan.parent)
    assert report.ok, report.summary()


@pytest.mark.xfail(
    strict=True,
    reason="the UR5's Robotiq fingers are not collision-checked, issue 9 item 1; and " + ITEM6,
)
def test_puzzle_flip_ur5_passes(tmp_path):
    out = tmp_path / "plan.json"
    scene = ROOT / "examples" / "scenes" / "puzzle_flip_ur5.toml"
    assert main(["reorient", str(scene), "--object", "puzzle_l", "--json", str(out)]) == 0
    report = _simulate(_plan(out), tmp_path)
    assert report.ok, report.summary()


def _solved(task: str, folder: Path) -> Path:
    assert main(["solve", str(ROOT / "domains" / task), "--out", str(folder), "--quiet"]) == 0
    return folder / "plan.json"


@pytest.mark.parametrize(
    "task, reason",
    [
        ("packing", "item_3 (puzzle_z) goal tips over, issue 9 item 3; and " + ITEM6),
        ("packing_order", "puzzle_z's goal tips over, issue 9 item 3; and " + ITEM6),
        ("assembly", ITEM6),
        ("tool", "the drill is released 11.7 cm above the table, issue 9 item 4; and " + ITEM6),
    ],
)
def test_shipped_task_passes(task, reason, tmp_path, request):
    request.node.add_marker(pytest.mark.xfail(strict=True, reason=reason))
    plan = _solved(task, tmp_path)
    report = _simulate(_plan(plan), tmp_path)
    for a in report.actions:
        assert np.isfinite(a.final.mm)
    assert report.ok, report.summary()


def test_bench_simulate_rows(flip_plan, tmp_path, capsys):
    from tamp.bench.simulate import TABLE_KEYS
    from tamp.commands.bench import available

    assert "simulate" in available()
    out = tmp_path / "rows.json"
    argv = ["bench", "simulate", "--tasks", "--plans", str(flip_plan), "--json", str(out)]
    assert main(argv) == 0
    rows = json.loads(out.read_text())
    assert len(rows) == 1 and set(rows[0]) == set(TABLE_KEYS)
    assert rows[0]["plan_s"] > 0 and rows[0]["wall_s"] > 0
    assert rows[0]["ratio"] == pytest.approx(rows[0]["wall_s"] / rows[0]["plan_s"], rel=1e-2)
    captured = capsys.readouterr()
    assert "simulating" in captured.err and "ratio" in captured.out


def test_solve_simulate(tmp_path, capsys):
    code = main(
        ["solve", str(ROOT / "domains" / "assembly"), "--out", str(tmp_path), "--quiet",
         "--simulate"]
    )  # fmt: skip
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert any(line.startswith("action 3 (assemble block_top): block_top") for line in lines)
    fails = [line for line in lines if line.startswith("FAIL ")]
    assert code == (1 if fails else 0)
    assert main(["solve", str(ROOT / "domains" / "assembly"), "--no-motion", "--simulate"]) == 2
