"""Batch throughput: tasks per minute of ``tamp batch`` with 1 and 2 workers, local and Ray.

The same ``--tasks`` generated one-object packing tasks (the packing template, random starts
seeded with ``--seed``) are solved by :func:`tamp.tools.batch.runner.run_batch` on each executor
(``--executors``: ``local``, the process pool, and ``ray``, a new local Ray instance with as
many CPUs as workers) with each worker count (``--workers``, default 1 2). Every run starts
from the same cache: a copy of one filled by :func:`tamp.tools.batch.precompute.precompute_one`
(grasps, placements, regrasp nodes of the three meshes), so no run reads another's
trajectories. The time is the wall-clock time of :func:`~tamp.tools.batch.runner.run_batch`: the
local executor starts its worker processes (and their imports) within it, while a new Ray
instance has started its idle worker processes before (the planners' imports still happen in
the run); ``--repeat`` runs each configuration several times and keeps the median.

One row per executor and worker count: ``executor``, ``workers``, ``tasks``, ``solved``,
``seconds`` (median), ``runs`` (every run's seconds), ``tasks_per_min`` and ``speedup`` (over
the same executor with its fewest workers) and ``load`` (the machine's 1-minute load average
before each run: other work on the machine shows there).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
from pathlib import Path

from lowlevel.errors import InputError, MidLevelError
from tamp.core.pddl import DOMAINS_DIR
from tamp.tools.batch.executor import Executor, LocalExecutor, RayExecutor
from tamp.tools.batch.precompute import precompute_jobs, precompute_one
from tamp.tools.batch.runner import run_batch
from tamp.tools.batch.spec import BatchSpec, expand_spec, parse_spec
from tamp.tools.batch.worker import SolveSettings
from tamp.tools.bench import progress, write_rows
from tamp.tools.workers.warm import warm_up

__all__ = ["run", "bench_spec", "TABLE_KEYS"]

#: Keys of every row, in print order.
TABLE_KEYS = (
    "executor", "workers", "tasks", "solved", "seconds", "runs", "tasks_per_min", "speedup",
    "load",
)  # fmt: skip


def bench_spec(n: int, seed: int = 0) -> BatchSpec:
    """The benchmark's spec: ``n`` one-object packing tasks."""
    return parse_spec(
        {
            "version": 1,
            "name": "bench",
            "draws": n,
            "seed": seed,
            "template": {"scene": str(DOMAINS_DIR / "packing" / "scene.toml")},
            "objects": {"template": ["item_1", "item_2", "item_3"], "per_task": 1},
            "start": {"lower": [0.34, -0.36], "upper": [0.62, -0.08]},
        }
    )


def _filled_cache(folder: Path) -> Path:
    meshes = [("puzzle_l", 1.0), ("puzzle_t", 1.0), ("puzzle_z", 1.0)]
    for job in precompute_jobs(DOMAINS_DIR / "packing" / "scene.toml", meshes, cache_dir=folder):
        out = precompute_one(job)
        if out.error is not None:
            raise MidLevelError(f"bench batch: precompute {job.mesh}: {out.error}")
    return folder


def _executor(kind: str, workers: int) -> Executor:
    if kind == "local":
        return LocalExecutor(workers, initializer=warm_up)
    return RayExecutor("local", num_cpus=workers)


def run(args: argparse.Namespace) -> int:
    if args.tasks < 1 or args.repeat < 1 or any(w < 1 for w in args.workers):
        raise InputError("bench batch: --tasks, --workers and --repeat must be at least 1")
    tasks = expand_spec(bench_spec(args.tasks, args.seed))
    rows: list[dict] = []
    tmp = Path(tempfile.mkdtemp(prefix="tamp-bench-batch-"))
    try:
        progress(f"[batch] filling the cache for {len(tasks)} tasks ...")
        base = _filled_cache(tmp / "base-cache")
        for kind in args.executors:
            first = None
            for workers in sorted(set(args.workers)):
                runs, loads, solved = [], [], 0
                for r in range(args.repeat):
                    loads.append(round(os.getloadavg()[0], 2))
                    run_dir = tmp / f"{kind}-{workers}-{r}"
                    shutil.copytree(base, run_dir / "cache")
                    with _executor(kind, workers) as ex:
                        progress(
                            f"[batch] {len(tasks)} tasks on {ex.description} (run {r + 1}) ..."
                        )
                        settings = SolveSettings(str(run_dir / "cache"))
                        report = run_batch(tasks, run_dir / "out", ex, settings, progress=None)
                    runs.append(report.seconds)
                    solved = report.counts.get("solved", 0)
                    progress(f"[batch]   {report.line()}")
                seconds = statistics.median(runs)
                rate = 60.0 * len(tasks) / seconds
                first = rate if first is None else first
                rows.append(
                    {
                        "executor": kind,
                        "workers": workers,
                        "tasks": len(tasks),
                        "solved": solved,
                        "seconds": round(seconds, 2),
                        "runs": [round(s, 2) for s in runs],
                        "tasks_per_min": round(rate, 1),
                        "speedup": round(rate / first, 2),
                        "load": loads,
                    }
                )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    head = (
        f"{'executor':<8} {'workers':>7} {'tasks':>5} {'solved':>6} {'seconds':>8} "
        f"{'tasks/min':>9} {'speed-up':>8}  load before each run"
    )
    print(head)
    print("-" * len(head))
    for row in rows:
        print(
            f"{row['executor']:<8} {row['workers']:>7} {row['tasks']:>5} {row['solved']:>6} "
            f"{row['seconds']:>8.2f} {row['tasks_per_min']:>9.1f} {row['speedup']:>8.2f}  "
            + " ".join(f"{x:.1f}" for x in row["load"])
        )
    write_rows(args.json, rows)
    return 0 if all(row["solved"] == row["tasks"] for row in rows) else 1
