"""``tamp reorient SCENE --object NAME``: the mid-level regrasp planner on one object.

The scene's other objects stay where they start and are obstacles for the regrasp planner
and the motion planner; only the named object is moved to its goal.
"""

from __future__ import annotations

import argparse
import sys
import time

from lowlevel.errors import MidLevelError
from tamp.commands.common import check_output_file

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reorient",
        help="plan the key poses that reorient one object of a scene from its start to its goal",
        description="Regrasp planning (grasps, placements, IK, the two-layer graph, Alg. 1) "
        "for one object of a scene file.",
    )
    p.add_argument("scene", help="scene TOML file")
    p.add_argument("--object", required=True, help="name of the object in the scene")
    p.add_argument("--json", metavar="FILE", help="write the plan as JSON")
    p.add_argument("--png", metavar="FILE", help="draw the two-layer regrasp graph")
    p.add_argument(
        "--view", action="store_true",
        help="open the 3-D viewer on the plan (served on localhost until Ctrl-C; tamp view)",
    )  # fmt: skip
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.add_argument(
        "--motion", action=argparse.BooleanOptionalAction, default=True,
        help="plan the trajectories between key poses (low-level tier; default on) and "
        "validate the result",
    )  # fmt: skip
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tamp.checks import build_checked_world
    from tamp.plan_io import action_json, world_json, write_plan
    from tamp.scene import load_scene

    t0 = time.perf_counter()
    check_output_file("--json", args.json)
    check_output_file("--png", args.png)
    scene = load_scene(args.scene)
    spec = scene.object(args.object)
    if spec.T_world_goal is None:
        raise MidLevelError(f"object {args.object!r} has no goal pose in {args.scene}")
    world = build_checked_world(scene, cache_dir=args.cache_dir, use_cache=not args.no_cache)
    # the other objects stand at their starts: obstacles for the regrasp and motion planners
    others = {n: o.T_world_start for n, o in scene.objects.items() if n != args.object}
    obstacles = world.object_scene(others) if others else None
    solver = world.solver(args.object)
    result = solver.reorient(
        spec.T_world_start,
        spec.T_world_goal,
        spec.backward,
        obstacles,
        hold=spec.hold,
        goal_region=world.goal_region(args.object),
        use_in_object=spec.use,
    )
    if not result.ok:
        raise MidLevelError(f"reorient ({result.stage}): {result.reason}")
    data = world_json(world)
    trajectory = None
    if args.motion:
        from tamp.motion import plan_action_motion

        trajectory = plan_action_motion(world, args.object, result, obstacles=obstacles)
    action = action_json(f"reorient {args.object}", args.object, result, trajectory)
    data["actions"] = [action]
    data.update(object=args.object, regrasps=result.regrasps, keyposes=action["keyposes"])
    elapsed = time.perf_counter() - t0
    print(
        f"{args.object}: {result.regrasps} regrasp(s), {len(result.keyposes)} key poses, "
        f"path {' -> '.join(result.path.nodes)} ({elapsed:.2f} s)"
    )
    if args.motion:
        from lowlevel.errors import LowLevelError
        from tamp.validate import validate_plan

        report = validate_plan(data)
        n_way = len(trajectory)
        print(f"trajectory: {n_way} waypoints; validation: {report.summary().splitlines()[0]}")
        if not report.ok:
            raise LowLevelError(
                f"reorient {args.object}: the planned motion fails validation: "
                f"{report.violations[0].line()}"
            )
    if args.json:
        write_plan(args.json, data)
        print(f"wrote {args.json}")
    if args.png:
        from midlevel.graph_plot import plot_regrasp_graph

        plot_regrasp_graph(result.graph, result.path, args.png, title=f"{args.object}")
        print(f"wrote {args.png}")
    sys.stdout.flush()
    if args.view:
        from tamp.commands.view import open_view
        from tamp.formats import parse_plan
        from tamp.view.scene import scene_from_plan

        scene = scene_from_plan(
            parse_plan(data, "plan"),
            None,
            title=f"reorient {args.object}",
            cache_dir=args.cache_dir,
            use_cache=not args.no_cache,
        )
        open_view(scene, None, 0)
    return 0
