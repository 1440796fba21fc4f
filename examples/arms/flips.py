"""Generated flips for two arms: how often the dual-arm search hands over, regrasps on the table,
or does both, and its time per query against single-arm planning of the same flips.

    python examples/arms/flips.py [--count 20] [--seed 0]

Each flip puts the L block (puzzle_l) at a random stable placement and yaw at a random spot of
the table between two Franka Pandas 0.95 m apart (examples/arms/flip_handover.toml's arms and
regrasp spots), and asks for a random other placement elsewhere (seeded: numpy's generator
seeded [seed, k]), turned over (the goal placement's up axis more than 90 degrees from the
start's). The dual-arm planner runs with the scene's default costs (a handover and a
table regrasp cost the same, 20); the single-arm planner is the left arm alone (the right arm
absent), on the same flip. Per query: planning seconds; the handover nodes are computed once
(reported apart) and the first query of each planner also pays its regrasp spots' nodes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "arms" / "flip_handover.toml"


def flips(world, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` (start, goal) object poses: random placements at random table spots."""
    from midlevel.resting_poses import placement_at

    solver = world.solver("puzzle_l", "left")
    obj, placements = solver.obj, solver.placements
    out = []
    for k in range(count):
        rng = np.random.default_rng([seed, k])
        # a start placement and a goal placement turned over (their support facets' normals
        # more than 90 degrees apart, object frame): most such flips need a regrasp
        i = int(rng.integers(len(placements)))
        down = [np.asarray(p.facet_normal, dtype=np.float64) for p in placements]
        over = [j for j in range(len(placements)) if float(down[i] @ down[j]) < 0.0]
        j = int(rng.choice(over)) if over else (i + 1) % len(placements)
        xy_s = rng.uniform([0.35, -0.3], [0.6, 0.3])
        xy_g = rng.uniform([0.35, -0.3], [0.6, 0.3])
        T_s = placement_at(placements[i], tuple(xy_s), float(rng.uniform(-np.pi, np.pi)),
                           obj.center_of_mass)  # fmt: skip
        T_g = placement_at(placements[j], tuple(xy_g), float(rng.uniform(-np.pi, np.pi)),
                           obj.center_of_mass)  # fmt: skip
        out.append((T_s, T_g))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    from midlevel.dual_graph import DualCosts
    from midlevel.dual_regrasp import DualPlan, plan_dual
    from tamp.core.scene import load_scene, scene_from_dict
    from tamp.core.world import build_world

    scene = load_scene(SCENE)
    world = build_world(scene)
    import tomllib

    data = tomllib.loads(SCENE.read_text())
    left = data["robots"][0]
    single = {k: v for k, v in data.items() if k != "robots"}
    single["robot"] = {k: v for k, v in left.items() if k != "arm"}
    one_arm = build_world(scene_from_dict(single, SCENE))
    solvers = {arm: world.solver("puzzle_l", arm) for arm in world.arms}
    alone = one_arm.solver("puzzle_l")
    t0 = time.perf_counter()
    handovers = world.handovers("puzzle_l")  # once: they depend on the arms, not the query
    print(f"handover nodes: {len(handovers)} with {sum(len(h) for h in handovers)} pairs "
          f"({time.perf_counter() - t0:.1f} s, once)")  # fmt: skip
    obj = solvers["left"].obj
    rows = []
    for k, (T_s, T_g) in enumerate(flips(world, args.count, args.seed)):
        t0 = time.perf_counter()
        dual = plan_dual(obj, solvers, T_s, T_g, costs=DualCosts(), handover_poses=handovers)
        t_dual = time.perf_counter() - t0
        t0 = time.perf_counter()
        one = alone.reorient(T_s, T_g)
        t_one = time.perf_counter() - t0
        if isinstance(dual, DualPlan):
            kind = {(True, False): "handover", (False, True): "table", (True, True): "both",
                    (False, False): "direct"}[(dual.handovers > 0, dual.table_regrasps > 0)]  # fmt: skip
        else:
            kind = "failed"
        rows.append((k, kind, t_dual, t_one, one.ok))
        print(f"flip {k:2d}: two arms {kind:8s} {t_dual:6.2f} s | one arm "
              f"{'solved' if one.ok else 'failed':6s} {t_one:6.2f} s", flush=True)  # fmt: skip
    kinds = [r[1] for r in rows]
    later = rows[1:] if len(rows) > 1 else rows
    print(f"two arms: {kinds.count('handover')} handover, {kinds.count('table')} table, "
          f"{kinds.count('both')} both, {kinds.count('direct')} direct, "
          f"{kinds.count('failed')} failed of {len(rows)}")  # fmt: skip
    print(f"one arm: {sum(r[4] for r in rows)} solved of {len(rows)}")
    print(f"first query: two arms {rows[0][2]:.2f} s, one arm {rows[0][3]:.2f} s")
    print(f"median per query after the first: two arms "
          f"{float(np.median([r[2] for r in later])):.2f} s, one arm "
          f"{float(np.median([r[3] for r in later])):.2f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
