"""``tamp schema scene|plan``: print the JSON Schema of scene files or of plan files.

Both schemas come from the typed models of :mod:`tamp.formats` (the ones scene loading, plan
writing and the validator use), so they cannot drift from what the code reads. Every object
of both forbids additional properties.
"""

from __future__ import annotations

import argparse
import json

__all__ = ["register", "run", "SCHEMAS"]

#: The formats ``tamp schema`` prints.
SCHEMAS = ("scene", "plan")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of scene files or plan files",
        description="Print the JSON Schema (draft 2020-12) of scene files (TOML, "
        "reorient-scene/1) or plan files (JSON, reorient-plan/5).",
    )
    parser.add_argument("format", choices=SCHEMAS, help="which file format")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tamp.formats import plan_schema, scene_schema

    schema = scene_schema() if args.format == "scene" else plan_schema()
    print(json.dumps(schema, indent=1))
    return 0
