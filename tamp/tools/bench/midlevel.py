"""Mid-level planners on every catalogue object: grasps, placements and their run times.

For each object: the number of grasps and of stable placements, the seconds taken by the
grasp planner and by the placement planner with grasp association (table only), both cold
(no result cache; imports are warmed up once on a cube before timing).
"""

from __future__ import annotations

import argparse
import time

import trimesh

from lowlevel.errors import ReorientError
from midlevel.grasps import GraspParams, plan_grasps
from midlevel.gripper import Gripper, get_gripper
from midlevel.objects import ObjectModel, catalogue, load_object
from midlevel.placements import plan_placements
from tamp.tools.bench import write_rows

__all__ = ["run", "bench_object"]


def bench_object(obj: ObjectModel, gripper: Gripper) -> dict:
    """One row: object, grasps, placements, grasps_s, placements_s."""
    t0 = time.perf_counter()
    grasps = plan_grasps(obj, gripper, GraspParams())
    t1 = time.perf_counter()
    placements = plan_placements(obj, grasps, gripper)
    t2 = time.perf_counter()
    return {
        "object": obj.name,
        "grasps": len(grasps),
        "placements": len(placements),
        "grasps_s": round(t1 - t0, 4),
        "placements_s": round(t2 - t1, 4),
    }


def _warm_up(gripper) -> None:
    cube = ObjectModel("warm_up", trimesh.creation.box([0.04, 0.04, 0.04]), "bench")
    bench_object(cube, gripper)


def run(args: argparse.Namespace) -> int:
    gripper = get_gripper(args.gripper)
    names = list(args.objects or catalogue())
    objects = [load_object(n) for n in names]  # unknown names fail before any timing
    _warm_up(gripper)
    rows = []
    header = f"{'object':<18} {'grasps':>7} {'placements':>10} {'grasps_s':>9} {'placements_s':>12}"
    print(header)
    print("-" * len(header))
    for obj in objects:
        try:
            row = bench_object(obj, gripper)
        except ReorientError as exc:
            row = {"object": obj.name, "grasps": 0, "placements": 0, "grasps_s": None,
                   "placements_s": None, "error": str(exc)}  # fmt: skip
            print(f"{obj.name:<18} error: {exc}")
        else:
            print(
                f"{row['object']:<18} {row['grasps']:>7d} {row['placements']:>10d} "
                f"{row['grasps_s']:>9.3f} {row['placements_s']:>12.3f}"
            )
        rows.append(row)
    timed = [r for r in rows if r["grasps_s"] is not None]
    if timed:
        total = [r["grasps_s"] + r["placements_s"] for r in timed]
        print(f"total per object: mean {sum(total) / len(total):.3f} s, max {max(total):.3f} s")
    write_rows(args.json, rows)
    return 0 if len(timed) == len(rows) else 1
