"""Dual-arm regrasp planning with two Pandas facing each other: the search chooses between a
handover and a table regrasp by their weights, solves a start only one arm reaches and a goal
only the other reaches, and its key poses (each naming its arm) are checked independently."""

import numpy as np
import pytest

from midlevel.dual_regrasp import DualCosts, DualPlan, dual_handovers, plan_dual
from midlevel.keyposes import KEYPOSE_KINDS, KeyPoseKind
from midlevel.resting_poses import placement_at
from tests.midlevel.test_handover import _arms_clear, two_arms

pytestmark = pytest.mark.slow

HANDOVER_CHEAP = DualCosts(handover=1.0, table_regrasp=200.0)
TABLE_CHEAP = DualCosts(handover=200.0, table_regrasp=1.0)


@pytest.fixture(scope="module")
def setup():
    obj, gripper, grasps, arms = two_arms()
    handovers = dual_handovers(arms, 6, seed=1)
    return obj, grasps, arms, handovers


def _upside_down_pair(arms):
    """Two placements of the object, the second the first turned upside down (their
    object-frame up axes opposite in the world)."""
    obj, pls = arms["left"].obj, arms["left"].placements
    R = [placement_at(p, (0.0, 0.0), 0.0, obj.center_of_mass)[:3, :3] for p in pls]
    dots = np.array([[R[i][:, 2] @ R[j][:, 2] for j in range(len(R))] for i in range(len(R))])
    i, j = np.unravel_index(np.argmin(dots), dots.shape)
    assert dots[i, j] < -0.99
    return int(i), int(j)


def _flip(setup):
    obj, _, arms, _ = setup
    i, j = _upside_down_pair(arms)
    pls, com = arms["left"].placements, obj.center_of_mass
    return placement_at(pls[i], (0.475, 0.0), 0.0, com), placement_at(
        pls[j], (0.475, 0.1), 0.3, com
    )


def check_plan(setup, plan: DualPlan, T_start, T_goal):
    """Independent checks of a dual plan's key poses and of its cost breakdown."""
    _, grasps, arms, _ = setup
    keys = plan.keyposes
    assert keys
    assert all(k.arm in arms for k in keys)
    assert {KEYPOSE_KINDS.index(k.kind) for k in keys} <= set(range(len(KEYPOSE_KINDS)))
    for arm in arms:
        own = [k for k in keys if k.arm == arm]
        assert own[0].kind == "home" and own[-1].kind == "home"
        np.testing.assert_allclose(own[0].q, arms[arm].robot.q_home)
        np.testing.assert_allclose(own[-1].q, arms[arm].robot.q_home)
    np.testing.assert_allclose(keys[0].T_world_object, T_start, atol=1e-9)
    np.testing.assert_allclose(keys[-1].T_world_object, T_goal, atol=1e-9)
    # the object: it moves only with a hand that holds it before and after; a held key pose
    # has the hand where the grasp says (IK tolerance); the object is never left in the air
    current = np.asarray(T_start)
    holding = dict.fromkeys(arms, False)
    motion = 0.0
    last_q = {arm: arms[arm].robot.q_home for arm in arms}
    for k in keys:
        robot = arms[k.arm].robot
        assert robot.within_limits(k.q)
        np.testing.assert_allclose(robot.fk(k.q), k.T_world_tcp, atol=1e-9)
        motion += float(np.linalg.norm(k.q - last_q[k.arm]))
        last_q[k.arm] = k.q
        if holding[k.arm] and k.holding:
            current = k.T_world_object
        else:
            np.testing.assert_allclose(k.T_world_object, current, atol=1e-9)
        holding[k.arm] = k.holding
        if k.holding:
            expected = k.T_world_object @ grasps.T_object_tcp[k.grasp_id]
            assert np.linalg.norm(k.T_world_tcp[:3, 3] - expected[:3, 3]) < 2e-4
            assert k.gripper_width == pytest.approx(grasps.widths[k.grasp_id])
        if k.node in plan.graph.handovers:  # a handover pose, in the air
            assert current[2, 3] > 0.1
            assert any(holding.values()), "the object is dropped in the air"
        if k.kind == KeyPoseKind.HANDOVER and sum(holding.values()) == 2:
            assert k.node in plan.graph.handovers
    assert not any(holding.values())
    # the arms clear each other at every key pose (the other arm where its last key pose left
    # it): fcl on both robots' geometry poses
    last = {}
    for k in keys:
        last[k.arm] = k
        if len(last) == 2:
            (x, a), (y, b) = sorted(last.items())
            assert _arms_clear(
                arms[x].robot, a.q, a.gripper_width, arms[y].robot, b.q, b.gripper_width
            ), (x, a.kind, a.node, y, b.kind, b.node)
    # the breakdown adds up, and its motion is the joint motion of the key poses (each arm's
    # own, from home to home) plus the transfers' robustness costs
    c = plan.graph.costs
    transfers = [s for s in plan.steps if s.kind == "transfer"]
    robust = sum(
        arms[s.arm].params.robust_weight * (1 - arms[s.arm].grasps.robustness[s.grasp_id])
        for s in transfers
    )
    assert plan.breakdown["motion_rad"] == pytest.approx(motion + robust, abs=1e-6)
    assert plan.breakdown["transfer"] == pytest.approx(c.transfer * len(transfers))
    assert plan.breakdown["handover"] == pytest.approx(c.handover * plan.handovers)
    assert plan.breakdown["table_regrasp"] == pytest.approx(c.table_regrasp * plan.table_regrasps)
    parts = ("transfer", "table_regrasp", "handover", "fragility", "motion")
    assert plan.cost == pytest.approx(sum(plan.breakdown[p] for p in parts), abs=1e-6)


