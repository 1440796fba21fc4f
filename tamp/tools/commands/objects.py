"""``tamp objects``: list the catalogue objects with their size and volume, and the fixtures."""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "objects",
        help="list the catalogue objects and the fixtures",
        description="List the catalogue objects (name, extents in mm, volume in cm^3, "
        "description) and the fixtures a scene can name as obstacles (the packing box, with "
        "its inside dimensions).",
    )
    parser.set_defaults(action="tamp.tools.commands.run.objects:run")
