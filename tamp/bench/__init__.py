"""Benchmarks run by ``tamp bench <name>``: one module per benchmark, each exposing
``add_arguments(parser)`` and ``run(args) -> int`` (see :mod:`tamp.commands.bench`)."""

#: Benchmark modules under :mod:`tamp.bench`, in the order ``tamp bench --help`` lists them;
#: a module that does not exist (yet) is skipped.
BENCHMARKS = ("midlevel", "ik", "tasks", "motion", "regrasp")
