"""Benchmarks run by ``tamp bench <name>``: one module per benchmark, each exposing
``run(args) -> int``; their help sentences and options are in :mod:`tamp.tools.bench.options`
(see :mod:`tamp.tools.commands.bench`). This package's helpers print a benchmark's progress and
write its rows."""

import json
import os
import sys
from pathlib import Path

__all__ = ["progress", "write_rows"]


def progress(msg: str) -> None:
    """One progress line of a running benchmark, on stderr (the figures go to stdout)."""
    print(msg, file=sys.stderr, flush=True)


def write_rows(path: str | os.PathLike | None, rows: list[dict]) -> None:
    """Write benchmark ``rows`` (a list of dicts) as JSON to ``path`` (parents created) and
    say so on stdout; nothing when ``path`` is ``None``."""
    if not path:
        return
    out = Path(path).expanduser()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print(f"wrote {out}")