def _both_hold_at_handovers(plan: DualPlan):
    """Every handover step shows, in the key poses, the receiver closing while the giver
    still holds, then the giver letting go."""
    keys = plan.keyposes
    for step in (s for s in plan.steps if s.kind == "handover"):
        i = next(
            n for n, k in enumerate(keys)
            if k.kind == "handover" and k.arm == step.to_arm and k.node == step.node
        )  # fmt: skip
        giver = [k for k in keys[:i] if k.arm == step.arm][-1]
        assert giver.kind == "handover" and giver.holding and giver.node == step.node
        after = [k for k in keys[i + 1 :] if k.arm == step.arm]
        assert after[0].kind == "release" and not after[0].holding
        assert after[1].kind == "home"


def test_flip_uses_a_handover_when_it_is_cheap(setup):
    obj, _, arms, handovers = setup
    T_s, T_g = _flip(setup)
    plan = plan_dual(obj, arms, T_s, T_g, costs=HANDOVER_CHEAP, handover_poses=handovers)
    assert isinstance(plan, DualPlan)
    assert plan.handovers >= 1 and plan.table_regrasps == 0
    assert len(plan.arms_used) == 2
    check_plan(setup, plan, T_s, T_g)
    _both_hold_at_handovers(plan)


def test_flip_uses_the_table_when_it_is_cheap(setup):
    obj, _, arms, handovers = setup
    T_s, T_g = _flip(setup)
    plan = plan_dual(obj, arms, T_s, T_g, costs=TABLE_CHEAP, handover_poses=handovers)
    assert isinstance(plan, DualPlan)
    assert plan.table_regrasps >= 1 and plan.handovers == 0
    check_plan(setup, plan, T_s, T_g)
    # the handover path still exists: the weights, not feasibility, decided
    other = plan_dual(obj, arms, T_s, T_g, costs=HANDOVER_CHEAP, handover_poses=handovers)
    assert isinstance(other, DualPlan) and other.handovers >= 1


def test_flip_without_handovers_regrasps_on_the_table(setup):
    obj, _, arms, handovers = setup
    T_s, T_g = _flip(setup)
    plan = plan_dual(
        obj, arms, T_s, T_g, costs=HANDOVER_CHEAP, handover_poses=handovers, allow_handover=False
    )
    assert isinstance(plan, DualPlan)
    assert plan.handovers == 0 and plan.table_regrasps >= 1
    check_plan(setup, plan, T_s, T_g)
    none = plan_dual(
        obj, arms, T_s, T_g, handover_poses=handovers, allow_handover=False, allow_table=False
    )
    assert not none.ok and none.stage == "graph"


def test_start_of_one_arm_and_goal_of_the_other_needs_both(setup):
    obj, _, arms, handovers = setup
    pls, com = arms["left"].placements, obj.center_of_mass
    i, j = _upside_down_pair(arms)
    T_s = placement_at(pls[i], (0.15, 0.5), 0.0, com)  # near the left base only
    T_g = placement_at(pls[j], (0.80, -0.5), np.pi, com)  # near the right base only, flipped
    assert len(arms["left"].start_node(T_s)) and not len(arms["right"].start_node(T_s))
    assert len(arms["right"].goal_node(T_g)) and not len(arms["left"].goal_node(T_g))
    for costs in (HANDOVER_CHEAP, TABLE_CHEAP, DualCosts()):
        plan = plan_dual(obj, arms, T_s, T_g, costs=costs, handover_poses=handovers)
        assert isinstance(plan, DualPlan)
        transfers = [s for s in plan.steps if s.kind == "transfer"]
        assert transfers[0].arm == "left" and transfers[-1].arm == "right"
        switches = [s for s in plan.steps if s.kind != "transfer" and s.arm != s.to_arm]
        assert switches
        if costs is HANDOVER_CHEAP:
            assert plan.handovers >= 1
        if costs is TABLE_CHEAP:
            assert plan.handovers == 0 and plan.table_regrasps >= 1
        check_plan(setup, plan, T_s, T_g)
        _both_hold_at_handovers(plan)


def test_same_inputs_same_plan(setup):
    obj, _, arms, handovers = setup
    T_s, T_g = _flip(setup)
    a = plan_dual(obj, arms, T_s, T_g, costs=HANDOVER_CHEAP, handover_poses=handovers)
    b = plan_dual(obj, arms, T_s, T_g, costs=HANDOVER_CHEAP, handover_poses=handovers)
    assert a.steps == b.steps and a.cost == b.cost
