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


ITEM1 = "the UR5's Robotiq fingers are not collision-checked (they hit the table), issue 9 item 1"
ITEM3 = "puzzle_z's goal tips over (centre of mass over the support edge), issue 9 item 3"
ITEM4 = "the drill is released 11.7 cm above the table, issue 9 item 4"
#: Which known defect each shipped plan shows once the jaws have time to move (None: none).
DEFECTS = {
    "puzzle_flip": None,
    "puzzle_flip_ur5": ITEM1,
    "packing": ITEM3,
    "packing_order": ITEM3,
    "assembly": None,
    "tool": ITEM4,
}
#: Time scale of the "feasible speed" variants: today's time-parameterisation has no
#: acceleration limit (the joint velocity reverses at the end of a Cartesian lift within one
#: 5 mm step), so at the plan's own speed held objects slip 2-8 mm in the hand.
SLOW = 4.0


@pytest.fixture(scope="session")
def shipped(tmp_path_factory):
    """name -> plan file of every shipped task and example scene (solved once, motion on)."""
    made: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in made:
            folder = tmp_path_factory.mktemp(name)
            if name.startswith("puzzle_flip"):
                scene = ROOT / "examples" / "scenes" / f"{name}.toml"
                out = folder / "plan.json"
                argv = ["reorient", str(scene), "--object", "puzzle_l", "--json", str(out)]
            else:
                argv = ["solve", str(ROOT / "domains" / name), "--out", str(folder), "--quiet"]
            assert main(argv) == 0
            made[name] = folder / "plan.json"
        return made[name]

    return get


def with_jaw_segments(data: dict, dwell: float = 0.3, scale: float = 1.0) -> dict:
    """``data`` with what issue 9 item 6 asks of the time-parameterisation: the arm holds
    still for ``dwell`` seconds while the jaws close at each grasp and open at each release;
    every time multiplied by ``scale``."""
    out = copy.deepcopy(data)
    keys = ("q", "gripper_width", "holding", "transfer", "keypose", "times")
    for a in out["actions"]:
        t = a["trajectory"]
        rows = [
            dict(zip(keys, vals, strict=True)) for vals in zip(*(t[k] for k in keys), strict=True)
        ]
        new, shift = [], 0.0
        for i, r in enumerate(rows):
            r = dict(r, times=r["times"] * scale + shift)
            if i > 0 and rows[i - 1]["holding"] and not r["holding"]:  # open at the place pose
                prev = new[-1]
                for dt in (1e-3, dwell):
                    new.append(
                        dict(prev, gripper_width=r["gripper_width"], holding=False,
                             transfer=-1, keypose=-1, times=prev["times"] + dt)
                    )  # fmt: skip
                shift += dwell
                r["times"] += dwell
            new.append(r)
            if i > 0 and r["holding"] and not rows[i - 1]["holding"]:  # close, arm still
                new.append(dict(r, keypose=-1, times=r["times"] + dwell))
                shift += dwell
        for k in keys:
            t[k] = [r[k] for r in new]
    return out


@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_shipped_plan_as_written(name, shipped, request):
    """Today's plans as written: the jaws move within one Cartesian step (item 6)."""
    reason = ITEM6 if DEFECTS[name] is None else f"{ITEM6}; and {DEFECTS[name]}"
    request.node.add_marker(pytest.mark.xfail(strict=True, reason=reason))
    plan = shipped(name)
    report = _simulate(_plan(plan), plan.parent)
    assert report.ok, report.summary()


@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_shipped_plan_with_jaw_segments(name, shipped, request):
    """With the jaw segments of item 6 and at a feasible speed, what remains are the known
    geometric defects; the plans without one succeed."""
    if DEFECTS[name] is not None:
        request.node.add_marker(pytest.mark.xfail(strict=True, reason=DEFECTS[name]))
    plan = shipped(name)
    report = _simulate(with_jaw_segments(_plan(plan), scale=SLOW), plan.parent)
    assert all(t.held for a in report.actions for t in a.transfers), report.summary()
    assert report.ok, report.summary()


def test_jaw_segments_show_the_tipping_goal(shipped):
    """A goal that is not stable: the shipped packing goal of puzzle_z (item_3) stands with its
    centre of mass over the support edge (issue 9 item 3); held and placed as planned, it
    tips, and the report names it with the numbers. (Once the scene is fixed, this test
    needs another unstable goal.)"""
    plan = shipped("packing")
    report = _simulate(with_jaw_segments(_plan(plan), scale=SLOW), plan.parent)
    (a,) = [a for a in report.actions if a.object == "item_3"]
    assert all(t.held for t in a.transfers)
    assert a.slip.mm < 3.0 and a.final.deg > 10.0
    assert any("item_3: final pose" in f for f in a.failures)


def test_ur5_fingers_hit_the_table(shipped):
    """The UR5's fingers drive into the table (item 1): the report names the contact."""
    plan = shipped("puzzle_flip_ur5")
    report = _simulate(with_jaw_segments(_plan(plan), scale=SLOW), plan.parent)
    a = report.actions[0]
    assert a.robot_penetration_mm > 2.0 and "finger" in a.robot_contact
    assert any("into the" in f and "finger" in f for f in a.failures)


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
    assert rows[0]["ratio"] == pytest.approx(rows[0]["wall_s"] / rows[0]["plan_s"], abs=1e-3)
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
