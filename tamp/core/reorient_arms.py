"""One object of a scene of several arms reoriented: the dual-arm regrasp planner chooses the
arms, the handovers and the table regrasps (:func:`midlevel.dual_regrasp.plan_dual`), the low
level moves one arm at a time (:mod:`tamp.core.arms_motion`), and the plan file names each key
pose's, grasp's and trajectory's arm (``arms``, ``arm_trajectories``).

The scene's other objects stay at their starts, obstacles for both planners. The graph's costs come from the scene's ``[planner]`` (``handover_cost``,
``table_regrasp_cost``, ``handovers``, ``handover_poses``, ``seed``); every arm's world holds
the other arms at their homes (:meth:`tamp.core.world.World.arm_scene`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from lowlevel.errors import MidLevelError
from midlevel.dual_graph import DualCosts
from midlevel.dual_regrasp import DualPlan, plan_dual
from midlevel.regrasp_search import RegraspFailure
from tamp.core.arms_motion import ArmsTrajectory, plan_arms_motion
from tamp.core.motion import MotionSettings
from tamp.core.plan import Plan, PlanAction, describe_world
from tamp.core.scene import Scene
from tamp.core.world import World

if TYPE_CHECKING:
    from lowlevel.collision import CollisionScene

__all__ = ["arms_motion", "dual_costs", "plan_object_with_arms", "plan_with_arms"]


def dual_costs(scene: Scene) -> DualCosts:
    """The dual-arm graph's weights of the scene's ``[planner]``."""
    p = scene.planner
    return DualCosts(handover=p.handover_cost, table_regrasp=p.table_regrasp_cost)


def plan_with_arms(
    world: World, object_name: str, obstacles: CollisionScene | None = None
) -> DualPlan | RegraspFailure:
    """The dual-arm regrasp plan of ``object_name`` from its start to its goal among the query's
    ``obstacles``, with the scene's costs, handover settings and seed, every arm's solver and
    the object's handover nodes (computed once, :meth:`~tamp.core.world.World.handovers`)."""
    spec = world.scene.object(object_name)
    assert spec.T_world_goal is not None, "the callers plan objects with goals"
    p = world.scene.planner
    return plan_dual(
        world.objects[object_name],
        {arm: world.solver(object_name, arm) for arm in world.arms},
        spec.T_world_start,
        spec.T_world_goal,
        tuple(spec.backward),
        dual_costs(world.scene),
        handover_poses=world.handovers(object_name) if p.handovers else 0,
        seed=p.seed,
        allow_handover=p.handovers,
        obstacles=obstacles,
    )


def arms_motion(
    world: World,
    object_name: str,
    plan: DualPlan,
    obstacles: CollisionScene | None = None,
    seed: int = 0,
) -> ArmsTrajectory:
    """The trajectories of every arm through ``plan``'s key poses, the query's ``obstacles``
    (the other objects where they are) added to the static world (motion-planner ``seed``)."""
    obj = world.objects[object_name]
    return plan_arms_motion(
        {arm: setup.robot for arm, setup in world.arms.items()},
        world.collision.merged(obstacles),
        obj.vertices,
        obj.faces,
        plan.keyposes,
        MotionSettings(seed=seed),
        label=object_name,
    )


def plan_object_with_arms(
    world: World, object_name: str, motion: bool = True, seed: int = 0
) -> tuple[DualPlan, ArmsTrajectory | None, Plan]:
    """The dual-arm plan of ``object_name`` (from its start to its goal), its trajectories
    with ``motion`` (motion-planner ``seed``), and the :class:`~tamp.core.plan.Plan` of one
    action ``reorient <name>``.

    Raises:
        MidLevelError: no goal, a held goal, or no sequence found (the message says where it
            failed).
        LowLevelError: no motion for a segment (naming the arm).
    """
    scene = world.scene
    spec = scene.object(object_name)
    if spec.T_world_goal is None:
        raise MidLevelError(f"object {object_name!r} has no goal pose")
    if spec.hold or spec.use is not None:
        raise MidLevelError(
            f"{object_name}: a held goal is planned for one arm only (give [robot], not [[robots]])"
        )
    # the other objects stand at their starts: obstacles for the regrasp and motion planners
    others = {n: o.T_world_start for n, o in scene.objects.items() if n != object_name}
    obstacles = world.object_scene(others) if others else None
    result = plan_with_arms(world, object_name, obstacles)
    if isinstance(result, RegraspFailure):
        raise MidLevelError(f"reorient ({result.stage}): {result.reason}")
    trajectories = None
    if motion:
        trajectories = arms_motion(world, object_name, result, obstacles, seed)
    action = PlanAction.from_dual_plan(
        f"reorient {object_name}",
        object_name,
        result,
        None if trajectories is None else trajectories.arms,
    )
    plan = describe_world(world, goals=[object_name]).with_actions([action])
    return result, trajectories, plan
