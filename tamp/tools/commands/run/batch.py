"""The action of ``tamp batch`` (:mod:`tamp.tools.commands.batch`): expand the spec and solve its
tasks on the executor the options name (:func:`make_executor`, shared with ``tamp
precompute``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lowlevel.errors import InputError
from tamp.tools.batch.executor import Executor, LocalExecutor, RayExecutor
from tamp.tools.batch.runner import run_batch
from tamp.tools.batch.spec import expand_spec, load_spec
from tamp.tools.batch.worker import SolveSettings
from tamp.tools.commands.common import check_output_folder
from tamp.tools.workers.warm import warm_up

__all__ = ["run", "make_executor"]


def make_executor(args: argparse.Namespace) -> Executor:
    """The executor the arguments of :func:`add_executor_arguments` name."""
    if args.num_cpus is not None and args.address != "local":
        raise InputError("--num-cpus applies to a new local Ray instance: add --address local")
    if args.address is not None:
        return RayExecutor(args.address, num_cpus=args.num_cpus, max_retries=args.retries)
    return LocalExecutor(args.local, max_retries=args.retries, initializer=warm_up)


def run(args: argparse.Namespace) -> int:
    spec_path = Path(args.spec)
    spec = load_spec(spec_path)
    tasks = expand_spec(spec, spec_path.resolve().parent)
    if args.list:
        for t in tasks:
            print(f"{t.id}  {t.name}  {' '.join(t.objects)}")
        return 0
    out = check_output_folder("--out", args.out)
    settings = SolveSettings(
        cache_dir=None if args.cache_dir is None else str(Path(args.cache_dir).expanduser()),
        use_cache=not args.no_cache,
    )
    with make_executor(args) as executor:
        if not args.quiet:
            print(f"[batch] {len(tasks)} tasks on {executor.description}", file=sys.stderr)
        report = run_batch(
            tasks, out, executor, settings, progress=None if args.quiet else sys.stderr
        )
    print(report.line())
    return 0 if report.valid == report.total else 1
