"""tamp solve never hands back a plan that fails validation: an action whose trajectory is
invalid is planned again with another seed; when no seed helps, the failure names the action
and the violation, and no plan file is left behind."""

from __future__ import annotations

from pathlib import Path

import pytest

import tamp.checks.validate as validate
from lowlevel.errors import LowLevelError
from tamp.core.solve import MOTION_RETRIES, solve_task

# the slow tier: each test solves the packing task with motion
pytestmark = pytest.mark.slow

PACKING = Path(__file__).resolve().parents[3] / "domains" / "packing"


def _invalid(action: int):
    return validate.ValidationReport(
        ok=False,
        violations=(
            validate.Violation(action, "a", "1->2 free", 7, "collision", "finger vs item_3"),
        ),
        n_states_checked=1,
        motion_checked=True,
    )


def test_an_action_failing_validation_is_planned_again_with_another_seed(tmp_path, monkeypatch):
    import tamp.core.motion as motion

    real = validate.validate_plan
    calls = []
    seeds = []
    real_plan = motion.plan_action_motion

    def fake(plan, *args, **kwargs):
        calls.append(1)
        return _invalid(1) if len(calls) == 1 else real(plan, *args, **kwargs)

    def spy(world, name, plan, obstacles=None, seed=0, settings=None):
        seeds.append((name, seed))
        return real_plan(world, name, plan, obstacles=obstacles, seed=seed, settings=settings)

    monkeypatch.setattr(validate, "validate_plan", fake)
    monkeypatch.setattr(motion, "plan_action_motion", spy)
    events = []
    result = solve_task(PACKING, out_dir=tmp_path, on_event=events.append)
    assert result.ok and result.validation.ok and len(calls) == 2
    n = len(result.actions)
    assert len(seeds) == n + 1  # every action once, the invalid one again
    second = result.actions[1].object_name
    assert seeds[-1] == (second, 1000)
    assert any("fails validation" in e and "planning again" in e for e in events)
    assert (tmp_path / "plan.json").is_file()


def test_no_valid_trajectory_is_a_low_level_error_and_leaves_no_plan(tmp_path, monkeypatch):
    monkeypatch.setattr(validate, "validate_plan", lambda plan, *a, **k: _invalid(0))
    with pytest.raises(LowLevelError) as err:
        solve_task(PACKING, out_dir=tmp_path)
    msg = str(err.value)
    assert f"{MOTION_RETRIES + 1} seeds tried" in msg
    assert "1->2 free" in msg and "finger vs item_3" in msg and "(pack " in msg
    assert not (tmp_path / "plan.json").exists()
