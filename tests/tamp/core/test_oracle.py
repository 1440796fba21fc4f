"""The mid-level oracle of the attachment loop, on the order-matters packing scene."""

from pathlib import Path

import numpy as np
import pytest

from lowlevel.errors import InputError
from midlevel.regrasp_search import RegraspFailure, RegraspPlan
from tamp.core.attachment import Feasible, GeometricOracle, GeometricState, Infeasible
from tamp.core.oracle import MIDLEVEL_STAGES, MidLevelOracle
from tamp.core.pddl import GroundAction
from tamp.core.scene import load_scene, scene_from_dict
from tamp.core.world import build_world

SCENE = Path(__file__).resolve().parents[3] / "domains" / "packing_order" / "scene.toml"
PACK_T = GroundAction("pack", ("puzzle_t", "slot_2"))
PACK_Z = GroundAction("pack", ("puzzle_z", "slot_3"))


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return build_world(load_scene(SCENE), cache_dir=tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="module")
def oracle(world):
    events = []
    o = MidLevelOracle(world, on_event=events.append)
    o.events = events
    return o


def test_feasible_answer_carries_the_regrasp_plan(oracle, world):
    assert isinstance(oracle, GeometricOracle)
    answer = oracle.check(PACK_T, GeometricState())
    assert isinstance(answer, Feasible) and isinstance(answer.payload, RegraspPlan)
    plan = answer.payload
    spec = world.scene.object("puzzle_t")
    keys = plan.keyposes
    assert keys[0].kind == keys[-1].kind == "home"
    np.testing.assert_allclose(keys[0].T_world_object, spec.T_world_start, atol=1e-9)
    np.testing.assert_allclose(keys[-1].T_world_object, spec.T_world_goal, atol=1e-9)
    assert any("mid-level: (pack puzzle_t slot_2) with nothing placed" in e for e in oracle.events)


@pytest.mark.slow
def test_placed_blocker_becomes_an_attachment_infeasible(oracle, world):
    answer = oracle.check(PACK_T, GeometricState(("puzzle_z",)))
    assert isinstance(answer, Infeasible)  # the attachment loop's class, not the mid-level's
    assert not isinstance(answer, RegraspFailure)
    assert answer.blockers == ("puzzle_z",) and answer.stage == "goal"
    assert "collision:puzzle_z" in answer.reason
    # the same query straight to the solver agrees
    spec = world.scene.object("puzzle_t")
    obstacles = world.object_scene({"puzzle_z": world.scene.object("puzzle_z").T_world_goal})
    direct = world.solver("puzzle_t").reorient(
        spec.T_world_start, spec.T_world_goal, spec.backward, obstacles, ["puzzle_z"]
    )
    assert isinstance(direct, RegraspFailure) and direct.blockers == ("puzzle_z",)


@pytest.mark.slow
def test_answers_are_cached_per_set_of_placed_objects(oracle):
    before = len(oracle.calls)
    a = oracle.query(PACK_Z, ("puzzle_t", "puzzle_l"))
    b = oracle.query(PACK_Z, ("puzzle_l", "puzzle_t"))
    assert a is b and len(oracle.calls) == before + 1
    assert a.ok and a.placed == ("puzzle_t", "puzzle_l")


@pytest.mark.slow
def test_timings_per_object(oracle):
    oracle.check(PACK_T, GeometricState())
    # a later query of puzzle_t (the blocked one of the test above; the oracle's cache answers
    # it when that test ran), so that this test does not rest on the tests before it
    oracle.check(PACK_T, GeometricState(("puzzle_z",)))
    rows = oracle.object_timings()
    assert set(rows["puzzle_t"]) == set(MIDLEVEL_STAGES)
    t = rows["puzzle_t"]
    assert t["ik_goal_s"] > 0 and t["ik_init_s"] > 0 and t["ik_regrasp_s"] > 0
    first = next(c for c in oracle.calls if c.action.args[0] == "puzzle_t")
    assert first.timings["grasps_s"] > 0 and first.timings["placements_s"] > 0
    later = [c for c in oracle.calls if c.action.args[0] == "puzzle_t"][1:]
    assert later and all(c.timings["grasps_s"] == 0 for c in later)
    assert oracle.total_seconds() >= sum(c.seconds for c in oracle.calls) - 1e-9


def test_bad_actions(oracle):
    with pytest.raises(InputError, match="no argument"):
        oracle.check(GroundAction("noop", ()), GeometricState())
    with pytest.raises(InputError, match="no object 'hammer'"):
        oracle.check(GroundAction("pack", ("hammer", "slot_1")), GeometricState())


def test_goal_overlapping_a_placed_object(tmp_path):
    goal = {"xyz": [0.45, 0.1, 0.0]}
    data = {
        "objects": {
            "a": {"mesh": "puzzle_l", "start": {"xyz": [0.45, -0.15, 0.0]}, "goal": goal},
            "b": {"mesh": "puzzle_t", "start": {"xyz": [0.55, -0.15, 0.0]}, "goal": goal},
        }
    }
    world = build_world(scene_from_dict(data), cache_dir=tmp_path)
    answer = MidLevelOracle(world).check(GroundAction("put", ("b",)), GeometricState(("a",)))
    assert isinstance(answer, Infeasible)
    assert answer.blockers == ("a",) and answer.stage == "goal" and "overlaps a" in answer.reason
