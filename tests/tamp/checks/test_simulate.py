"""The physics simulator (`tamp simulate`): independence, bad input, shipped plans, plans
that must fail.

Shipped plans are made once per session (motion planned) and simulated in MuJoCo; each must
pass. Plans that must fail are shipped plans with the world changed under them: the
table lowered (the grasp closes in the air, the release happens above the table), raised (the
fingers drive into it) or with a pit under the goal (the object tips).
"""

from __future__ import annotations

import ast
import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tamp.checks.simulate import (
    FINAL_MAX_MM,
    HELD_MAX_MM,
    simulate_plan,
)
from tamp.formats import parse_plan
from tamp.tools.cli import main
from tests.shipped import SHIPPED

ROOT = Path(__file__).resolve().parents[3]
FORBIDDEN = ("midlevel", "tamp.core.world", "tamp.core.motion", "tamp.core.oracle", "tamp.core.scene",
             "tamp.core.plan_io", "tamp.checks.validate")  # fmt: skip


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_simulator_imports_no_planner_code():
    files = sorted((ROOT / "tamp" / "checks" / "simulate").glob("*.py"))
    assert len(files) >= 4
    for path in files:
        for name in _imports(path):
            bad = name.startswith(FORBIDDEN) or (
                name.startswith("lowlevel") and name != "lowlevel.errors"
            )
            assert not bad, f"{path.name} imports {name}"


def test_import_is_lazy():
    code = "import sys, tamp.checks.simulate, tamp.tools.commands.simulate; print('mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture(scope="session")
def flip_plan(tmp_path_factory) -> Path:
    """The Panda puzzle_flip scene's plan (reorient, motion planned: a second or two without a
    warm cache, so the tests that take it are marked slow)."""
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_deterministic(flip_plan):
    data = _plan(flip_plan)
    a = _simulate(data, flip_plan.parent).to_json()
    b = _simulate(copy.deepcopy(data), flip_plan.parent).to_json()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b


@pytest.mark.slow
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


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_plan_holds_up_in_physics(name, shipped):
    """Every shipped plan as written: grasps hold, nothing slips, tips, slides or is pushed."""
    plan = shipped(name)
    report = _simulate(_plan(plan), plan.parent)
    assert all(t.held for a in report.actions for t in a.transfers), report.summary()
    assert report.ok, report.summary()


@pytest.mark.slow
def test_held_tool_does_not_creep_while_the_arm_is_still(shipped):
    """The drill held at its working pose, the arm still for 3 s more: it stays in the hand.

    Its weight acts along the grasp axis and twists it about the approach axis (0.04 N m), far
    inside what 70 N fingers at mu = 0.3 hold. A light simulated arm that the held object's
    weight moves within a step, set back by the controller at the next, ratcheted the drill
    through the fingers at 0.7 mm/s whatever the friction; the hand must hold it to 0.1 mm."""
    import copy

    import mujoco
    import numpy as np

    from tamp.checks.simulate.control import _sample, run_plan
    from tamp.checks.simulate.model import build_model

    plan_path = shipped("tool")
    plan = parse_plan(_plan(plan_path))
    sim = build_model(plan, base_dir=plan_path.parent)
    last: dict = {}
    run_plan(sim, plan, lambda data, i, t: last.__setitem__("data", data))
    data = copy.copy(last["data"])
    q = data.qpos[sim.arm_qpos].copy()

    def tcp_in_object() -> np.ndarray:
        s = _sample(sim, data)
        return np.linalg.solve(s.objects["drill"], s.tcp)[:3, 3]

    before = tcp_in_object()
    for _ in range(int(3.0 / sim.model.opt.timestep)):
        data.qpos[sim.arm_qpos], data.qvel[sim.arm_dof] = q, 0.0
        data.ctrl[sim.arm_pos_act], data.ctrl[sim.arm_vel_act] = q, 0.0
        data.ctrl[sim.finger_act] = 0.0
        mujoco.mj_step(sim.model, data)
    assert np.linalg.norm(tcp_in_object() - before) < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("name", ["puzzle_flip", "puzzle_flip_ur5"])
