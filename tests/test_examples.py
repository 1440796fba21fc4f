"""The shipped example scripts run (from any working directory) and succeed."""

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.slow
def test_python_api_example(monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    module = runpy.run_path(str(EXAMPLES / "python_api.py"))
    assert module["main"]() == 0
    out = capsys.readouterr().out
    assert "regrasp(s) through start" in out and "trajectory:" in out


@pytest.mark.slow
def test_tool_example_solves_and_validates(monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["tool.py", str(tmp_path / "out")])
    with pytest.raises(SystemExit) as info:
        runpy.run_path(str(EXAMPLES / "tool.py"), run_name="__main__")
    assert info.value.code == 0
    assert (tmp_path / "out" / "plan.json").is_file()
    assert "validation: valid" in capsys.readouterr().out


@pytest.mark.slow
def test_own_robots_plan_validate_and_simulate(tmp_path, capsys):
    # three arms from example-robot-data with catalogue grippers (a reorientation and the
    # packing task each) and the UR5 by its URDF with the example gripper by its URDF
    module = runpy.run_path(str(EXAMPLES / "own_robots.py"))
    names = [t.name for t in module["tasks"]()]
    for arm in ("xarm7", "kinova", "ur10"):
        assert f"{arm}/flip" in names and f"{arm}/packing" in names
    assert module["main"]([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    from tamp.tools.cli import main

    for name in names:
        line = next(row for row in out.splitlines() if row.startswith(name + " "))
        assert line.split()[1] == "yes" and line.split()[-1] == "yes", line
        robot, kind = name.split("/")
        plan = tmp_path / robot / kind / "plan.json"
        assert main(["validate", str(plan)]) == 0, name


@pytest.mark.slow
@pytest.mark.parametrize(
    "example, uses",
    [
        ("examples/arms/flip_handover.toml", "handover"),
        ("examples/arms/flip_table.toml", "table regrasp"),
    ],
)
def test_two_arm_flips_plan_validate_and_simulate(tmp_path, capsys, example, uses):
    from tamp.tools.cli import main

    root = EXAMPLES.parent
    plan = tmp_path / "plan.json"
    argv = ["reorient", str(root / example), "--object", "puzzle_l", "--json", str(plan)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "validation: valid" in out and f"1 {uses}(s)" in out, out
    assert main(["simulate", str(plan)]) == 0
    assert "never dropped" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv, expected",
    [
        (["solve", "domains/handover"], "handover at h"),
        (["solve", "--domain", "domains/packing/domain.pddl", "--problem",
          "domains/packing/problem.pddl", "--scene", "examples/arms/packing_two_arms.toml"],
         "(pack item_1 slot_1)"),
    ],
)  # fmt: skip
def test_two_arm_tasks_solve_validate_and_simulate(tmp_path, capsys, monkeypatch, argv, expected):
    # the handover domain (only the left arm reaches the start, only the right the goal) and
    # packing with two arms (either arm may pack any block)
    from tamp.tools.cli import main

    monkeypatch.chdir(EXAMPLES.parent)
    assert main([*argv, "--out", str(tmp_path), "--quiet", "--simulate"]) == 0
    out = capsys.readouterr().out
    assert "validation: valid" in out and "moving in" in out, out
    assert expected in out, out
    assert "simulation: all" in out and "succeeded" in out, out
