"""A task of one's own end to end: plain domains with a geometry declaration, solved by the
three tiers and the validator, with the same plans as the hand-written shipped domains."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from lowlevel.errors import InputError, SymbolicError
from tamp.core.solve import solve_task
from tamp.core.task import resolve_task
from tamp.tools.cli import main
from tests.tamp.core.test_compile import plain_copy

DOMAINS = Path(__file__).resolve().parents[3] / "domains"


def without_timings(data):
    """``data`` without its timings (every ``timings`` and ``*time_s`` entry, e.g. a motion
    segment's ``planning_time_s``): the only parts that may differ."""
    if isinstance(data, dict):
        return {
            k: without_timings(v)
            for k, v in data.items()
            if k != "timings" and not k.endswith("time_s")
        }
    if isinstance(data, list):
        return [without_timings(v) for v in data]
    return data


def solve_plain(folder: Path, tmp_path: Path) -> dict:
    """Solve ``folder`` with a result cache of its own (nothing shared with the shipped
    task's solve), motion on, seed 0; the written plan file."""
    out = tmp_path / "out"
    argv = ["solve", str(folder), "--out", str(out), "--quiet", "--seed", "0"]
    assert main([*argv, "--cache-dir", str(tmp_path / "cache")]) == 0
    return json.loads((out / "plan.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("shipped_task", ["packing", "packing_order"])
def test_plain_domain_gives_the_shipped_plan(shipped, tmp_path, shipped_task):
    """The packing domain without its bookkeeping, declared and compiled, gives the plan of
    the shipped domain (timings aside), learned facts included for packing_order."""
    reference = json.loads(shipped(shipped_task).read_text())
    folder = DOMAINS / "packing_plain" if shipped_task == "packing" else None
    plan = solve_plain(folder or plain_copy(tmp_path, shipped_task), tmp_path)
    assert without_timings(plan) == without_timings(reference)
    if shipped_task == "packing_order":  # learning happened, and the same facts were learned
        assert [f["pddl"] for f in plan["learned"]] == ["(after puzzle_z puzzle_t)"]
        assert "(after puzzle_z puzzle_t)" in plan["pddl"]["problem"]


@pytest.mark.slow
def test_a_domain_of_ones_own_solves_and_validates(tmp_path):
    """domains/workbench: two moved objects of two types, one released on the table, one held
    at its working pose, the moved object of store its second parameter; no bookkeeping in
    the domain. The plan names only the user's actions; the validator replays it."""
    result = solve_task(DOMAINS / "workbench", out_dir=tmp_path)
    assert result.ok and result.validation.ok
    assert [str(a.action) for a in result.actions] == ["(store shelf block)", "(use-tool drill)"]
    assert result.order == ("block", "drill")
    assert [str(a) for a in result.symbolic_plan] == ["(store shelf block)", "(use-tool drill)"]
    assert result.summary()["plan"] == ["(store shelf block)", "(use-tool drill)"]
    data = json.loads(result.plan_path.read_text())
    assert data["symbolic_plan"] == ["(store shelf block)", "(use-tool drill)"]
    assert "(placed ?x - thing)" in data["pddl"]["domain"]  # the domain as solved: compiled
    assert "(waiting drill c0)" in data["pddl"]["problem"]
    assert [a["object"] for a in data["actions"]] == ["block", "drill"]
    assert main(["validate", str(result.plan_path)]) == 0  # replayed again, from the file


def test_a_plain_domain_without_its_declaration(tmp_path):
    folder = tmp_path / "undeclared"
    shutil.copytree(DOMAINS / "workbench", folder)
    (folder / "geometry.toml").unlink()
    with pytest.raises(SymbolicError, match="lacks the learning interface.*geometry.toml"):
        solve_task(folder, motion=False, use_cache=False)


def test_a_bad_declaration_stops_before_planning(tmp_path, capsys):
    folder = tmp_path / "bad"
    shutil.copytree(DOMAINS / "workbench", folder)
    text = (folder / "geometry.toml").read_text().replace('kind = "hold"', 'kind = "place"')
    (folder / "geometry.toml").write_text(text)
    assert main(["solve", str(folder), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "error (input): geometry.toml: actions.use-tool.kind: 'place' needs goal_kind = "
        "'place' but scene.toml gives drill goal_kind = 'hold'"
    )


def test_resolve_task_finds_the_declaration(tmp_path):
    wb = DOMAINS / "workbench"
    assert resolve_task(wb).geometry == wb / "geometry.toml"
    assert resolve_task(DOMAINS / "packing").geometry is None
    triple = (wb / "domain.pddl", wb / "problem.pddl", wb / "scene.toml")
    assert resolve_task(triple).geometry == wb / "geometry.toml"  # beside the domain
    other = tmp_path / "g.toml"
    other.write_text("")
    assert resolve_task((*triple, other)).geometry == other
    with pytest.raises(InputError, match="geometry declaration not found"):
        resolve_task((*triple, tmp_path / "none.toml"))


PAIR_DOMAIN = """(define (domain pair)
  (:requirements :strips :typing)
  (:types block)
  (:predicates (on-fixture ?b - block) (fitted ?b - block ?base - block))
  (:action set-down
    :parameters (?b - block)
    :precondition (and)
    :effect (on-fixture ?b))
  (:action fit
    :parameters (?b - block ?base - block)
    :precondition (on-fixture ?base)
    :effect (fitted ?b ?base)))
"""
PAIR_PROBLEM = """(define (problem fit-the-middle)
  (:domain pair)
  (:objects block_base block_middle - block)
  (:init)
  (:goal (and (on-fixture block_base) (fitted block_middle block_base))))
"""
PAIR_GEOMETRY = """[actions.set-down]
object = "?b"
kind = "insert"

[actions.fit]
object = "?b"
kind = "insert"
"""


@pytest.mark.slow
def test_an_insert_pair_goes_in_along_its_directions(tmp_path):
    """Two interlocking blocks of the assembly task in a domain of one's own: the base set
    down, the middle block fitted onto it (kind insert: it slides in obliquely, along the
    scene's backward direction reversed); solved, validated, in the domain's order."""
    import numpy as np

    folder = tmp_path / "pair"
    folder.mkdir()
    scene = (DOMAINS / "assembly" / "scene.toml").read_text()
    (folder / "scene.toml").write_text(scene[: scene.index("[objects.block_top]")])
    for name, text in (("domain.pddl", PAIR_DOMAIN), ("problem.pddl", PAIR_PROBLEM),
                       ("geometry.toml", PAIR_GEOMETRY)):  # fmt: skip
        (folder / name).write_text(text)
    result = solve_task(folder, out_dir=tmp_path / "out")
    assert result.ok and result.validation.ok
    assert [str(a.action) for a in result.actions] == [
        "(set-down block_base)",
        "(fit block_middle block_base)",
    ]
    from tamp.core.scene import load_scene

    spec = load_scene(folder / "scene.toml")
    backward = {name: spec.object(name).backward for name in ("block_base", "block_middle")}
    assert backward["block_middle"][2] < 0.99  # oblique: not lowered from above
    for action in result.plan_json["actions"]:
        lower, place = action["keyposes"][-4], action["keyposes"][-3]
        assert (lower["kind"], place["kind"]) == ("lower", "place")
        motion = np.array(place["object_pose"])[:3, 3] - np.array(lower["object_pose"])[:3, 3]
        np.testing.assert_allclose(
            -motion / np.linalg.norm(motion), backward[action["object"]], atol=1e-3
        )
