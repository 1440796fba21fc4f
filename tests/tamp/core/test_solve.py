"""End-to-end: the shipped tasks solved by the three tiers, with motion and the validator."""

import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lowlevel.errors import InputError, SymbolicError
from tamp.core.solve import solve_task
from tamp.core.task import TaskFiles, resolve_task
from tamp.tools.cli import main
from tests.text import assert_text_close

DOMAINS = Path(__file__).resolve().parents[3] / "domains"
SOLVED = ("packing", "packing_order", "assembly", "tool")
#: The tool task's drill goal: held at the working pose, 30 mm above the nut.
DRILL_GOAL = (
    "goal = { xyz = [0.43, 0.203, 0.1175], rpy = [0.0, 1.5707963267948966, 0.0] }\n"
    "backward = [0, 0, 1]\n"
    'goal_kind = "hold"\n'
    "use = [0.008, 0.0, 0.0]"
)


DRILL_START = (
    "start = { xyz = [0.554153, -0.284986, 0.022], rpy = [-1.5707963267948966, 0.0, 0.6] }"
)


@pytest.fixture
def drill_on_table(tmp_path):
    """A quick variant of the tool task, in a copy: the drill starts standing on its battery
    and its goal is on the table (a stable release, no regrasp), so that the CLI tests can
    plan it without motion and still validate the straight joint-space replay."""
    folder = tmp_path / "tool"
    shutil.copytree(DOMAINS / "tool", folder)
    text = (folder / "scene.toml").read_text()
    assert text.count(DRILL_GOAL) == 1 and text.count(DRILL_START) == 1
    text = text.replace(
        DRILL_START, "start = { xyz = [0.452807, -0.140924, 0.0], rpy = [0.0, 0.0, 0.3] }"
    )
    table_goal = "goal = { xyz = [0.45, -0.02, 0.0], rpy = [0.0, 0.0, 1.2] }\nbackward = [0, 0, 1]"
    (folder / "scene.toml").write_text(text.replace(DRILL_GOAL, table_goal))
    return folder


