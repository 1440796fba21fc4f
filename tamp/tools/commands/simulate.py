"""``tamp simulate PLAN.json``: execute a plan in a physics engine (MuJoCo) and check it.

The robot, gripper, objects and obstacles are rebuilt from the plan file alone
(:mod:`tamp.checks.simulate`). One line per action (grasp held, slip in the hand, release error,
final error, drift of the other objects), then one line per failure.

Exit status: 0 every action succeeded, 1 a failure (the lines say which action, object and
numbers), 2 bad input (one ``error (input): ...`` line). ``--png FILE`` writes a strip of
the key frames (grasp, lift, regrasp placements, release, final; each zoomed on the object
and the hand and captioned, :mod:`tamp.checks.simulate.render`), ``--video FILE.gif`` an
animation; headless either way.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from lowlevel.errors import InputError
from tamp.tools.commands.common import check_output_file

__all__ = ["register", "run", "simulate_and_print"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="execute a plan in a physics engine (MuJoCo): grasps, slip, releases, drift",
        description="Execute a plan JSON in MuJoCo with robot, gripper and objects rebuilt "
        "from the file; report per action whether the grasp held, the slip in the hand, the "
        "release and final pose errors and the drift of every other object.",
    )
    p.add_argument("plan", metavar="PLAN.json", help="plan file written by reorient / solve")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--video", metavar="FILE", help="record the run as an animated GIF")
    rec.add_argument(
        "--png",
        metavar="FILE",
        help="a strip of the key frames (grasp, lift, regrasp placements, release, final), "
        "each zoomed on the object and the hand and captioned with the action and its time",
    )
    p.add_argument(
        "--friction", type=float, metavar="MU", help="friction coefficient (default: the plan's)"
    )
    p.add_argument(
        "--release-tilt", type=float, default=0.0, metavar="DEG_PER_S",
        help="at every release set the object turning at this rate towards the nearest edge "
        "of its support (a knife-edge test; default 0)",
    )  # fmt: skip
    p.add_argument("--json", metavar="REPORT", help="also write the report as JSON")
    p.set_defaults(func=run)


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
    plan, base_dir, friction=None, png=None, video=None, json_path=None, release_tilt_deg=0.0
):
    """Simulate ``plan``, print the summary, write the recordings; returns the report
    (``release_tilt_deg``: deg/s, see :func:`tamp.checks.simulate.simulate_plan`)."""
    from tamp.checks.simulate import simulate_plan

    recorder = None
    if png or video:
        from tamp.checks.simulate.render import Recorder

        recorder = Recorder(plan, "video" if video else "strip")
    report = simulate_plan(
        plan, base_dir=base_dir, friction=friction, recorder=recorder,
        release_tilt=math.radians(release_tilt_deg),
    )  # fmt: skip
    print(report.summary(), flush=True)
    if recorder is not None:
        print(f"wrote {recorder.save(video or png)}")
    if json_path:
        path = Path(json_path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(report.to_json(), indent=1))
        except OSError as exc:
            raise InputError(f"cannot write the report {path}: {exc.strerror}") from None
    return report


def run(args: argparse.Namespace) -> int:
    from tamp.checks.simulate import load_plan_file

    _check_args(args)
    plan, folder = load_plan_file(args.plan)
    report = simulate_and_print(
        plan, folder, friction=args.friction, png=args.png, video=args.video,
        json_path=args.json, release_tilt_deg=args.release_tilt,
    )  # fmt: skip
    return 0 if report.ok else 1
