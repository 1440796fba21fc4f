"""Robustness on variants of the shipped tasks: other start poses, the same goals.

For each task named (default: packing, assembly, tool), ``--count`` variants (default 6) put
every object at a random start: one of the mid-level's stable placements of its mesh, at a
random yaw and a random table position within ``--radius`` (m) of its shipped start (numpy
generator seeded with ``--seed`` plus the variant number, so the variants are the same on
every run). A draw whose starts overlap each other or an obstacle (an input error of the
checks before planning) is drawn again, at most :data:`MAX_DRAWS` times. Each variant is
solved with motion planning (all three tiers, the plan validated) and its plan executed in
MuJoCo (:func:`tamp.checks.simulate.simulate_plan`).

One row per variant: ``task``, ``variant``, ``status`` (``solved``, ``unsolvable``,
``undecided``, ``no-motion`` when the motion tier failed, ``error``), ``regrasps`` (summed over
the actions), ``valid`` (the written plan passes the validator), ``physics`` (``ok``,
``failed`` or ``-``), ``detail`` (the first failure line or error) and ``solve_s``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError, ReorientError
from midlevel.resting_poses import placement_at
from tamp.checks.simulate import load_plan_file, simulate_plan
from tamp.core.scene import load_scene
from tamp.core.solve import solve_task
from tamp.core.task import resolve_task
from tamp.core.task_checks import build_checked_world
from tamp.tools.bench import progress as _progress
from tamp.tools.bench import write_rows
from tamp.tools.taskgen import variant_scene

__all__ = ["run", "variant_scene", "TABLE_KEYS", "MAX_DRAWS"]

#: Keys of every row, in print order.
TABLE_KEYS = ("task", "variant", "status", "regrasps", "valid", "physics", "detail", "solve_s")
#: Draws of start poses per variant before it is given up.
MAX_DRAWS = 50
_DOMAINS = Path(__file__).resolve().parents[3] / "domains"


def _draw(world, rng: np.random.Generator, radius: float) -> dict[str, np.ndarray]:
    starts = {}
    for name, spec in world.scene.objects.items():
        solver = world.solver(name)
        pl = solver.placements[int(rng.integers(len(solver.placements)))]
        angle, r = rng.uniform(0, 2 * np.pi), radius * np.sqrt(rng.uniform())
        xy = spec.T_world_start[:2, 3] + r * np.array([np.cos(angle), np.sin(angle)])
        yaw = float(rng.uniform(-np.pi, np.pi))
        starts[name] = placement_at(pl, tuple(xy), yaw, solver.obj.center_of_mass)
    return starts


def _solve_variant(task: str, k: int, args, tmp: Path, base_world) -> dict:
    src = _DOMAINS / task
    text = (src / "scene.toml").read_text()
    rng = np.random.default_rng(args.seed + k)
    row = {"task": task, "variant": k, "status": "error", "regrasps": None, "valid": None,
           "physics": "-", "detail": "", "solve_s": None}  # fmt: skip
    for _ in range(MAX_DRAWS):
        folder = tmp / f"{task}-{k}"
        folder.mkdir(parents=True, exist_ok=True)
        for f in ("domain.pddl", "problem.pddl"):
            (folder / f).write_text((src / f).read_text())
        (folder / "scene.toml").write_text(variant_scene(text, _draw(base_world, rng, args.radius)))
        t0 = time.perf_counter()
        try:
            result = solve_task(resolve_task(str(folder)), motion=True, out_dir=folder / "out")
        except InputError as exc:
            if "start" in str(exc):  # starts that overlap or do not rest: draw again
                continue
            row["detail"] = f"input: {exc}"
            return row
        except ReorientError as exc:
            row.update(status="no-motion", detail=str(exc), solve_s=time.perf_counter() - t0)
            return row
        row["solve_s"] = round(time.perf_counter() - t0, 2)
        row["status"] = result.status
        if result.plan_path is None:
            row["detail"] = result.report.splitlines()[0] if result.report else ""
            return row
        row["regrasps"] = sum(a.regrasps for a in result.actions)
        row["valid"] = bool(result.validation is not None and result.validation.ok)
        plan, base = load_plan_file(result.plan_path)
        report = simulate_plan(plan, base_dir=base)
        row["physics"] = "ok" if report.ok else "failed"
        if not report.ok:
            row["detail"] = report.failures[0]
        return row
    row["detail"] = f"no overlap-free start in {MAX_DRAWS} draws"
    return row


def run(args: argparse.Namespace) -> int:
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-variants-") as tmp:
        for task in args.tasks:
            world = build_checked_world(load_scene(_DOMAINS / task / "scene.toml"))
            for k in range(args.count):
                _progress(f"[variants] {task} #{k}: drawing starts, solving, simulating ...")
                row = _solve_variant(task, k, args, Path(tmp), world)
                rows.append(row)
                _progress(
                    f"[variants] {task} #{k}: {row['status']}, valid {row['valid']}, "
                    f"physics {row['physics']} {row['detail'][:100]}"
                )
    head = f"{'task':<10} {'#':>2} {'status':<11} {'regr':>4} {'valid':>5} {'physics':>7}  detail"
    print(head)
    print("-" * len(head))
    for r in rows:
        valid = "-" if r["valid"] is None else ("yes" if r["valid"] else "no")
        regr = "-" if r["regrasps"] is None else r["regrasps"]
        print(
            f"{r['task']:<10} {r['variant']:>2} {r['status']:<11} {regr:>4} {valid:>5} "
            f"{r['physics']:>7}  {r['detail'][:90]}"
        )
    solved = [r for r in rows if r["status"] == "solved"]
    print(
        f"{len(rows)} variants: {len(solved)} solved, "
        f"{sum(bool(r['valid']) for r in solved)} valid, "
        f"{sum(r['physics'] == 'ok' for r in solved)} pass the physics check"
    )
    write_rows(args.json, rows)
    return 0
