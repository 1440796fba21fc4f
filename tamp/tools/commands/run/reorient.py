"""The action of ``tamp reorient`` (:mod:`tamp.tools.commands.reorient`): regrasp planning
(and by default motion planning and validation) for one object of a scene."""

from __future__ import annotations

import argparse
import sys
import time

from lowlevel.errors import InputError
from midlevel.regrasp_search import RegraspPlan
from tamp.core.plan_io import write_plan
from tamp.core.reorient import reorient_object
from tamp.formats import parse_plan
from tamp.tools.commands.common import check_output_file
from tamp.tools.commands.run.view import open_view
from tamp.tools.view.scene import scene_from_plan

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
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
        # heavy: matplotlib (~0.2 s), only for --png; a plain tamp reorient draws nothing
        from midlevel.graph_plot import plot_regrasp_graph

        if not isinstance(result, RegraspPlan):
            raise InputError("--png draws the regrasp graph of one arm; this scene has several")
        assert result.graph is not None, "the regrasp solver's plans keep their graph"
        plot_regrasp_graph(result.graph, result.path, args.png, title=f"{args.object}")
        print(f"wrote {args.png}")
    sys.stdout.flush()
    if args.view:
        scene = scene_from_plan(
            parse_plan(data, "plan"),
            None,
            title=f"reorient {args.object}",
            cache_dir=args.cache_dir,
            use_cache=not args.no_cache,
        )
        open_view(scene, None, 0)
    return 0
