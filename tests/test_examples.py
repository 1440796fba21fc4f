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
