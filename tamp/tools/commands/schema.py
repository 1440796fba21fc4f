"""``tamp schema scene|plan|geometry``: print the JSON Schema of scene files, of plan files or
of the geometry declarations of plain domains (``geometry.toml``).

The schemas come from the typed models of :mod:`tamp.formats` (the ones scene loading, plan
writing and the validator use), so they cannot drift from what the code reads. Every object
of each forbids additional properties.
"""

from __future__ import annotations

import argparse

__all__ = ["register", "SCHEMAS"]

#: The formats ``tamp schema`` prints.
SCHEMAS = ("scene", "plan", "geometry")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of scene files, plan files or geometry declarations",
        description="Print the JSON Schema (draft 2020-12) of scene files (TOML, "
        "reorient-scene/1), plan files (JSON, reorient-plan/6) or the geometry declarations "
        "of plain PDDL domains (geometry.toml, reorient-geometry/1).",
    )
    parser.add_argument("format", choices=SCHEMAS, help="which file format")
    parser.set_defaults(action="tamp.tools.commands.run.schema:run")
