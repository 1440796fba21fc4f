"""``tamp bench <name>``: run one of the benchmarks in :mod:`tamp.tools.bench`."""

from __future__ import annotations

import argparse
import importlib

from tamp.tools.bench import BENCHMARKS
from tamp.tools.commands.common import check_output_file, help_text

__all__ = ["register", "available"]


def available() -> dict[str, object]:
    """Benchmark name -> its module, for the modules of :data:`BENCHMARKS` that exist."""
    out = {}
    for name in BENCHMARKS:
        try:
            out[name] = importlib.import_module(f"tamp.tools.bench.{name}")
        except ModuleNotFoundError as exc:  # a benchmark not built yet
            if exc.name == f"tamp.tools.bench.{name}":
                continue
            raise
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bench",
        help="run a benchmark and print its figures",
        description="Run a benchmark and print its figures (speed targets live here, not in "
        "the tests).",
    )
    sub = p.add_subparsers(dest="benchmark", metavar="BENCHMARK")
    for name, module in available().items():
        doc = help_text(module.__doc__, name)
        bp = sub.add_parser(name, help=doc, description=doc)
        module.add_arguments(bp)
        bp.set_defaults(func=_checked(module.run))
    p.set_defaults(func=_no_benchmark(p))


def _checked(run):
    """``run`` after checking that its ``--json`` file (if any) can be written."""

    def checked(args: argparse.Namespace) -> int:
        check_output_file("--json", getattr(args, "json", None))
        return run(args)

    return checked


def _no_benchmark(parser: argparse.ArgumentParser):
    def run(args: argparse.Namespace) -> int:
        parser.print_help()
        return 1

    return run
