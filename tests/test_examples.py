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
