"""The action of ``tamp solve`` (:mod:`tamp.tools.commands.solve`, which documents the output
and the exit status): the three tiers here or on a planning service, the pictures, the viewer
and the simulation of the written plan."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from lowlevel.errors import InputError
from midlevel.regrasp_search import RegraspPlan
from tamp.checks.simulate import load_plan_file, simulate_plan
from tamp.core import solve as pipeline
from tamp.core.plan_io import write_plan
from tamp.core.task import resolve_task
from tamp.tools.client import Client
from tamp.tools.commands.common import check_output_folder
from tamp.tools.commands.run.simulate import simulate_and_print
from tamp.tools.commands.run.view import open_view
from tamp.tools.commands.solve import text_summary
from tamp.tools.view.scene import scene_from_plan_file

__all__ = ["run"]


def _task(args: argparse.Namespace):
    explicit = [args.domain, args.problem, args.scene]
    if args.folder and any(explicit):
        raise InputError("give either FOLDER or --domain, --problem and --scene, not both")
    if args.folder:
        if not Path(args.folder).is_dir():
            raise InputError(
                f"task folder not found: {args.folder} (give a folder with domain.pddl, "
                "problem.pddl and scene.toml, or --domain, --problem and --scene)"
            )
        return args.folder
    if all(explicit):
        return tuple(explicit)
    if any(explicit):
        missing = [
            n for n, v in zip(("--domain", "--problem", "--scene"), explicit, strict=True) if not v
        ]
        raise InputError(f"with explicit files, also give {', '.join(missing)}")
    raise InputError("give a task FOLDER, or --domain, --problem and --scene")


def run(args: argparse.Namespace) -> int:
    if args.simulate and args.no_motion:
        raise InputError("--simulate needs motion planning: drop --no-motion")
    t0 = time.perf_counter()
    files = resolve_task(_task(args))
    out = Path(args.out) if args.out else Path.cwd() / "out" / files.name
    check_output_folder("--out", out)  # the default ./out/<task> too

    def progress(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    if args.server:
        return _run_remote(args, files, out, progress)
    result = pipeline.solve_task(  # looked up at each call: tests replace it
        files,
        motion=not args.no_motion,
        seed=args.seed,
        cache_dir=args.cache_dir,
        use_cache=not args.no_cache,
        on_event=progress,
        out_dir=out,
        max_rounds=args.max_rounds,
    )
    pictures: list[str] = []
    if args.png and result.status == "solved":
        # heavy: matplotlib (~0.2 s), only for --png; a plain tamp solve draws nothing
        from midlevel.graph_plot import plot_regrasp_graph
        from tamp.tools.pictures import action_strip

        world = result.world
        assert world is not None, "solve_task's results carry their world"
        for i, a in enumerate(result.actions):
            if not isinstance(a.plan, RegraspPlan):
                raise InputError("--png draws the plans of one arm; this scene has several")
            stem = f"{i + 1:02d}_{a.object_name}"
            strip = action_strip(
                world, result.actions, i, out / f"{stem}_keyposes.png", title=str(a.action)
            )
            assert a.plan.graph is not None, "the regrasp solver's plans keep their graph"
            graph = plot_regrasp_graph(
                a.plan.graph, a.plan.path, out / f"{stem}_graph.png", title=str(a.action)
            )
            pictures += [str(strip), str(graph)]
            progress(f"pictures: {strip.name}, {graph.name}")

    if args.json:
        summary = result.summary()
        summary["pictures"] = pictures
        print(json.dumps(summary, indent=1))
    if result.status != "solved":
        if not args.json:
            print(result.report)
        return 1
    valid = result.validation is None or result.validation.ok
    if not args.json:
        print(text_summary(result))
        if result.validation is not None and not valid:
            print(result.validation.summary())
    sys.stdout.flush()
    simulated = True
    if args.simulate and result.plan_path is not None:
        simulated = _simulate(args, result.plan_path, out, progress)
    if args.view and result.plan_path is not None:
        scene = scene_from_plan_file(
            result.plan_path, cache_dir=args.cache_dir, use_cache=not args.no_cache
        )
        open_view(scene, None, 0, out=sys.stderr if args.json else sys.stdout)
    return 0 if valid and simulated else 1


def _simulate(args: argparse.Namespace, plan_path: Path, out: Path, progress) -> bool:
    """``--simulate``: execute the written plan in the physics engine; whether it succeeded."""
    progress("simulation: executing the plan in MuJoCo")
    plan, folder = load_plan_file(plan_path)
    if args.json:  # keep stdout machine-readable: the report goes to a file
        report = simulate_plan(plan, base_dir=folder)
        (out / "simulation.json").write_text(json.dumps(report.to_json(), indent=1))
        progress(f"simulation: {'ok' if report.ok else 'FAILED'} (out/simulation.json)")
    else:
        report = simulate_and_print(plan, folder)
    return bool(report.ok)


def _run_remote(args: argparse.Namespace, files, out: Path, progress) -> int:
    """``--server URL``: the same output as a local solve, planned by the service."""
    local_only = [o for o, v in (("--png", args.png), ("--view", args.view)) if v]
    if local_only:
        verb = "needs" if len(local_only) == 1 else "need"
        raise InputError(f"{' and '.join(local_only)} {verb} the local planners: drop --server")
    if args.cache_dir or args.no_cache:
        raise InputError(
            "with --server the cache is the service's (tamp serve --cache-dir / --no-cache): "
            "drop --cache-dir and --no-cache"
        )
    progress(f"server: solving {files.name} on {args.server}")
    with Client(args.server) as client:
        answer = client.solve(
            (files.domain, files.problem, files.scene),
            name=files.name,
            motion=not args.no_motion,
            seed=args.seed,
            max_rounds=args.max_rounds,
        )
    progress(f"server: {answer.status} ({answer.seconds:.1f} s)")
    plan_path = None
    if answer.status == "solved" and answer.plan is not None:
        plan_path = write_plan(out / "plan.json", answer.plan)
        progress(f"plan: wrote {plan_path}")
    summary = dict(answer.summary)
    summary["plan_file"] = None if plan_path is None else str(plan_path)
    if args.json:
        summary["pictures"] = []
        print(json.dumps(summary, indent=1))
    if answer.status != "solved":
        if not args.json:
            print(answer.text)
        return 1
    valid = answer.valid is None or answer.valid
    if not args.json:
        print(answer.text if plan_path is None else f"{answer.text}\nwrote {plan_path}")
        if not valid and summary.get("validation"):
            print(summary["validation"])
    sys.stdout.flush()
    simulated = True
    if args.simulate and plan_path is not None:
        simulated = _simulate(args, plan_path, out, progress)
    return 0 if valid and simulated else 1
