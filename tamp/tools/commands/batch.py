"""``tamp batch SPEC.toml --out DIR``: many generated tasks solved in parallel, resumably.

The spec (:mod:`tamp.tools.batch.spec`) names a family of packing tasks; each is solved with the
three tiers and validated, as one task of the executor:

* ``--local N`` (the default, N = the available cores): N worker processes on this machine;
* ``--address ADDR``: Ray (``pip install 'reorient-tamp[distributed]'``): ``auto`` (the
  running cluster), ``ray://HOST:10001`` (Ray client), or ``local`` (a new local Ray instance,
  ``--num-cpus N`` CPUs).

Plans and ``summary.jsonl`` stream into ``DIR`` (:mod:`tamp.tools.batch.runner`); a rerun skips
the tasks already there. ``--retries`` runs a task again when its worker process dies.

Exit status: 0 every task solved and valid, 1 some task not (``summary.jsonl`` says why),
2 an error (bad spec, unreachable cluster).
"""

from __future__ import annotations

import argparse

__all__ = ["register", "add_executor_arguments"]


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """``--local N | --address ADDR``, ``--num-cpus``, ``--retries`` (shared with
    ``tamp precompute``)."""
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--local", type=int, metavar="N",
        help="N worker processes on this machine (default: the available cores)",
    )  # fmt: skip
    where.add_argument(
        "--address", metavar="ADDR",
        help="run on Ray: auto (the running cluster), ray://HOST:PORT, or local (a new local "
        "Ray instance)",
    )  # fmt: skip
    p.add_argument(
        "--num-cpus",
        type=int,
        metavar="N",
        help="CPUs of a new local Ray instance (--address local)",
    )
    p.add_argument(
        "--retries", type=int, default=2, metavar="N",
        help="run a task again at most N times when its worker process dies (default 2)",
    )  # fmt: skip


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="solve a family of generated tasks on many cores or a Ray cluster",
        description="Expand a batch spec into tasks and solve each (three tiers, validated) on "
        "local worker processes or Ray; plans and summary.jsonl stream into --out; a rerun "
        "skips finished tasks.",
    )
    p.add_argument("spec", help="batch spec TOML file")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    add_executor_arguments(p)
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder shared by the workers")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.add_argument("--list", action="store_true", help="list the tasks (id, name) and stop")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(action="tamp.tools.commands.run.batch:run")
