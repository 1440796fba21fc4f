"""``tamp bench <name>``: run one of the benchmarks in :mod:`tamp.tools.bench`.

The parsers come from the benchmarks' grammar (:mod:`tamp.tools.bench.options`, light); the
benchmark's module is imported only when it runs (:func:`run`).
"""

from __future__ import annotations

import argparse
import importlib

from tamp.tools.bench.options import BENCHMARKS, Benchmark
from tamp.tools.commands.common import check_output_file

__all__ = ["register", "run", "available"]


def available() -> dict[str, Benchmark]:
    """Benchmark name -> its grammar (help sentence and options), in ``--help`` order."""
    return dict(BENCHMARKS)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench",
        help="run a benchmark and print its figures",
        description="Run a benchmark and print its figures (speed targets live here, not in "
        "the tests).",
    )
    sub = p.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    for name, bench in available().items():
        bp = sub.add_parser(name, help=bench.help, description=bench.help)
        bench.add_arguments(bp)
        bp.set_defaults(action="tamp.tools.commands.bench:run")
    p.set_defaults(show_help=p.print_help)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark ``args.benchmark`` after checking that its ``--json`` file (if any)
    can be written; its module (heavy: the planners) is imported only now."""
    check_output_file("--json", getattr(args, "json", None))
    module = importlib.import_module(f"tamp.tools.bench.{args.benchmark}")
    return module.run(args)