def _goals_from_toml(folder: Path) -> dict[str, np.ndarray]:
    """Goal poses read straight from the scene file (rpy via scipy: R = Rz Ry Rx)."""
    data = tomllib.loads((folder / "scene.toml").read_text())
    out = {}
    for name, o in data["objects"].items():
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", o["goal"].get("rpy", [0, 0, 0])).as_matrix()
        T[:3, 3] = o["goal"]["xyz"]
        out[name] = T
    return out


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def solved(tmp_path_factory, cache_dir):
    """The tasks of :data:`SOLVED`, solved with motion: about 80 s on a loaded 2-core machine,
    in the setup of the first test that takes it (each is marked slow, and allowed 600 s)."""
    out = {}
    for task in SOLVED:
        events = []
        result = solve_task(
            DOMAINS / task,
            motion=True,
            cache_dir=cache_dir,
            on_event=events.append,
            out_dir=tmp_path_factory.mktemp(task),
        )
        out[task] = (result, events)
    return out


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("task", SOLVED)
def test_task_solves_with_motion_and_validates(solved, task):
    result, events = solved[task]
    assert result.status == "solved" and result.ok
    report = result.validation
    assert report is not None and report.ok, report.summary()
    assert report.motion_checked and report.n_states_checked > 0
    data = json.loads(result.plan_path.read_text())
    assert [a["name"] for a in data["actions"]] == [str(a.action) for a in result.actions]
    for action in data["actions"]:
        traj = action["trajectory"]
        assert (
            len(traj["q"]) == len(traj["times"]) == len(traj["holding"]) > len(action["keyposes"])
        )
        assert np.all(np.diff(traj["times"]) >= 0)
    assert data["rounds"] == result.rounds and data["symbolic_plan"]
    for tier in ("symbolic_s", "midlevel_s", "motion_s", "validation_s"):
        assert result.timings[tier] > 0
    assert any(e.startswith("mid-level: ") for e in events)
    assert any(e.startswith("motion: ") for e in events)
    assert any(e.startswith("validation: valid") for e in events)


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("task", SOLVED)
def test_final_object_poses_are_the_goals(solved, task):
    result, _ = solved[task]
    goals = _goals_from_toml(DOMAINS / task)
    robot = result.world.robot
    data = result.plan_json
    assert sorted(a["object"] for a in data["actions"]) == sorted(goals)
    for action in data["actions"]:
        keys = action["keyposes"]
        held = data["objects"][action["object"]]["goal_kind"] == "hold"
        place = [k for k in keys if k["kind"] == ("hold" if held else "place")][-1]
        transfers = [i for i, k in enumerate(keys) if k["kind"] == "pregrasp"]
        T_object_tcp = np.array(action["grasps"][len(transfers) - 1]["grasp"])
        # where the hand holds the object when it lets go: forward kinematics of the key pose
        T_world_object = robot.fk(np.array(place["q"])) @ np.linalg.inv(T_object_tcp)
        goal = goals[action["object"]]
        np.testing.assert_allclose(T_world_object[:3, 3], goal[:3, 3], atol=2e-3)
        angle = np.arccos(
            np.clip((np.trace(goal[:3, :3].T @ T_world_object[:3, :3]) - 1) / 2, -1, 1)
        )
        assert angle < 1e-2
        # the trajectory ends at home with the object released, or holding it at a held goal
        traj = action["trajectory"]
        np.testing.assert_allclose(traj["q"][-1], keys[-1]["q"], atol=1e-9)
        assert traj["holding"][-1] == held
        assert keys[-1]["kind"] == ("hold" if held else "home")


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_packing_needs_a_regrasp(solved):
    result, _ = solved["packing"]
    regrasps = {a.object_name: a.regrasps for a in result.actions}
    assert regrasps["item_2"] >= 1
    a = next(a for a in result.actions if a.object_name == "item_2")
    assert len(a.plan.keyposes) == 2 + 6 * (a.regrasps + 1)
    assert result.rounds == 1 and not result.learned


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_order_matters_problem_learns_the_blocking_fact(solved):
    result, events = solved["packing_order"]
    facts = [f.pddl for f in result.learned]
    assert "(after puzzle_z puzzle_t)" in facts
    fact = next(f for f in result.learned if f.pddl == "(after puzzle_z puzzle_t)")
    assert fact.nogood.obj == "puzzle_t" and fact.nogood.blockers == ("puzzle_z",)
    assert fact.nogood.stage == "goal"
    assert result.rounds == len(result.learned) + 1
    order = list(result.order)
    assert sorted(order) == ["puzzle_l", "puzzle_t", "puzzle_z"]
    assert order.index("puzzle_t") < order.index("puzzle_z")
    assert any("infeasible at the goal; blocked by puzzle_z" in e for e in events)
    assert result.plan_json["learned"][0]["pddl"] == "(after puzzle_z puzzle_t)"


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_assembly_follows_the_structure(solved):
    result, _ = solved["assembly"]
    assert result.order == ("block_base", "block_middle", "block_top")
    assert not result.learned


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_assembly_blocks_go_in_along_their_assembly_directions(solved):
    from midlevel.catalogue_meshes import assembly_directions

    result, _ = solved["assembly"]
    directions = assembly_directions()
    meshes = {"block_base": "interlock_base", "block_middle": "interlock_middle",
              "block_top": "interlock_top"}  # fmt: skip
    oblique = 0
    for action in result.plan_json["actions"]:
        keys = action["keyposes"]
        lower, place = keys[-4], keys[-3]
        assert (lower["kind"], place["kind"]) == ("lower", "place")
        motion = np.array(place["object_pose"])[:3, 3] - np.array(lower["object_pose"])[:3, 3]
        d = directions[meshes[action["object"]]]
        np.testing.assert_allclose(motion / np.linalg.norm(motion), d, atol=1e-3)
        oblique += abs(d[2]) < 0.99
    assert oblique == 2  # the middle and top blocks slide in obliquely


