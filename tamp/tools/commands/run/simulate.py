"""The action of ``tamp simulate`` (:mod:`tamp.tools.commands.simulate`): execute a plan file in
MuJoCo, print the report, write the recordings; :func:`simulate_and_print` also serves
``tamp solve --simulate``."""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

from lowlevel.errors import InputError
from tamp.checks.simulate import SimulationReport, load_plan_file, simulate_plan
from tamp.checks.simulate.render import Recorder
from tamp.formats import PlanFile
from tamp.tools.commands.common import check_output_file

__all__ = ["run", "simulate_and_print"]


def _check_args(args: argparse.Namespace) -> None:
    if args.friction is not None and not (math.isfinite(args.friction) and args.friction > 0):
        raise InputError(f"--friction must be a positive finite number, got {args.friction}")
    tilt = getattr(args, "release_tilt", 0.0)
    if not (math.isfinite(tilt) and tilt >= 0):
        raise InputError(f"--release-tilt must be a finite rate >= 0 deg/s, got {tilt}")
    if args.video is not None and not str(args.video).lower().endswith(".gif"):
        raise InputError(f"--video {args.video}: only animated GIF is written (use a .gif name)")
    if args.png is not None and not str(args.png).lower().endswith(".png"):
        raise InputError(f"--png {args.png}: expected a .png file name")
    check_output_file("--video", args.video)
    check_output_file("--png", args.png)
    check_output_file("--json", getattr(args, "json", None))


def simulate_and_print(
    plan: PlanFile,
    base_dir: str | os.PathLike | None,
    friction: float | None = None,
    png: str | Path | None = None,
    video: str | Path | None = None,
    json_path: str | os.PathLike | None = None,
    release_tilt_deg: float = 0.0,
) -> SimulationReport:
    """Simulate ``plan``, print the summary, write the recordings; returns the report
    (``release_tilt_deg``: deg/s, see :func:`tamp.checks.simulate.simulate_plan`)."""
    recording = video or png  # the GIF when both are asked for
    recorder = Recorder(plan, "video" if video else "strip") if recording else None
    report = simulate_plan(
        plan, base_dir=base_dir, friction=friction, recorder=recorder,
        release_tilt=math.radians(release_tilt_deg),
    )  # fmt: skip
    print(report.summary(), flush=True)
    if recorder is not None and recording:
        print(f"wrote {recorder.save(recording)}")
    if json_path:
        path = Path(json_path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(report.to_json(), indent=1))
        except OSError as exc:
            raise InputError(f"cannot write the report {path}: {exc.strerror}") from None
    return report


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    plan, folder = load_plan_file(args.plan)
    report = simulate_and_print(
        plan, folder, friction=args.friction, png=args.png, video=args.video,
        json_path=args.json, release_tilt_deg=args.release_tilt,
    )  # fmt: skip
    return 0 if report.ok else 1
