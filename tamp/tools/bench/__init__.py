"""Benchmarks run by ``tamp bench <name>``: one module per benchmark, each exposing
``add_arguments(parser)`` and ``run(args) -> int`` (see :mod:`tamp.tools.commands.bench`)."""

#: Benchmark modules under :mod:`tamp.tools.bench`, in the order ``tamp bench --help`` lists them;
#: a module that does not exist (yet) is skipped.
BENCHMARKS = (
    "midlevel",
    "ik",
    "tasks",
    "motion",
    "regrasp",
    "simulate",
    "variants",
    "flips",
    "generality",
    "serve",
    "batch",
)


def progress(msg: str) -> None:
    """One progress line of a running benchmark, on stderr (the figures go to stdout)."""
    import sys

    print(msg, file=sys.stderr, flush=True)


def write_rows(path, rows) -> None:
    """Write benchmark ``rows`` (a list of dicts) as JSON to ``path`` (parents created) and
    say so on stdout; nothing when ``path`` is ``None``."""
    if not path:
        return
    import json
    from pathlib import Path

    out = Path(path).expanduser()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}")
