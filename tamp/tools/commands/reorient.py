"""``tamp reorient SCENE --object NAME``: the mid-level regrasp planner on one object.

The scene's other objects stay where they start and are obstacles for the regrasp planner
and the motion planner; only the named object is moved to its goal.
"""

from __future__ import annotations

import argparse
import sys
import time

from tamp.tools.commands.common import check_output_file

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
    from tamp.core.plan_io import write_plan
    from tamp.core.reorient import reorient_object

    t0 = time.perf_counter()
    check_output_file("--json", args.json)
    check_output_file("--png", args.png)
    outcome = reorient_object(
        args.scene,
        args.object,
        motion=args.motion,
        cache_dir=args.cache_dir,
        use_cache=not args.no_cache,
        t_start=t0,
    )
    data, result = outcome.plan_json, outcome.result
    print(outcome.summary_line())
    if args.motion:
        print(outcome.validation_line())
        outcome.check()
    if args.json:
        write_plan(args.json, data)
        print(f"wrote {args.json}")
    if args.png:
        from midlevel.graph_plot import plot_regrasp_graph

        plot_regrasp_graph(result.graph, result.path, args.png, title=f"{args.object}")
        print(f"wrote {args.png}")
    sys.stdout.flush()
    if args.view:
        from tamp.formats import parse_plan
        from tamp.tools.commands.view import open_view
        from tamp.tools.view.scene import scene_from_plan

        scene = scene_from_plan(
            parse_plan(data, "plan"),
            None,
            title=f"reorient {args.object}",
            cache_dir=args.cache_dir,
            use_cache=not args.no_cache,
        )
        open_view(scene, None, 0)
    return 0
