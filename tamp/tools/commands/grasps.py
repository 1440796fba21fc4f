"""``tamp grasps OBJECT``: plan force-closure grasps of an object and write them as JSON.

JSON layout::

    {"object": name, "gripper": name, "mu": float,
     "grasps": [{"pose_in_object": 4x4 row-major, "width": m,
                 "contacts": [[x, y, z], [x, y, z]], "normals": [[...], [...]],
                 "quality": float, "seat_points": [int, int], "seat_spread": [m, m],
                 "seat_tilt": [rad, rad], "robustness": float}, ...]}

(contacts where the pads rest, normals of their rest planes, resting points per pad, their
spread and the rest planes' tilt, and the probability that the grasp still closes under
object pose noise: :mod:`midlevel.seating`, :func:`midlevel.grasps.plan_grasps`.)
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from lowlevel.errors import InputError
from tamp.tools.commands.common import CLI_SCALE_HINT, check_output_file, no_grasp_error

__all__ = ["register", "run", "grasps_json", "DEFAULT_GRIPPER"]

#: The gripper of ``tamp grasps`` / ``tamp placements`` when none is given: the hand of the
#: default robot (the Franka Panda), the gripper a scene file gets by default.
DEFAULT_GRIPPER = "panda"

_log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "grasps",
        help="plan the grasps of an object",
        description="Plan force-closure, collision-free parallel-jaw grasps of an object.",
    )
    parser.add_argument("object", metavar="OBJECT", help="catalogue name or STL/OBJ/PLY file")
    parser.add_argument(
        "--gripper",
        default=DEFAULT_GRIPPER,
        help=f"panda or robotiq85 (default: {DEFAULT_GRIPPER}, the hand of the default robot, "
        "as in scene files)",
    )
    parser.add_argument("--mu", type=float, default=0.3, help="friction coefficient (> 0)")
    parser.add_argument("--seed", type=int, default=0, help="surface sampling seed")
    parser.add_argument("--scale", type=float, default=1.0, help="mesh scale (0.001 for mm)")
    parser.add_argument("--json", metavar="FILE", help="write the grasps to FILE as JSON")
    parser.add_argument("--png", metavar="FILE", help="draw the grasps to FILE")
    parser.add_argument("--cache-dir", metavar="DIR", help="grasp cache directory")
    parser.add_argument("--no-cache", action="store_true", help="ignore and do not fill the cache")
    parser.set_defaults(func=run)


def grasps_json(object_name: str, grasps) -> dict:
    """The documented JSON document for a :class:`~midlevel.grasps.GraspSet`."""
    from tamp.core.plan_io import grasps_json as grasp_entries

    return {
        "object": object_name,
        "gripper": grasps.gripper,
        "mu": grasps.mu,
        "grasps": grasp_entries(grasps),
    }


def run(args: argparse.Namespace) -> int:
    from midlevel.cache import cached_plan_grasps
    from midlevel.grasps import GraspParams
    from midlevel.gripper import get_gripper
    from midlevel.objects import MeshScaleError, load_object

    if not args.mu > 0:
        raise InputError(f"--mu must be > 0, got {args.mu}")
    json_path = check_output_file("--json", args.json)
    png_path = check_output_file("--png", args.png)
    gripper = get_gripper(args.gripper)
    try:
        obj = load_object(args.object, scale=args.scale)
    except MeshScaleError as exc:
        raise exc.with_hint(CLI_SCALE_HINT) from None
    params = GraspParams(mu=args.mu, seed=args.seed)
    t0 = time.perf_counter()
    cache_dir = Path(args.cache_dir) if args.cache_dir else None
    grasps, hit = cached_plan_grasps(
        obj, gripper, params, cache_dir=cache_dir, use_cache=not args.no_cache
    )
    seconds = time.perf_counter() - t0
    if len(grasps) == 0:
        raise no_grasp_error(obj, gripper, args.mu)
    q = grasps.quality
    print(
        f"{obj.name}: {len(grasps)} grasps with {gripper.name} (mu {args.mu}, seed {args.seed}) "
        f"in {seconds:.3f} s{' (cached)' if hit else ''}; width {grasps.widths.min() * 1000:.1f}-"
        f"{grasps.widths.max() * 1000:.1f} mm, quality {q.min():.2f}-{q.max():.2f}"
    )
    if json_path is not None:
        path = json_path
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(grasps_json(obj.name, grasps)))
        except OSError as exc:
            raise InputError(f"cannot write {path}: {exc.strerror}") from None
        print(f"wrote {path}")
    if png_path is not None:
        from midlevel.plotting import plot_grasps

        plot_grasps(obj, grasps, gripper, png_path)
        print(f"wrote {args.png}")
    return 0
