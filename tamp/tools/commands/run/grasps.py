"""The action of ``tamp grasps`` (:mod:`tamp.tools.commands.grasps`, which documents the JSON
layout): plan (or read from the cache) an object's grasps, print a summary, write them."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from lowlevel.errors import InputError
from midlevel.cache import cached_plan_grasps
from midlevel.grasps import GraspParams, GraspSet
from midlevel.gripper import get_gripper
from midlevel.objects import MeshScaleError, load_object
from midlevel.plotting import plot_grasps
from tamp.tools.commands.common import CLI_SCALE_HINT, check_output_file, no_grasp_error
from tamp.tools.outputs import grasps_json as grasp_entries

__all__ = ["run", "grasps_json"]


def grasps_json(object_name: str, grasps: GraspSet) -> dict:
    """The documented JSON document for a :class:`~midlevel.grasps.GraspSet`."""
    return {
        "object": object_name,
        "gripper": grasps.gripper,
        "mu": grasps.mu,
        "grasps": grasp_entries(grasps),
    }


def run(args: argparse.Namespace) -> int:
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
        plot_grasps(obj, grasps, gripper, png_path)
        print(f"wrote {args.png}")
    return 0