@pytest.mark.slow
def test_unsolvable_problem_ends_with_a_report(cache_dir):
    events = []
    result = solve_task(
        DOMAINS / "packing_unsolvable", motion=True, cache_dir=cache_dir, on_event=events.append
    )
    assert result.status == "unsolvable" and not result.ok
    assert result.rounds <= 3 and result.plan_json is None and not result.actions
    (fact,) = result.learned
    assert fact.nogood.obj == "item_3" and fact.nogood.blockers == ()
    assert fact.nogood.stage == "goal"
    assert "unsolvable" in result.report and "item_3" in result.report
    assert "in every context" in result.report


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_the_drill_is_held_at_its_working_pose(solved, tmp_path, cache_dir):
    """A held goal: the plan lowers the drill into its working pose (nothing under it), ends
    there holding it, closed on its grasp, after its use motion (the bit 8 mm towards the nut
    and back); the same pose as a release (goal_kind place) is refused before planning."""
    result, _ = solved["tool"]
    (action,) = result.plan_json["actions"]
    kinds = [k["kind"] for k in action["keyposes"]]
    last_transfer = kinds[len(kinds) - 1 - kinds[::-1].index("pregrasp") :]
    assert kinds[-4:] == ["lower", "hold", "use", "hold"] and "release" not in last_transfer
    hold, use, back = (np.array(k["object_pose"]) for k in action["keyposes"][-3:])
    world = result.world
    spec = world.scene.object("drill")
    np.testing.assert_allclose(hold, spec.T_world_goal, atol=1e-5)
    np.testing.assert_allclose(back, spec.T_world_goal, atol=1e-5)
    moved = use[:3, 3] - hold[:3, 3]  # along the bit (object +x), 8 mm, straight down here
    np.testing.assert_allclose(moved, spec.T_world_goal[:3, :3] @ np.array(spec.use), atol=1e-4)
    np.testing.assert_allclose(use[:3, :3], hold[:3, :3], atol=1e-4)
    # the drill lies on its side: the fingers cannot reach the handle's sides there, so the
    # plan regrasps on the table, and the geometry says so: no direct transfer exists
    assert action["regrasps"] >= 1 and kinds.count("release") == action["regrasps"]
    last = action["keyposes"][-1]
    assert last["holding"] and last["gripper_width"] == pytest.approx(action["grasps"][-1]["width"])
    solver = world.solver("drill")
    region = world.goal_region("drill")
    start = solver.evaluate_pose("start", "start", spec.T_world_start)
    goal = solver.goal_node(spec.T_world_goal, spec.backward, hold=True, region=region)
    assert len(start) > 0 and len(goal) > 0
    assert not np.intersect1d(start.grasp_ids, goal.grasp_ids).size
    # held by its handle, fingers on its sides: the goal's grasp lies in the catalogue's
    # functional region, which really restricts (the goal admits grasps outside it too)
    T_object_tcp = np.array(action["grasps"][-1]["grasp"])
    assert region.contains(T_object_tcp[None])[0]
    g = int(action["grasp_ids"][-1])
    assert region.admits(solver.grasps.subset([g]))[0]
    c = solver.grasps.contacts[g]
    closing = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    assert abs(closing[1]) >= np.cos(np.radians(20.0))  # across the handle (object y)
    anywhere = solver.goal_node(spec.T_world_goal, spec.backward, hold=True)
    assert 0 < len(goal) < len(anywhere)
    assert region.admits(solver.grasps.subset(goal.grasp_ids)).all()
    assert not region.admits(solver.grasps.subset(anywhere.grasp_ids)).all()
    folder = tmp_path / "tool"
    shutil.copytree(DOMAINS / "tool", folder)
    text = (folder / "scene.toml").read_text()
    text = "\n".join(line for line in text.splitlines() if not line.startswith("use ="))
    (folder / "scene.toml").write_text(text.replace('goal_kind = "hold"', 'goal_kind = "place"'))
    with pytest.raises(InputError) as err:
        solve_task(folder, cache_dir=cache_dir)
    assert_text_close(
        str(err.value).split(", so")[0],
        "object drill: the goal pose is not supported: its lowest point is 30.0 mm above the "
        "table and touches nothing",
    )


