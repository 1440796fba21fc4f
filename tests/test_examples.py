"""The shipped example scripts run (from any working directory) and succeed."""

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_python_api_example(monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    module = runpy.run_path(str(EXAMPLES / "python_api.py"))
    assert module["main"]() == 0
    out = capsys.readouterr().out
    assert "regrasp(s) through start" in out and "trajectory:" in out


def test_tool_example_reports_the_drill_released_in_mid_air(monkeypatch, tmp_path, capsys):
    # the drill's working pose is a release 30 mm above the nut until the scene format has a
    # held goal kind: the example stops before planning with one input error naming it
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["tool.py", str(tmp_path / "out")])
    from lowlevel.errors import InputError

    with pytest.raises(InputError, match="object drill: the goal pose is not supported"):
        runpy.run_path(str(EXAMPLES / "tool.py"), run_name="__main__")
    assert not (tmp_path / "out" / "plan.json").exists()
