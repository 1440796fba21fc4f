"""The paper's Table I: seconds per planner and per object for the packing, assembly and tool tasks.

Every task of ``domains/`` named on the command line (default: packing, assembly, tool) is
solved twice with :func:`tamp.core.solve.solve_task`: ``cold`` (a fresh, empty result cache) and
``warm`` (the same cache, a new world: grasps, placements, the regrasp nodes (IK, primitives,
collision checks) and the trajectories come from the cache; the symbolic search, the regrasp
graph search and the plan checks run again). Packing with 5 and 8 objects (generated scenes:
puzzle blocks standing in two or three packing boxes) shows how the times grow.

One row per task, object and cache state with the keys ``task``, ``object``, ``grasps_s``,
``placements_s``, ``ik_init_s``, ``ik_regrasp_s``, ``ik_goal_s``, ``search_s`` (the mid-level
stages, summed over every query of that object, rejected ones included), ``motion_s``,
``symbolic_s`` (the task's task-planning time, on every row of the task), ``rounds``,
``total_s`` (the object's mid-level and motion seconds), ``regrasps`` and ``cache``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError, ReorientError
from lowlevel.transform import rpy_to_matrix
from midlevel.objects import load_object
from tamp.core.pddl import DOMAINS_DIR
from tamp.core.solve import solve_task
from tamp.core.task import TaskFiles, resolve_task
from tamp.tools.bench import write_rows
from tamp.tools.taskgen import packing_problem

__all__ = ["run", "bench_task", "packing_task", "TABLE_KEYS"]

#: Keys of every row, in print order.
TABLE_KEYS = (
    "task",
    "object",
    "grasps_s",
    "placements_s",
    "ik_init_s",
    "ik_regrasp_s",
    "ik_goal_s",
    "search_s",
    "motion_s",
    "symbolic_s",
    "rounds",
    "total_s",
    "regrasps",
    "cache",
)
_STAGES = ("grasps_s", "placements_s", "ik_init_s", "ik_regrasp_s", "ik_goal_s", "search_s")
_MESHES = ("puzzle_l", "puzzle_t", "puzzle_z")
_STANDING = (np.pi / 2, np.pi / 2, 0.0)  # on an end face, the 40 mm side along the box's x
#: puzzle_z on its long side, 60 mm across the box (on an end face its centre of mass lies
#: over the face's edge: not a stable goal)
_Z_STANDING = (-np.pi / 2, 0.0, np.pi)


def _rows(result, cache: str) -> list[dict]:
    rows = []
    for a in result.actions:
        t = result.per_object.get(a.object_name, {})
        row = {"task": result.task, "object": a.object_name}
        row.update({k: round(float(t.get(k, 0.0)), 4) for k in _STAGES})
        row["motion_s"] = round(float(t.get("motion_s", 0.0)), 4)
        row["symbolic_s"] = round(float(result.timings["symbolic_s"]), 4)
        row["rounds"] = result.rounds
        row["total_s"] = round(sum(row[k] for k in _STAGES) + row["motion_s"], 4)
        row["regrasps"] = a.regrasps
        row["cache"] = cache
        rows.append(row)
    return rows


def bench_task(
    task: str | os.PathLike | TaskFiles | Sequence[str | os.PathLike | None],
    motion: bool = True,
    seed: int = 0,
) -> list[dict]:
    """Rows of one task (a folder or a ``(domain, problem, scene)`` triple), cold then warm.

    A task that fails gives one row per cache state with ``object`` ``"-"`` and an ``error``.
    """
    files = resolve_task(task)
    cache_dir = Path(tempfile.mkdtemp(prefix="tamp-bench-cache-"))
    rows: list[dict] = []
    try:
        for cache in ("cold", "warm"):
            try:
                result = solve_task(files, motion=motion, seed=seed, cache_dir=cache_dir)
            except ReorientError as exc:
                rows.append({"task": files.name, "object": "-", "cache": cache, "error": str(exc)})
                continue
            if result.status != "solved":
                rows.append(
                    {"task": files.name, "object": "-", "cache": cache,
                     "error": result.report.splitlines()[0]}
                )  # fmt: skip
                continue
            rows += _rows(result, cache)
    finally:
        shutil.rmtree(cache_dir, ignore_errors=True)
    return rows


def _fmt(v) -> str:
    return f"[{', '.join(f'{float(x):.6f}' for x in v)}]"


def packing_task(n: int, folder: str | Path) -> Path:
    """Write a packing task with ``n`` (1..9) puzzle blocks into ``folder``; returns the folder.

    The blocks stand in packing boxes (three to a box, 45 mm apart) at (0.42, 0.15),
    (0.6, 0.15) and (0.36, 0.33); they start lying flat on the table in rows in front of
    the robot, every third one upside down. The two regrasp spots, (0.26, 0.06) and
    (0.72, -0.04), are clear of the boxes and of the start poses.
    """
    if not 1 <= n <= 9:
        raise InputError(f"packing_task: 1 to 9 objects, got {n}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(DOMAINS_DIR / "packing" / "domain.pddl", folder / "domain.pddl")
    boxes = [(0.42, 0.15), (0.6, 0.15), (0.36, 0.33)][: -(-n // 3)]
    grid = [(x, y) for y in (-0.2, -0.32, -0.09) for x in (0.32, 0.42, 0.52, 0.62)]

    def rest(mesh, rpy, xy, z0):
        R = rpy_to_matrix(*rpy)
        v = load_object(mesh).vertices @ R.T
        lo, hi = v.min(axis=0), v.max(axis=0)
        return np.array([xy[0] - (lo[0] + hi[0]) / 2, xy[1] - (lo[1] + hi[1]) / 2, z0 - lo[2]])

    lines = [
        f"# Generated packing task: {n} puzzle blocks in {len(boxes)} packing box(es).",
        "[robot]",
        'name = "panda"',
        "",
    ]
    for j, (bx, by) in enumerate(boxes):
        lines += ["[[obstacles]]", f'name = "box{j + 1}"', 'mesh = "packing_box"']
        lines += [f"pose = {{ xyz = [{bx}, {by}, 0.0] }}", ""]
    for xy in ((0.26, 0.06), (0.72, -0.04)):
        lines += ["[[regrasp]]", f"xy = [{xy[0]}, {xy[1]}]", ""]
    for i in range(n):
        mesh = _MESHES[i % 3]
        bx, by = boxes[i // 3]
        rpy = _Z_STANDING if mesh == "puzzle_z" else _STANDING
        goal = rest(mesh, rpy, (bx, by + 0.045 * (i % 3 - 1)), 0.005)
        start_rpy = (np.pi if i % 3 == 2 else 0.0, 0.0, 0.25 * (i % 4) - 0.3)
        start = rest(mesh, start_rpy, grid[i], 0.0)
        lines += [f"[objects.item_{i + 1}]", f'mesh = "{mesh}"']
        lines += [f"start = {{ xyz = {_fmt(start)}, rpy = {_fmt(start_rpy)} }}"]
        lines += [f"goal = {{ xyz = {_fmt(goal)}, rpy = {_fmt(rpy)} }}"]
        lines += ["backward = [0, 0, 1]", ""]
    (folder / "scene.toml").write_text("\n".join(lines))

    items = [f"item_{i + 1}" for i in range(n)]
    (folder / "problem.pddl").write_text(packing_problem(items, f"pack-{n}-objects"))
    return folder


def _print(rows: list[dict]) -> None:
    head = (
        f"{'task':<14} {'object':<13} {'cache':<5} {'grasps':>7} {'place':>6} {'ik_ini':>7} "
        f"{'ik_reg':>7} {'ik_goal':>7} {'search':>7} {'motion':>7} {'symb':>6} {'rnd':>3} "
        f"{'total':>7} {'rg':>3}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        if "error" in r:
            print(f"{r['task']:<14} {'-':<13} {r['cache']:<5} error: {r['error']}")
            continue
        print(
            f"{r['task']:<14} {r['object']:<13} {r['cache']:<5} {r['grasps_s']:>7.3f} "
            f"{r['placements_s']:>6.3f} {r['ik_init_s']:>7.3f} {r['ik_regrasp_s']:>7.3f} "
            f"{r['ik_goal_s']:>7.3f} {r['search_s']:>7.3f} {r['motion_s']:>7.3f} "
            f"{r['symbolic_s']:>6.2f} {r['rounds']:>3d} {r['total_s']:>7.3f} {r['regrasps']:>3d}"
        )


def run(args: argparse.Namespace) -> int:
    rows: list[dict] = []
    tasks: list[Path] = [DOMAINS_DIR / name for name in args.tasks]
    tmp = Path(tempfile.mkdtemp(prefix="tamp-bench-tasks-"))
    try:
        for n in args.scaling or ():
            tasks.append(packing_task(n, tmp / f"packing_{n}"))
        for task in tasks:
            rows += bench_task(task, motion=not args.no_motion, seed=args.seed)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    _print(rows)
    for cache in ("cold", "warm"):
        per_task: dict[str, float] = {}
        for r in rows:
            if r.get("cache") == cache and "error" not in r:
                per_task[r["task"]] = per_task.get(r["task"], r["symbolic_s"]) + r["total_s"]
        if per_task:
            text = ", ".join(f"{k} {v:.1f} s" for k, v in per_task.items())
            print(f"{cache}: per task (mid-level + motion + symbolic): {text}")
    write_rows(args.json, rows)
    return 0 if all("error" not in r for r in rows) else 1
