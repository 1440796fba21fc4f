"""The compiler of plain domains: the learning interface added from a geometry declaration,
checked against the hand-written shipped domains, the attachment loop and bad declarations."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from lowlevel.errors import InputError
from tamp.core.attachment import (
    Feasible,
    GeometricState,
    Infeasible,
    solve_problem_with_attachments,
)
from tamp.core.compile import check_scene, compile_task, load_declaration
from tamp.core.learning import (
    add_nogoods,
    check_learning_interface,
    geometric_actions,
    geometric_objects,
)
from tamp.core.pddl import GroundAction, load_problem, problem_pddl
from tamp.core.scene import load_scene
from tamp.core.symbolic import task_plan_is_valid
from tests.text import assert_text_close

DOMAINS = Path(__file__).resolve().parents[3] / "domains"
PLAIN = DOMAINS / "packing_plain"
WORKBENCH = DOMAINS / "workbench"


def plain_problem_text(shipped: Path, domain_name: str) -> str:
    """The shipped problem written plainly: its (at-start ...) and (waiting ... c0) facts
    struck out, its :domain renamed."""
    text = re.sub(r";[^\n]*", "", shipped.read_text())
    text = re.sub(r"\((?:at-start \w+|waiting \w+ c0)\)", "", text)
    return re.sub(r"\(:domain \w+\)", f"(:domain {domain_name})", text)


def plain_copy(tmp_path: Path, shipped: str) -> Path:
    """A task folder: packing_plain's domain and declaration, the shipped task's problem
    written plainly and its scene."""
    folder = tmp_path / f"{shipped}_plain"
    folder.mkdir()
    for name in ("domain.pddl", "geometry.toml"):
        shutil.copyfile(PLAIN / name, folder / name)
    shutil.copyfile(DOMAINS / shipped / "scene.toml", folder / "scene.toml")
    problem = plain_problem_text(DOMAINS / shipped / "problem.pddl", "packing-plain")
    assert "at-start" not in problem and "waiting" not in problem
    (folder / "problem.pddl").write_text(problem)
    return folder


def compiled(folder: Path):
    return compile_task(
        folder / "domain.pddl", folder / "problem.pddl", load_declaration(folder / "geometry.toml")
    )


def write_task(tmp_path: Path, domain: str, problem: str, geometry: str) -> Path:
    folder = tmp_path / "task"
    folder.mkdir(exist_ok=True)
    (folder / "domain.pddl").write_text(domain)
    (folder / "problem.pddl").write_text(problem)
    (folder / "geometry.toml").write_text(geometry)
    return folder


WB_DOMAIN = (WORKBENCH / "domain.pddl").read_text()
WB_PROBLEM = (WORKBENCH / "problem.pddl").read_text()
WB_GEOMETRY = (WORKBENCH / "geometry.toml").read_text()


# --- the compiled task is the hand-written one --------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("shipped", ["packing", "packing_order", "packing_unsolvable"])
def test_plain_packing_compiles_to_the_shipped_task(tmp_path, shipped):
    task = compiled(plain_copy(tmp_path, shipped))
    reference = load_problem(DOMAINS / shipped / "domain.pddl", DOMAINS / shipped / "problem.pddl")
    assert problem_pddl(task.problem) == problem_pddl(reference)
    assert task.moved_type == "item" and not task.renamed
    check_learning_interface(task.problem)


def test_shipped_plain_folder_is_packing():
    assert problem_pddl(compiled(PLAIN).problem) == problem_pddl(
        load_problem(DOMAINS / "packing" / "domain.pddl", DOMAINS / "packing" / "problem.pddl")
    )


def test_learned_facts_go_into_a_compiled_problem():
    """The attachment loop on a compiled problem: a rule oracle rejects the first plan's last
    item once its first item is placed, so the loop learns (after first last) and the
    accepted order respects it."""
    problem = compiled(PLAIN).problem
    free = solve_problem_with_attachments(problem, Accept(), engine="pyperplan", fallback=None)
    first, last = free.plan[0].obj, free.plan[-1].obj

    class Oracle:
        def check(self, action, state: GeometricState):
            if action.obj == last and first in state.placed:
                return Infeasible(f"no grasp of {last} at the goal", (first,), "goal")
            return Feasible(action)

    result = solve_problem_with_attachments(problem, Oracle(), engine="pyperplan", fallback=None)
    order = [a.obj for a in result.plan]
    assert result.status == "solved" and sorted(order) == ["item_1", "item_2", "item_3"]
    assert order.index(last) < order.index(first)
    assert [f.pddl for f in result.learned] == [f"(after {first} {last})"]
    assert task_plan_is_valid(result.problem, result.symbolic_plan)
    assert {a.name for a in result.symbolic_plan} <= {"pack", "satisfy"}
    assert "satisfy" in {a.name for a in result.symbolic_plan}  # the learned fact was met
    assert {a.name for a in result.plan} == {"pack"}  # the user's plan: their own actions


class Accept:
    def check(self, action, state):
        return Feasible(action)


def test_moved_object_need_not_be_the_first_parameter():
    task = compiled(WORKBENCH)
    problem = task.problem
    assert geometric_actions(problem) == {"store": 1, "use-tool": 0}
    assert task.moved_type == "thing"
    assert geometric_objects(problem) == ("block", "drill")  # the spot is no movable object
    ng = add_nogoods(problem, [])  # the interface is complete: nogoods can be written
    check_learning_interface(ng)
    result = solve_problem_with_attachments(problem, Accept(), engine="pyperplan")
    assert [str(a) for a in result.plan] == ["(store shelf block)", "(use-tool drill)"]
    assert [a.obj for a in result.plan] == ["block", "drill"]


def test_ground_action_moved_object():
    assert GroundAction("store", ("shelf", "block"), 1).obj == "block"
    assert GroundAction("pack", ("a", "s")).obj == "a"
    assert str(GroundAction("store", ("shelf", "block"), 1)) == "(store shelf block)"


# --- names the interface uses ------------------------------------------------------------------
def test_a_user_predicate_named_placed_is_renamed(tmp_path):
    domain = WB_DOMAIN.replace("(bench-clear)", "(placed)")
    folder = write_task(tmp_path, domain, WB_PROBLEM, WB_GEOMETRY)
    task = compiled(folder)
    assert task.renamed == {"placed": "user-placed"}
    assert task.notes() == [
        "geometry.toml: the domain's name 'placed' is 'user-placed' in the compiled task "
        "(the learning interface uses the name)"
    ]
    assert task.problem.has_fluent("user-placed") and task.problem.fluent("placed").arity == 1
    assert geometric_actions(task.problem) == {"store": 1, "use-tool": 0}


def test_a_type_named_count_is_renamed(tmp_path):
    domain = WB_DOMAIN.replace("spot)", "count)").replace("?s - spot", "?s - count")
    problem = WB_PROBLEM.replace("shelf - spot", "shelf - count")
    task = compiled(write_task(tmp_path, domain, problem, WB_GEOMETRY))
    assert task.renamed == {"count": "user-count"}
    assert task.problem.object("shelf").type.name == "user-count"


@pytest.mark.parametrize("name", ["satisfy", "unblock"])
def test_an_action_named_like_the_bookkeeping_is_an_error(tmp_path, name):
    domain = WB_DOMAIN.replace("use-tool", name)
    geometry = WB_GEOMETRY.replace("use-tool", name)
    with pytest.raises(InputError, match=rf"domain.pddl: action {name}: the learning interface"):
        compiled(write_task(tmp_path, domain, WB_PROBLEM, geometry))


def test_a_domain_with_the_interface_and_a_declaration(tmp_path):
    folder = tmp_path / "both"
    shutil.copytree(DOMAINS / "packing", folder)
    shutil.copyfile(PLAIN / "geometry.toml", folder / "geometry.toml")
    with pytest.raises(InputError, match="already carries the learning interface"):
        compiled(folder)


# --- bad declarations --------------------------------------------------------------------------
BAD = [
    (
        WB_GEOMETRY.replace("[actions.store]", "[actions.stow]"),
        "geometry.toml: actions.stow: the domain has no action stow (its actions: store, use-tool)",
    ),
    (
        WB_GEOMETRY.replace('object = "?p"', 'object = "?q"'),
        "geometry.toml: actions.store.object: action store has no parameter ?q (its "
        "parameters: ?s, ?p)",
    ),
    (
        WB_GEOMETRY.replace('object = "?p"', 'objects = "?p"'),
        "geometry.toml: actions.store.objects: unknown key (did you mean 'object'?)",
    ),
    (
        WB_GEOMETRY.replace('kind = "place"', 'kind = "drop"'),
        "geometry.toml: actions.store.kind: expected one of 'place', 'insert' or 'hold', "
        "got 'drop'",
    ),
    (
        WB_GEOMETRY.replace('format = "reorient-geometry/1"', 'format = "reorient-geometry/9"'),
        "geometry.toml: unknown geometry format 'reorient-geometry/9' (this version reads "
        "'reorient-geometry/1')",
    ),
    (
        WB_GEOMETRY.split("[actions.use-tool]")[0],
        "geometry.toml: the domain's actions use-tool are not declared: declare every action "
        "of the domain as geometric (the validator counts every plan step but the "
        "bookkeeping as a motion)",
    ),
]


@pytest.mark.parametrize(("geometry", "message"), BAD)
def test_bad_declarations_are_one_line_errors(tmp_path, geometry, message):
    folder = write_task(tmp_path, WB_DOMAIN, WB_PROBLEM, geometry)
    with pytest.raises(InputError) as err:
        compiled(folder)
    assert str(err.value) == message


def test_moved_types_without_a_common_supertype(tmp_path):
    domain = WB_DOMAIN.replace("(:types part tool - thing", "(:types part tool")
    with pytest.raises(InputError) as err:
        compiled(write_task(tmp_path, domain, WB_PROBLEM, WB_GEOMETRY))
    assert str(err.value) == (
        "geometry.toml: the geometric actions move objects of the types part, tool, which "
        "have no common supertype: declare one (part tool - movable)"
    )


def test_the_moved_type_holds_only_moved_objects(tmp_path):
    domain = WB_DOMAIN.replace("\n          spot)", "\n          spot - thing)")
    assert domain != WB_DOMAIN
    with pytest.raises(InputError) as err:
        compiled(write_task(tmp_path, domain, WB_PROBLEM, WB_GEOMETRY))
    assert str(err.value) == (
        "geometry.toml: the moved objects' type thing also holds shelf, which no geometric "
        "action moves: give the moved objects a type of their own"
    )


def test_not_toml(tmp_path):
    folder = write_task(tmp_path, WB_DOMAIN, WB_PROBLEM, "[actions.store\n")
    with pytest.raises(InputError, match=r"^geometry.toml: not valid TOML: "):
        compiled(folder)


# --- the declaration against the scene ---------------------------------------------------------
def _scene(tmp_path: Path, old: str, new: str):
    text = (WORKBENCH / "scene.toml").read_text()
    assert text.count(old) == 1
    path = tmp_path / "scene.toml"
    path.write_text(text.replace(old, new))
    return load_scene(path), path


def test_the_shipped_declaration_fits_its_scene():
    check_scene(compiled(WORKBENCH), load_scene(WORKBENCH / "scene.toml"), WORKBENCH / "scene.toml")


def test_hold_needs_a_held_goal(tmp_path):
    scene, path = _scene(tmp_path, 'goal_kind = "hold"\nuse = [0.008, 0.0, 0.0]', "")
    with pytest.raises(InputError) as err:
        check_scene(compiled(WORKBENCH), scene, path)
    assert str(err.value) == (
        "geometry.toml: actions.use-tool.kind: 'hold' needs goal_kind = 'hold' but scene.toml "
        "gives drill goal_kind = 'place'"
    )


def test_place_needs_a_released_goal(tmp_path):
    geometry = WB_GEOMETRY.replace('kind = "hold"', 'kind = "place"')
    task = compiled(write_task(tmp_path, WB_DOMAIN, WB_PROBLEM, geometry))
    scene = load_scene(WORKBENCH / "scene.toml")
    with pytest.raises(InputError, match="'place' needs goal_kind = 'place' but scene.toml "):
        check_scene(task, scene, WORKBENCH / "scene.toml")


def test_place_lowers_from_above_insert_goes_in_slanted(tmp_path):
    slanted = "rpy = [0.0, 0.0, 1.0] }\nbackward = [-0.7071067811865476, 0.0, 0.7071067811865476]"
    scene, path = _scene(tmp_path, "rpy = [0.0, 0.0, 1.0] }", slanted)
    with pytest.raises(InputError) as err:
        check_scene(compiled(WORKBENCH), scene, path)
    assert_text_close(
        str(err.value),
        "geometry.toml: actions.store.kind: 'place' lowers block from above, but scene.toml "
        "gives it a slanted backward direction [-0.707, 0.0, 0.707]: declare kind = 'insert'",
    )
    geometry = WB_GEOMETRY.replace('kind = "place"', 'kind = "insert"')
    check_scene(compiled(write_task(tmp_path, WB_DOMAIN, WB_PROBLEM, geometry)), scene, path)


def test_an_object_the_scene_does_not_have(tmp_path):
    problem = WB_PROBLEM.replace("block - part", "block bolt - part")
    task = compiled(write_task(tmp_path, WB_DOMAIN, problem, WB_GEOMETRY))
    with pytest.raises(InputError) as err:
        check_scene(task, load_scene(WORKBENCH / "scene.toml"), WORKBENCH / "scene.toml")
    assert str(err.value) == (
        "geometry.toml: actions.store.object: ?p may be bolt, which scene.toml does not have "
        "(its objects: block, drill)"
    )


# --- the format ----------------------------------------------------------------------------------
@pytest.mark.parametrize("folder", [PLAIN, WORKBENCH], ids=lambda p: p.name)
def test_shipped_declarations_match_the_printed_schema(capsys, folder):
    import tomllib

    from tamp.formats import GEOMETRY_FORMAT
    from tests.tamp.formats.test_formats import object_schemas, printed_schema, schema_errors

    schema = printed_schema(capsys, "geometry")
    assert schema["$id"].endswith(GEOMETRY_FORMAT)
    assert all(o.get("additionalProperties") is False for o in object_schemas(schema))
    data = tomllib.loads((folder / "geometry.toml").read_text())
    assert schema_errors(data, schema, schema) == []
    bad = {**data, "action": {}}
    assert schema_errors(bad, schema, schema) == ["$: additional property 'action'"]
    assert load_declaration(folder / "geometry.toml").actions  # and the loader reads it