@pytest.mark.slow
def test_grasp_region_everywhere(tmp_path, cache_dir):
    """``applies = "everywhere"``: every grasp of the plan lies in the region. Lying on its
    side the drill cannot be taken by the handle's sides at all, which the loop proves
    (unsolvable); standing on its battery it can, and every grasp of the plan is a handle
    grasp across the handle."""
    from midlevel.resting_poses import placement_at

    folder = tmp_path / "tool"
    shutil.copytree(DOMAINS / "tool", folder)
    region = (
        "grasp_region = { lower = [-0.066, -0.016, 0.03], upper = [-0.029, 0.016, 0.10], "
        'axis = [0, 1, 0], applies = "everywhere" }\n'
    )
    scene = folder / "scene.toml"
    scene.write_text(scene.read_text() + region)
    result = solve_task(folder, motion=False, cache_dir=cache_dir)
    assert result.status == "unsolvable"
    assert "start" in result.report and "in every context" in result.report
    # standing on its battery (the placement whose support is the battery's bottom face)
    world = result.world
    solver = world.solver("drill")
    z_up = [float(p.T_world_object[2, 2]) for p in solver.placements]  # object z up
    upright = solver.placements[int(np.argmax(z_up))]
    T = placement_at(upright, (0.45, -0.25), 0.4, solver.obj.center_of_mass)
    from lowlevel.transform import matrix_to_rpy

    rpy = [float(v) for v in matrix_to_rpy(T[:3, :3])]
    lines = scene.read_text().splitlines()
    lines = [
        f"start = {{ xyz = {[float(v) for v in T[:3, 3]]}, rpy = {rpy} }}"
        if line.startswith("start =")
        else line
        for line in lines
    ]
    scene.write_text("\n".join(lines) + "\n")
    result = solve_task(folder, motion=False, cache_dir=cache_dir)
    assert result.status == "solved", result.report
    (action,) = result.plan_json["actions"]
    ids = [int(g) for g in action["grasp_ids"]]
    reg = world.goal_region("drill")
    assert reg is not None and reg.admits(result.world.solver("drill").grasps.subset(ids)).all()


def test_resolve_task_forms(tmp_path):
    files = resolve_task(DOMAINS / "tool")
    assert files.name == "tool" and files.scene.name == "scene.toml"
    triple = resolve_task((files.domain, files.problem, files.scene))
    assert triple.name == "tool" and triple.scene == files.scene
    assert resolve_task(files) is files
    with pytest.raises(InputError, match="task folder not found"):
        resolve_task(tmp_path / "nothing")
    with pytest.raises(InputError, match="lacks scene.toml"):
        (tmp_path / "t").mkdir()
        shutil.copy(files.domain, tmp_path / "t" / "domain.pddl")
        shutil.copy(files.problem, tmp_path / "t" / "problem.pddl")
        resolve_task(tmp_path / "t")


def test_pddl_objects_missing_from_the_scene(tmp_path):
    folder = tmp_path / "task"
    shutil.copytree(DOMAINS / "tool", folder)
    text = (folder / "scene.toml").read_text().replace("[objects.drill]", "[objects.hammer]")
    (folder / "scene.toml").write_text(text.replace("start = {", 'mesh = "drill"\nstart = {', 1))
    with pytest.raises(InputError, match="drill"):
        solve_task(TaskFiles("t", folder / "domain.pddl", folder / "problem.pddl",
                             folder / "scene.toml"), motion=False)  # fmt: skip