def test_jaws_open_when_the_plan_opens_them(name, shipped):
    """At each release the fingers follow the plan's jaw timing: by the end of the plan's
    opening step (arm still) they are at least half-way open. A finger command left wound
    down to the closed width while squeezing kept the Robotiq jaws shut for 0.3 s after
    the plan opened them, so the retreat dragged the part 2.9 mm off its spot."""
    import numpy as np

    from tamp.checks.simulate.control import run_plan
    from tamp.checks.simulate.model import build_model

    plan_path = shipped(name)
    plan = parse_plan(_plan(plan_path))
    sim = build_model(plan, base_dir=plan_path.parent)
    widths: dict[int, list[tuple[float, float]]] = {}

    def record(data, i, t):
        if i >= 0:
            widths.setdefault(i, []).append((t, 2 * float(data.qpos[sim.finger_qpos].mean())))

    run_plan(sim, plan, record)
    checked = 0
    for i, action in enumerate(plan.actions):
        traj = action.trajectory
        times = np.asarray(traj.times) - traj.times[0]
        hold = np.asarray(traj.holding)
        w_plan = np.asarray(traj.gripper_width)
        rec = np.asarray(widths[i])
        for k in np.flatnonzero(hold[:-1] & ~hold[1:]):  # waypoint k holds, k + 1 is open
            t_open = times[k + 1] + 0.01
            w_sim = rec[np.searchsorted(rec[:, 0], t_open), 1]
            assert w_sim >= 0.5 * (w_plan[k] + w_plan[k + 1]), (k, w_sim, w_plan[k : k + 2])
            checked += 1
    assert checked >= 2


def _box_mesh(lower, upper, minus=None) -> dict:
    """A plan ``geometry`` entry: the box ``lower``..``upper`` (m), less the box ``minus``."""
    import trimesh

    mesh = trimesh.creation.box(bounds=[lower, upper])
    if minus is not None:
        mesh = mesh.difference(trimesh.creation.box(bounds=minus))
    return {"vertices": mesh.vertices.tolist(), "faces": mesh.faces.tolist()}


@pytest.mark.slow
def test_goal_over_a_pit_tips_and_is_reported(flip_plan):
    """An unstable goal: the table of the puzzle_flip plan gets a pit under the part of the
    goal that holds the centre of mass (support only 3 mm beyond it on one side); the block is
    held and placed as planned, tips at the release, and the report says by how much."""
    import numpy as np
    import trimesh

    data = _plan(flip_plan)
    obj = data["objects"]["puzzle_l"]
    mesh = trimesh.Trimesh(obj["geometry"]["vertices"], obj["geometry"]["faces"])
    com = (np.array(obj["goal_pose"]) @ np.r_[mesh.center_mass, 1.0])[:3]
    slab = ([0.2, -0.8, -0.05], [1.2, 0.8, 0.0])
    pit = ([com[0] - 0.1, com[1] - 0.09, -0.02], [com[0] + 0.003, com[1] + 0.09, 0.01])
    data["world"]["table_z"] = None
    data["world"]["obstacles"].append(
        {"name": "table_with_pit", "mesh": "table_with_pit", "pose": np.eye(4).tolist(),
         "geometry": _box_mesh(*slab, minus=pit)}
    )  # fmt: skip
    report = _simulate(data, flip_plan.parent)
    (a,) = report.actions
    assert all(t.held for t in a.transfers) and a.slip.mm < 3.0
    assert a.final.deg > 10.0 and not report.ok
    assert any("puzzle_l: final pose" in f for f in a.failures)


@pytest.mark.slow
def test_fingers_driven_into_the_table_are_reported(shipped):
    """The table 6 mm higher than the UR5 plan assumed (objects raised with it): the fingers
    drive into it at the grasp, and the report names the contact and the depth."""
    data = _plan(shipped("puzzle_flip_ur5"))
    data["world"]["table_z"] = 0.006
    for obj in data["objects"].values():
        for key in ("start_pose", "goal_pose"):
            if obj[key] is not None:
                obj[key][2][3] += 0.006
    report = _simulate(data, shipped("puzzle_flip_ur5").parent)
    a = report.actions[0]
    assert a.robot_penetration_mm > 2.0 and "finger" in a.robot_contact
    assert any("into the" in f and "finger" in f for f in a.failures)


@pytest.mark.slow
def test_bench_simulate_rows(flip_plan, tmp_path, capsys):
    from tamp.tools.bench.simulate import TABLE_KEYS
    from tamp.tools.commands.bench import available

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


@pytest.mark.slow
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


