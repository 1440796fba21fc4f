"""The command-line grammar of ``tamp bench``: each benchmark's help sentence and options.

Light on purpose (argparse only): ``tamp --help`` and ``tamp bench --help`` build every
benchmark's parser from here without importing the benchmark, whose module
(:mod:`tamp.tools.bench`, ``run(args) -> int``) is imported only when it runs
(:mod:`tamp.tools.commands.bench`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import NamedTuple

__all__ = ["Benchmark", "BENCHMARKS", "MESHES"]

#: The meshes :mod:`tamp.tools.bench.generality` makes, in table order (the ``--meshes`` of
#: ``tamp bench generality`` and ``tamp bench flips``).
MESHES = (
    "rough_box",
    "noisy_sphere",
    "concave_union",
    "open_box",
    "torn_sphere",
    "large_sphere",
    "cylinder",
)
#: The default ``--tasks`` (folders under ``domains/``) of the task benchmarks.
_THREE_TASKS = ("packing", "assembly", "tool")
_FOUR_TASKS = ("packing", "packing_order", "assembly", "tool")


class Benchmark(NamedTuple):
    """One benchmark's grammar: its help sentence and the function adding its options."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]


def _midlevel(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--gripper", default="robotiq85", help="robotiq85 (default) or panda")
    parser.add_argument(
        "--objects", nargs="+", metavar="NAME", help="catalogue objects (default: all)"
    )
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _ik(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, default=5000, help="IK targets (default 5000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--robot", default="panda", help="panda (default) or ur5")
    parser.add_argument(
        "--checks", type=int, default=5000, help="collision checks to time (default 5000)"
    )
    parser.add_argument("--no-coal", action="store_true", help="skip the coal comparison")
    parser.add_argument(
        "--no-objects",
        action="store_true",
        help="skip the per-object regrasp-solver times (IK/CD at init, regrasp spots, goal, "
        "graph search; the same rows as `tamp bench regrasp`)",
    )
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")


def _tasks(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--tasks", nargs="*", metavar="NAME", default=list(_THREE_TASKS),
        help="task folders under domains/ (default: packing assembly tool)",
    )  # fmt: skip
    parser.add_argument(
        "--scaling", nargs="*", type=int, default=[5, 8], metavar="N",
        help="also packing with N objects (default: 5 8; none to skip)",
    )  # fmt: skip
    parser.add_argument("--no-motion", action="store_true", help="skip motion planning")
    parser.add_argument("--seed", type=int, default=0, help="motion planner seed")
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _motion(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--queries", type=int, default=20, help="random configuration pairs (default 20)"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--time-limit", type=float, default=2.0, help="OMPL budget per segment, s (default 2)"
    )
    parser.add_argument(
        "--checks", type=int, default=2000, help="collision checks to time (default 2000)"
    )
    parser.add_argument(
        "--scene", nargs="*", metavar="TOML", help="scene files (default: the shipped scenes)"
    )
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _regrasp(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--objects", nargs="+", metavar="NAME", help="catalogue objects (default: the paper's 7)"
    )
    parser.add_argument("--max-grasps", type=int, default=300, help="grasp candidates (300)")
    parser.add_argument("--cache-dir", metavar="DIR", help="result cache folder for grasps")
    parser.add_argument("--no-cache", action="store_true", help="plan grasps without the cache")
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _simulate(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--tasks", nargs="*", metavar="NAME", default=list(_FOUR_TASKS),
        help="task folders under domains/ (default: packing packing_order assembly tool)",
    )  # fmt: skip
    parser.add_argument("--plans", nargs="*", metavar="PLAN", default=[], help="plan files")
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _variants(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--tasks", nargs="*", metavar="NAME", default=list(_THREE_TASKS),
        help="task folders under domains/ (default: packing assembly tool)",
    )  # fmt: skip
    parser.add_argument("--count", type=int, default=6, help="variants per task (default 6)")
    parser.add_argument(
        "--radius", type=float, default=0.08, help="start positions within this of the shipped "
        "start, metres (default 0.08)",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _flips(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--meshes", nargs="+", metavar="NAME", choices=MESHES,
        default=[m for m in MESHES if m != "large_sphere"],
        help="meshes of tamp bench generality (default: all but large_sphere)",
    )  # fmt: skip
    parser.add_argument("--size", type=float, default=0.07, help="largest side, m (0.07)")
    parser.add_argument("--pairs", type=int, default=5, help="queries per mesh (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of meshes and pairs")
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _generality(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--meshes", nargs="+", metavar="NAME", choices=MESHES, default=list(MESHES),
        help=f"meshes to make (default: all of {', '.join(MESHES)})",
    )  # fmt: skip
    parser.add_argument(
        "--sizes", nargs="+", type=float, metavar="M", default=[0.03, 0.06, 0.12],
        help="largest side of each mesh, metres (default: 0.03 0.06 0.12)",
    )  # fmt: skip
    parser.add_argument(
        "--large-faces", type=int, default=100_000, metavar="N",
        help="faces of large_sphere (default: 100000)",
    )  # fmt: skip
    parser.add_argument("--seed", type=int, default=0, help="seed of the mesh noise")
    parser.add_argument(
        "--grasp-noise",
        nargs="*",
        type=float,
        metavar="M",
        default=[0.0005, 0.001],
        help="grasps on noisy copies (tamp.tools.bench.grasp_noise) at these Gaussian vertex noises, "
        "metres (default: 0.0005 0.001; none: skip)",
    )
    parser.add_argument(
        "--catalogue-noise", type=float, default=5e-4, metavar="M",
        help="noise (m) of the catalogue objects' noisy copies (default 0.0005; 0: none)",
    )  # fmt: skip
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _serve(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--tasks", nargs="*", metavar="NAME", default=list(_FOUR_TASKS),
        help="task folders under domains/ (default: packing packing_order assembly tool)",
    )  # fmt: skip
    parser.add_argument(
        "--repeats", type=int, default=5, metavar="N",
        help="requests per task for the latency, and per client for the throughput (default 5)",
    )  # fmt: skip
    parser.add_argument("--workers", type=int, default=2, metavar="N", help="service workers")
    parser.add_argument(
        "--url", metavar="URL",
        help="measure a service already running there instead of starting one",
    )  # fmt: skip
    parser.add_argument("--no-motion", action="store_true", help="skip motion planning")
    parser.add_argument(
        "--no-memory", action="store_true",
        help="start the service with --no-memory (every request parses, builds and validates)",
    )  # fmt: skip
    parser.add_argument(
        "--load", type=int, default=0, metavar="N",
        help="also run the load test with N concurrent clients (default 0: no)",
    )  # fmt: skip
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


def _batch(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", type=int, default=12, metavar="N", help="tasks (default 12)")
    parser.add_argument(
        "--workers", type=int, nargs="+", default=[1, 2], metavar="N",
        help="worker counts (default 1 2)",
    )  # fmt: skip
    parser.add_argument(
        "--executors", nargs="+", choices=("local", "ray"), default=["local", "ray"],
        help="executors (default: local ray)",
    )  # fmt: skip
    parser.add_argument("--repeat", type=int, default=1, metavar="R", help="runs per setting")
    parser.add_argument("--seed", type=int, default=0, help="seed of the start poses")
    parser.add_argument("--json", metavar="FILE", help="write the rows as JSON")


#: Benchmark name -> its grammar, in the order ``tamp bench --help`` lists them; the benchmark
#: itself is the module :mod:`tamp.tools.bench.<name>`.
BENCHMARKS: dict[str, Benchmark] = {
    "midlevel": Benchmark(
        "Mid-level planners on every catalogue object: grasps, placements and their run times.",
        _midlevel,
    ),
    "ik": Benchmark(
        "Batched IK solves/s and success, and robot collision checks/s (fcl, and coal for "
        "reference).",
        _ik,
    ),
    "tasks": Benchmark(
        "The paper's Table I: seconds per planner and per object for the packing, assembly and "
        "tool tasks.",
        _tasks,
    ),
    "motion": Benchmark(
        "Free-motion planning of the low-level tier: times, path lengths, collision checks/s.",
        _motion,
    ),
    "regrasp": Benchmark(
        "Regrasp solver run times per object (the paper's Table I): IK/CD at init, regrasp, goal.",
        _regrasp,
    ),
    "simulate": Benchmark(
        "Physics simulation speed: seconds per plan and the ratio to the plan's duration.",
        _simulate,
    ),
    "variants": Benchmark(
        "Robustness on variants of the shipped tasks: other start poses, the same goals.",
        _variants,
    ),
    "flips": Benchmark(
        "Regrasp queries on user-like meshes: placement-to-placement reorientations, planned "
        "with motion and validated.",
        _flips,
    ),
    "generality": Benchmark(
        "Mid-level planners on meshes as users bring them: rough, noisy, concave, open, large.",
        _generality,
    ),
    "serve": Benchmark(
        "The planning service's latency and throughput.",
        _serve,
    ),
    "batch": Benchmark(
        "Batch throughput: tasks per minute of tamp batch with 1 and 2 workers, local and Ray.",
        _batch,
    ),
}
