"""``tamp solve FOLDER``: task planning, regrasp planning, motion planning and validation.

``FOLDER`` holds ``domain.pddl``, ``problem.pddl`` and ``scene.toml``; ``--domain``,
``--problem`` and ``--scene`` name the three files instead. The plan goes to
``OUT/plan.json`` (default ``./out/<task>``). Progress lines go to stderr (``--quiet`` silences
them); ``--json`` prints a machine-readable summary on stdout. ``--server URL`` sends the
task's files inline to a running planning service (``tamp serve``) instead of planning here;
the output, the written plan and the exit status are the same (``--png`` and ``--view`` need
the local planners; the cache is the service's).

Exit status: 0 solved and valid, 1 unsolvable (proven; the report is printed), undecided
(``--max-rounds`` reached; the report says so) or an invalid plan (the validator's violations
are printed) or, with ``--simulate``, a plan that fails in the physics engine (its failures are
printed), 2 an error (``error (<tier>): ...``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from lowlevel.errors import InputError
from tamp.tools.commands.common import check_output_folder

__all__ = ["register", "run", "text_summary"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solve",
        help="solve a task: PDDL task planning, regrasp planning, motion planning, validation",
        description="Solve a task folder (domain.pddl, problem.pddl, scene.toml) with the three "
        "tiers; learn from geometric failures and replan; write and validate the plan.",
    )
    p.add_argument(
        "folder", nargs="?", help="task folder with domain.pddl, problem.pddl, scene.toml"
    )
    p.add_argument("--domain", metavar="D", help="PDDL domain file (instead of FOLDER)")
    p.add_argument("--problem", metavar="P", help="PDDL problem file (instead of FOLDER)")
    p.add_argument("--scene", metavar="S", help="scene TOML file (instead of FOLDER)")
    p.add_argument("--out", metavar="DIR", help="output folder (default ./out/<task>)")
    p.add_argument(
        "--png", action="store_true",
        help="draw each action's key poses and regrasp graph into the output folder",
    )  # fmt: skip
    p.add_argument(
        "--view", action="store_true",
        help="open the 3-D viewer on the plan (served on localhost until Ctrl-C; tamp view)",
    )  # fmt: skip
    p.add_argument("--no-motion", action="store_true", help="skip motion planning (key poses only)")
    p.add_argument(
        "--simulate", action="store_true",
        help="also execute the written plan in the physics engine (tamp simulate)",
    )  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="motion planner seed")
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.add_argument(
        "--max-rounds", type=int, default=20, metavar="N", help="task-planning rounds at most"
    )
    p.add_argument(
        "--server", metavar="URL",
        help="solve on a running planning service (tamp serve) instead: the task files are "
        "sent inline, the plan written to --out",
    )  # fmt: skip
    p.set_defaults(func=run)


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
    from tamp.core.solve import solve_task
    from tamp.core.task import resolve_task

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
    result = solve_task(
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
        from midlevel.graph_plot import plot_regrasp_graph
        from tamp.tools.pictures import action_strip

        for i, a in enumerate(result.actions):
            stem = f"{i + 1:02d}_{a.object_name}"
            strip = action_strip(
                result.world, result.actions, i, out / f"{stem}_keyposes.png", title=str(a.action)
            )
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
        from tamp.tools.commands.view import open_view
        from tamp.tools.view.scene import scene_from_plan_file

        scene = scene_from_plan_file(
            result.plan_path, cache_dir=args.cache_dir, use_cache=not args.no_cache
        )
        open_view(scene, None, 0, out=sys.stderr if args.json else sys.stdout)
    return 0 if valid and simulated else 1


def _simulate(args: argparse.Namespace, plan_path: Path, out: Path, progress) -> bool:
    """``--simulate``: execute the written plan in the physics engine; whether it succeeded."""
    from tamp.checks.simulate import load_plan_file
    from tamp.tools.commands.simulate import simulate_and_print

    progress("simulation: executing the plan in MuJoCo")
    plan, folder = load_plan_file(plan_path)
    if args.json:  # keep stdout machine-readable: the report goes to a file
        from tamp.checks.simulate import simulate_plan

        report = simulate_plan(plan, base_dir=folder)
        (out / "simulation.json").write_text(json.dumps(report.to_json(), indent=1))
        progress(f"simulation: {'ok' if report.ok else 'FAILED'} (out/simulation.json)")
    else:
        report = simulate_and_print(plan, folder)
    return bool(report.ok)


def _run_remote(args: argparse.Namespace, files, out: Path, progress) -> int:
    """``--server URL``: the same output as a local solve, planned by the service."""
    from tamp.core.plan_io import write_plan
    from tamp.tools.client import Client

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


def text_summary(result) -> str:
    t = result.timings
    lines = [
        f"{result.task}: solved in {result.rounds} round(s), "
        f"{len(result.learned)} learned fact(s), total {t['total_s']:.1f} s "
        f"(symbolic {t['symbolic_s']:.1f} s, mid-level {t['midlevel_s']:.1f} s, "
        f"motion {t['motion_s']:.1f} s, validation {t['validation_s']:.1f} s)"
    ]
    for a in result.actions:
        lines.append(
            f"  {a.action}: {a.regrasps} regrasp(s), {len(a.plan.keyposes)} key poses, "
            f"path {' -> '.join(a.plan.path.nodes)}"
        )
    for f in result.learned:
        lines.append(f"  learned (round {f.round}): {f.pddl}")
    if result.validation is not None:
        lines.append(f"validation: {result.validation.summary().splitlines()[0]}")
    if result.plan_path is not None:
        lines.append(f"wrote {result.plan_path}")
    return "\n".join(lines)