def _with_pit_under(data: dict, T_release, inside: float) -> dict:
    """``data`` with the table replaced by a slab that has a pit under the release pose
    ``T_release`` of puzzle_l: the slab ends ``inside`` metres (negative: beyond) past the
    centre of mass in -x, so the block rests on a strip whose edge is that far from it."""
    import numpy as np
    import trimesh

    data = copy.deepcopy(data)
    obj = data["objects"]["puzzle_l"]
    mesh = trimesh.Trimesh(obj["geometry"]["vertices"], obj["geometry"]["faces"])
    com = (np.asarray(T_release) @ np.r_[mesh.center_mass, 1.0])[:3]
    slab = ([0.2, -0.8, -0.05], [1.2, 0.8, 0.0])
    pit = ([com[0] - 0.1, com[1] - 0.09, -0.02], [com[0] - inside, com[1] + 0.09, 0.01])
    data["world"]["table_z"] = None
    data["world"]["obstacles"].append(
        {"name": "table_with_pit", "mesh": "table_with_pit", "pose": np.eye(4).tolist(),
         "geometry": _box_mesh(*slab, minus=pit)}
    )  # fmt: skip
    return data


def _independent_margin(data: dict, T) -> tuple[float, float]:
    """The margin (m) and tipping angle (deg) of puzzle_l at pose ``T`` on the table, by hand:
    its vertices within 0.5 mm of the lowest, their 2-D hull (scipy), the centre of mass's
    distance to its nearest edge, over the centre of mass's height."""
    import numpy as np
    import trimesh
    from scipy.spatial import ConvexHull

    obj = data["objects"]["puzzle_l"]
    mesh = trimesh.Trimesh(obj["geometry"]["vertices"], obj["geometry"]["faces"])
    T = np.asarray(T)
    V = mesh.vertices @ T[:3, :3].T + T[:3, 3]
    low = V[V[:, 2] <= V[:, 2].min() + 5e-4]
    com = T[:3, :3] @ mesh.center_mass + T[:3, 3]
    eq = ConvexHull(low[:, :2]).equations
    margin = float(-np.max(eq[:, :2] @ com[:2] + eq[:, 2]))
    return margin, float(np.degrees(np.arctan2(margin, com[2] - V[:, 2].min())))


@pytest.mark.slow
def test_releases_report_their_support_and_a_small_tilt_does_not_tip_them(flip_plan):
    """Every release of the puzzle_flip plan states its support (from MuJoCo's contacts) as
    computed by hand from the planned release pose; set turning at 60 deg/s towards the
    nearest edge just after the hand lets go (a knife edge of 0.5 mm tips so, see below),
    each falls back and stays put."""
    import numpy as np

    data = _plan(flip_plan)
    report = simulate_plan(parse_plan(data), base_dir=flip_plan.parent, release_tilt=np.radians(60))
    assert report.ok, report.summary()
    (a,) = report.actions
    releases = [k for k in data["actions"][0]["keyposes"] if k["kind"] == "release"]
    assert len(a.transfers) == len(releases) >= 2
    for t, k in zip(a.transfers, releases, strict=True):
        margin, tip = _independent_margin(data, k["object_pose"])
        assert t.release_margin_mm == pytest.approx(1000 * margin, abs=0.6)
        assert t.release_tip_deg == pytest.approx(tip, abs=1.5)
        assert t.rest.mm < 5.0 and t.rest.deg < 5.0


@pytest.mark.slow
@pytest.mark.parametrize("release", [0, 1], ids=["regrasp spot", "goal"])
def test_a_knife_edge_release_topples_and_fails_naming_its_margin(flip_plan, release):
    """The release at the regrasp spot, or at the goal, over a pit whose edge passes 0.5 mm
    from the centre of mass (a tipping angle of about 3 degrees), with the small tilt that
    the plan's own releases survive (60 deg/s, the test above): the block topples and the
    plan fails there: 'does not stay put', with the support the release had."""
    import numpy as np

    data = _plan(flip_plan)
    releases = [k for k in data["actions"][0]["keyposes"] if k["kind"] == "release"]
    knife = parse_plan(_with_pit_under(data, releases[release]["object_pose"], 5e-4))
    report = simulate_plan(knife, base_dir=flip_plan.parent, release_tilt=np.radians(60))
    (a,) = report.actions
    assert not report.ok
    t = a.transfers[release]
    assert t.held and t.rest.deg > 10.0
    (line,) = [f for f in a.failures if f"after release {release + 1} " in f]
    assert "does not stay put" in line and "released with " in line
    if t.release_margin_mm is not None and t.release_margin_mm > -1e9:
        assert t.release_margin_mm < 1.5 and t.release_tip_deg < 8.0
