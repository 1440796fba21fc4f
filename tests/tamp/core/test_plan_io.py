"""Plans as typed objects: the file is the :class:`~tamp.core.plan.Plan` written, and reading
it gives back the same objects (round trip on every shipped plan)."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.trajectory import ActionTrajectory, MotionSegment
from midlevel.keyposes import KeyPose
from tamp.core.plan import Plan, PlanAction
from tamp.core.plan_io import load_plan, plan_from_json, plan_json, read_plan, write_plan
from tests.shipped import SHIPPED

#: every shipped task and example scene, and the plain (user-style) domains
PLANS = (*SHIPPED, "packing_plain", "workbench")


def same_json(a, b, path="plan") -> list[str]:
    """Where two JSON documents differ (numbers to 1e-12 relative; none expected)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in same_json(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} vs {len(b)} entries"]
        pairs = enumerate(zip(a, b, strict=True))
        return [d for i, (x, y) in pairs for d in same_json(x, y, f"{path}[{i}]")]
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return [] if a is b or a == b else [f"{path}: {a!r} vs {b!r}"]
    if isinstance(a, int | float) and isinstance(b, int | float):
        return [] if math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15) else [f"{path}: {a} vs {b}"]
    return [] if a == b else [f"{path}: {a!r} vs {b!r}"]


@pytest.mark.slow
@pytest.mark.parametrize("name", PLANS)
def test_every_shipped_plan_round_trips(shipped, name):
    path = shipped(name)
    data = read_plan(path)
    plan = load_plan(path)
    assert isinstance(plan, Plan)
    assert len(plan.actions) == len(data["actions"]) >= 1
    for action, entry in zip(plan.actions, data["actions"], strict=True):
        assert isinstance(action, PlanAction)
        assert all(isinstance(k, KeyPose) for k in action.keyposes)
        assert len(action.keyposes) == len(entry["keyposes"])
        assert isinstance(action.trajectory, ActionTrajectory)
        assert all(isinstance(s, MotionSegment) for s in action.trajectory.segments)
        assert action.trajectory.q.shape == np.asarray(entry["trajectory"]["q"]).shape
    # the objects written again are the file, and read again the same objects
    assert same_json(plan_json(plan), data) == []
    again = plan_from_json(json.loads(json.dumps(plan_json(plan))))
    assert same_json(plan_json(again), data) == []


@pytest.mark.slow
def test_a_written_plan_reads_back_with_relative_references(shipped, tmp_path):
    plan = load_plan(shipped("packing"))
    out = write_plan(tmp_path / "sub" / "plan.json", plan)
    back = load_plan(out)
    assert same_json(plan_json(back), plan_json(plan)) == []
    a, b = plan.actions[0], back.actions[0]
    assert np.allclose(a.grasps_in_object, b.grasps_in_object)
    assert [k.kind for k in a.keyposes] == [k.kind for k in b.keyposes]
    assert np.allclose(a.trajectory.times, b.trajectory.times)


@pytest.mark.slow
def test_reading_a_bad_plan_names_the_key(shipped):
    data = copy.deepcopy(read_plan(shipped("puzzle_flip")))
    data["actions"][0]["keyposes"][1]["colour"] = "red"
    with pytest.raises(InputError, match=r"actions\[0\]\.keyposes\[1\]\.colour"):
        plan_from_json(data)
    data = copy.deepcopy(read_plan(shipped("puzzle_flip")))
    del data["robot"]["tcp_frame"]
    with pytest.raises(InputError, match=r"robot\.tcp_frame"):
        plan_from_json(data)


def test_one_module_turns_plans_into_json():
    """No tier object writes itself: lowlevel, midlevel and the core define no ``to_json``
    and no ``*_json`` function outside :mod:`tamp.core.plan_io`."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    found = []
    for folder in ("lowlevel", "midlevel", "tamp/core", "tamp/formats"):
        for path in sorted((root / folder).rglob("*.py")):
            if path.name == "plan_io.py" and path.parent.name == "core":
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef) and (
                    node.name == "to_json" or node.name.endswith("_json")
                ):
                    found.append(f"{path.relative_to(root)}:{node.name}")
    assert found == []