# --- the command line -------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_solve_json_summary(tmp_path, capsys, cache_dir, drill_on_table):
    out = tmp_path / "out"
    code = main(["solve", str(drill_on_table), "--out", str(out), "--no-motion", "--quiet",
                 "--json", "--cache-dir", str(cache_dir), "--png"])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0
    assert captured.err == ""
    summary = json.loads(captured.out)
    assert summary["status"] == "solved" and summary["plan"] == ["(move-to-work drill)"]
    assert summary["valid"] is True and Path(summary["plan_file"]).is_file()
    plan = json.loads((out / "plan.json").read_text())
    assert "trajectory" not in plan["actions"][0]
    assert len(summary["pictures"]) == 2
    for png in summary["pictures"]:
        data = Path(png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


@pytest.mark.slow
def test_cli_solve_progress_and_text(tmp_path, capsys, cache_dir, drill_on_table):
    code = main(["solve", "--domain", str(DOMAINS / "tool" / "domain.pddl"),
                 "--problem", str(DOMAINS / "tool" / "problem.pddl"),
                 "--scene", str(drill_on_table / "scene.toml"),
                 "--out", str(tmp_path), "--no-motion", "--cache-dir", str(cache_dir)])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0
    assert "mid-level: (move-to-work drill)" in captured.err
    assert "key poses" in captured.err and "symbolic: round 1" in captured.err
    assert "tool: solved in 1 round(s)" in captured.out
    assert (tmp_path / "plan.json").is_file()


@pytest.mark.slow
def test_cli_unsolvable_exit_status(tmp_path, capsys, cache_dir):
    code = main(["solve", str(DOMAINS / "packing_unsolvable"), "--out", str(tmp_path),
                 "--quiet", "--cache-dir", str(cache_dir)])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 1
    assert "unsolvable" in captured.out and "item_3" in captured.out
    assert not (tmp_path / "plan.json").exists()


@pytest.mark.slow
def test_cli_pddl_syntax_error_names_file_and_line(tmp_path, capsys):
    folder = tmp_path / "broken"
    shutil.copytree(DOMAINS / "tool", folder)
    lines = (folder / "problem.pddl").read_text().splitlines()
    n = next(i for i, line in enumerate(lines) if "(:init" in line)
    lines[n] = lines[n].replace("(:init", "(:init (at-start drill")  # an unclosed parenthesis
    (folder / "problem.pddl").write_text("\n".join(lines) + "\n")
    with pytest.raises(SymbolicError, match="problem.pddl"):
        solve_task(folder, motion=False)
    code = main(["solve", str(folder), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("error (symbolic): PDDL error in problem.pddl line ")
    assert err.count("\n") == 1


def test_cli_bad_arguments(tmp_path, capsys):
    assert main(["solve", str(tmp_path / "none")]) == 2
    assert "error (input): task folder not found" in capsys.readouterr().err
    assert main(["solve", str(DOMAINS / "tool"), "--scene", "x.toml"]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["solve", "--domain", str(DOMAINS / "tool" / "domain.pddl")]) == 2
    assert "--problem, --scene" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(600)
@pytest.mark.parametrize("task", SOLVED)
def test_symbolic_plan_replays_with_a_second_pddl_parser(solved, task, tmp_path):
    """The plan file holds the task as solved (learned objects and facts included): pyperplan's
    own parser and grounding replay ``symbolic_plan`` from the file alone to the goal."""
    from pyperplan.grounding import ground
    from pyperplan.pddl.parser import Parser

    result, _ = solved[task]
    data = json.loads(result.plan_path.read_text())
    (tmp_path / "domain.pddl").write_text(data["pddl"]["domain"])
    (tmp_path / "problem.pddl").write_text(data["pddl"]["problem"])
    parser = Parser(str(tmp_path / "domain.pddl"), str(tmp_path / "problem.pddl"))
    grounded = ground(parser.parse_problem(parser.parse_domain()))
    operators = {op.name: op for op in grounded.operators}
    state = grounded.initial_state
    for step in data["symbolic_plan"]:
        op = operators.get(step)
        assert op is not None, f"{step} is not an action of the written problem"
        assert op.applicable(state), f"{step} is not applicable when the plan reaches it"
        state = op.apply(state)
    assert grounded.goal_reached(state)
    if task == "packing_order":  # learned a precedence, replayable only with its counter facts
        assert data["learned"] and "c1" in data["pddl"]["problem"]


def _variant(tmp_path: Path, task: str, starts: dict[str, list[list[float]]]) -> Path:
    """A copy of ``domains/TASK`` whose objects start at ``starts`` (name -> 4x4 rows)."""
    folder = tmp_path / task
    shutil.copytree(DOMAINS / task, folder)
    lines, current = [], None
    for line in (folder / "scene.toml").read_text().splitlines():
        if line.startswith("[objects."):
            current = line.strip()[len("[objects.") : -1]
        if line.startswith("start =") and current in starts:
            line = f"start = {{ matrix = {starts[current]} }}"
        lines.append(line)
    (folder / "scene.toml").write_text("\n".join(lines) + "\n")
    return folder


@pytest.mark.slow
def test_fingers_closed_on_a_block_clear_the_block_under_it(tmp_path, cache_dir):
    """An assembly variant (other start poses, the shipped goals): holding block_middle at its
    goal, closed at the grasp width, the Panda's finger boxes reach into block_base. The grasp
    planner's hand model clears it; the mid-level must also check the robot's own fingers at
    the grasp width, else the validator finds both fingers in block_base at the place pose."""
    starts = {
        "block_base": [[-0.948400058, 0.0, 0.317076222, 0.426308793],
                       [0.317076222, 0.0, 0.948400058, -0.137098259],
                       [0.0, 1.0, 0.0, 0.02], [0.0, 0.0, 0.0, 1.0]],
        "block_middle": [[-0.469054411, -0.640297221, 0.60828236, 0.550928161],
                         [0.88316927, -0.340064182, 0.323060973, -0.056796541],
                         [0.0, 0.688749462, 0.724999434, 0.006887495], [0.0, 0.0, 0.0, 1.0]],
        "block_top": [[-0.02207172, -0.99975639, 0.0, 0.40735882],
                      [0.99975639, -0.02207172, 0.0, -0.304071719],
                      [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]],
    }  # fmt: skip
    result = solve_task(_variant(tmp_path, "assembly", starts), motion=False, cache_dir=cache_dir)
    assert result.status == "solved"
    assert result.validation is not None and result.validation.ok, result.validation.summary()


@pytest.mark.slow
def test_infeasible_holds_for_every_grasp_not_a_sample(tmp_path, cache_dir):
    """A packing variant: item_3's goal in the box admits one grasp of the 300 the regrasp
    graph samples, and no sequence of placements reaches it from this start; with every
    planned grasp one does. "Infeasible" (here: "unsolvable") must hold for all the grasps,
    so the mid-level asks again with every grasp before it says so."""
    starts = {
        "item_1": [[0.0, -0.994612828, -0.103659651, 0.414055476],
                   [0.0, -0.103659651, 0.994612828, -0.106607878],
                   [-1.0, 0.0, 0.0, 0.03], [0.0, 0.0, 0.0, 1.0]],
        "item_2": [[0.783814003, 0.0, -0.620995659, 0.592845069],
                   [0.620995659, 0.0, 0.783814003, -0.168755424],
                   [0.0, -1.0, 0.0, 0.02], [0.0, 0.0, 0.0, 1.0]],
        "item_3": [[-0.284302258, -0.284302258, 0.915611518, 0.336372537],
                   [0.647435113, 0.647435113, 0.402064109, -0.324960601],
                   [-0.707106781, 0.707106781, 0.0, 0.021213203], [0.0, 0.0, 0.0, 1.0]],
    }  # fmt: skip
    result = solve_task(_variant(tmp_path, "packing", starts), motion=False, cache_dir=cache_dir)
    assert result.status == "solved", result.report
    solver = result.world.solver("item_3")
    assert len(solver.candidate_ids) < len(solver.usable_ids)
    goal = solver.goal_node(result.world.scene.object("item_3").T_world_goal)
    assert len(goal) <= 2  # the sample's survivors at the goal: too few to connect
