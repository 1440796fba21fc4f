"""The action of ``tamp validate`` (:mod:`tamp.tools.commands.validate`): replay a plan file
with the validator and print the report."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from lowlevel.errors import InputError
from tamp.checks.validate import validate_plan
from tamp.core.plan_io import read_plan
from tamp.tools.commands.common import check_output_file

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.resolution) and args.resolution > 0):
        raise InputError(
            f"--resolution must be a positive finite number of radians, got {args.resolution}"
        )
    check_output_file("--json", args.json)
    plan = read_plan(args.plan)
    try:
        report = validate_plan(
            plan, resolution=args.resolution, base_dir=Path(args.plan).resolve().parent
        )
    except InputError as exc:
        if str(exc).startswith("resolution "):
            raise InputError(f"--{exc}") from None
        raise
    print(report.summary())
    if args.json:
        path = Path(args.json)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(report.to_json(), indent=1))
        except OSError as exc:
            raise InputError(f"cannot write the report {path}: {exc.strerror}") from None
    return 0 if report.ok else 1
