"""The ``tamp`` command line: one entry point, one module per subcommand.

Start-up rule: each subcommand is split into its grammar and its action. The grammar module
:mod:`tamp.tools.commands.<name>` is light (argparse, the help texts, checks of the arguments
alone): ``register(subparsers)`` adds its parser and sets ``action`` to the dotted path
``"module:function"`` of a ``run(args) -> int`` function. The action's module (e.g.
:mod:`tamp.tools.commands.run.solve`) imports what it needs at its top, and :func:`main`
imports it (:func:`runner`) only when that command runs, so that ``tamp --help``, ``tamp
objects`` and ``tamp solve --help`` load none of the planners.

Every :class:`ReorientError` becomes a one-line message naming the tier that failed, and exit
status 2. Warnings (e.g. a read-only result cache) are printed once each as one line
``warning: ...`` on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import TextIO

from lowlevel.errors import ReorientError

__all__ = ["main", "build_parser", "runner", "COMMANDS"]

#: Subcommand grammar modules under :mod:`tamp.tools.commands`, registered in this order.
COMMANDS = (
    "objects",
    "grasps",
    "placements",
    "reorient",
    "validate",
    "simulate",
    "solve",
    "bench",
    "schema",
    "view",
    "serve",
    "batch",
    "precompute",
    "robot",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tamp",
        description="Task and motion planning for object reorientation.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"tamp.tools.commands.{name}")
        except ModuleNotFoundError as exc:  # a subcommand not built yet
            if exc.name == f"tamp.tools.commands.{name}":
                continue
            raise
        module.register(sub)
    return parser


def runner(action: str) -> Callable[[argparse.Namespace], int]:
    """The function that the dotted path ``"module:function"`` names, its module imported now
    (where :func:`main` imports a command's action, see the module docstring; ``tamp bench``
    imports its benchmark's module the same way, :func:`tamp.tools.commands.bench.run`)."""
    module, _, name = action.partition(":")
    return getattr(importlib.import_module(module), name)


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """:func:`warnings.showwarning` for the CLI: ``warning: <message>`` on one line, without
    Python's ``file:line`` echo."""
    text = " ".join(str(message).split())
    print(f"warning: {text}", file=sys.stderr if file is None else file, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI with ``argv`` (defaults to ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s: %(message)s",
    )
    action = getattr(args, "action", None)
    if action is None:  # no subcommand (or no benchmark): the help of what was given
        getattr(args, "show_help", parser.print_help)()
        return 1
    try:
        with warnings.catch_warnings():
            # the same message from several places (e.g. one cache per planner) is shown once
            warnings.filterwarnings("once", category=UserWarning)
            warnings.showwarning = _show_warning
            return int(runner(action)(args) or 0)
    except ReorientError as exc:
        print(f"error ({exc.tier}): {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
