"""The action of ``tamp schema`` (:mod:`tamp.tools.commands.schema`): print a format's JSON
Schema."""

from __future__ import annotations

import argparse
import json

from tamp.formats import geometry_schema, plan_schema, scene_schema

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    schema = {"scene": scene_schema, "plan": plan_schema, "geometry": geometry_schema}[
        args.format
    ]()
    print(json.dumps(schema, indent=1))
    return 0
