"""``tamp grasps OBJECT``: plan force-closure grasps of an object and write them as JSON.

JSON layout::

    {"object": name, "gripper": name, "mu": float,
     "grasps": [{"pose_in_object": 4x4 row-major, "width": m,
                 "contacts": [[x, y, z], [x, y, z]], "normals": [[...], [...]],
                 "quality": float}, ...]}
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from lowlevel.errors import InputError, MidLevelError

__all__ = ["register", "run", "grasps_json"]

_log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "grasps",
        help="plan the grasps of an object",
        description="Plan force-closure, collision-free parallel-jaw grasps of an object.",
    )
    parser.add_argument("object", metavar="OBJECT", help="catalogue name or STL/OBJ/PLY file")
    parser.add_argument(
        "--gripper", default="robotiq85", help="robotiq85 or panda (default: robotiq85)"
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
    return {
        "object": object_name,
        "gripper": grasps.gripper,
        "mu": grasps.mu,
        "grasps": grasps.to_json(),
    }


def run(args: argparse.Namespace) -> int:
    from midlevel.cache import cached_plan_grasps
    from midlevel.grasps import GraspParams
    from midlevel.gripper import get_gripper
    from midlevel.objects import load_object

    if not args.mu > 0:
        raise InputError(f"--mu must be > 0, got {args.mu}")
    gripper = get_gripper(args.gripper)
    obj = load_object(args.object, scale=args.scale)
    params = GraspParams(mu=args.mu, seed=args.seed)
    t0 = time.perf_counter()
    cache_dir = Path(args.cache_dir) if args.cache_dir else None
    grasps, hit = cached_plan_grasps(
        obj, gripper, params, cache_dir=cache_dir, use_cache=not args.no_cache
    )
    seconds = time.perf_counter() - t0
    if len(grasps) == 0:
        raise MidLevelError(
            f"no force-closure, collision-free grasp of {obj.name} with the {gripper.name} "
            f"(stroke {gripper.max_width * 1000:.0f} mm, mu {args.mu}); "
            "try another gripper, a larger --mu or check --scale"
        )
    q = grasps.quality
    print(
        f"{obj.name}: {len(grasps)} grasps with {gripper.name} (mu {args.mu}, seed {args.seed}) "
        f"in {seconds:.3f} s{' (cached)' if hit else ''}; width {grasps.widths.min() * 1000:.1f}-"
        f"{grasps.widths.max() * 1000:.1f} mm, quality {q.min():.2f}-{q.max():.2f}"
    )
    if args.json:
        path = Path(args.json)
        try:
            path.write_text(json.dumps(grasps_json(obj.name, grasps)))
        except OSError as exc:
            raise InputError(f"cannot write {path}: {exc.strerror}") from None
        print(f"wrote {path}")
    if args.png:
        from midlevel.plotting import plot_grasps

        plot_grasps(obj, grasps, gripper, args.png)
        print(f"wrote {args.png}")
    return 0
