"""Use the library from Python: build a problem in code, plan the regrasps, plan the motion.

.venv/bin/python examples/python_api.py
"""

from __future__ import annotations

from lowlevel import CollisionScene, load_robot
from midlevel import (
    RegraspFailure,
    RegraspSolver,
    RegraspSpot,
    get_gripper,
    load_object,
    placement_at,
    plan_grasps,
    plan_placements,
)
from tamp.core.motion import plan_keypose_motion


def main() -> int:
    obj = load_object("puzzle_l")
    hand = get_gripper("panda")
    robot = load_robot("panda")

    # offline part: grasps and stable placements of the object
    grasps = plan_grasps(obj, hand)
    placements = plan_placements(obj, grasps, hand)
    print(f"{obj.name}: {len(grasps)} grasps, {len(placements)} stable placements")

    # the world: a table and a block near the start
    world = CollisionScene()
    world.add_halfspace("table")
    block = load_object("interlock_base")
    world.add_mesh(
        "block", block.vertices, block.faces, placement_at(placements[0], (0.62, 0.0), 0.0)
    )
    spots = [RegraspSpot((0.45, -0.25)), RegraspSpot((0.45, 0.25), yaw=0.5)]
    solver = RegraspSolver(obj, hand, robot, grasps, placements, world, spots)

    # online part: lying flat at the start, upside down at the goal
    start = placement_at(placements[0], (0.5, 0.0), 0.3, obj.center_of_mass)
    goal = placement_at(placements[1], (0.4, 0.2), 0.0, obj.center_of_mass)
    plan = solver.reorient(start, goal)
    if isinstance(plan, RegraspFailure):
        print(f"infeasible ({plan.stage}): {plan.reason}")
        return 1
    print(f"{plan.regrasps} regrasp(s) through {' -> '.join(plan.path.nodes)}")
    for key in plan.keyposes:
        x, y, z = key.T_world_tcp[:3, 3]
        print(f"  {key.kind:9s} tcp at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m  holding={key.holding}")

    # low level: straight Cartesian primitives and OMPL motions between the key poses
    trajectory = plan_keypose_motion(
        robot, world, obj.vertices, obj.faces, plan.keyposes, plan.grasps_in_object
    )
    print(f"trajectory: {len(trajectory)} waypoints, {trajectory.times[-1]:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
