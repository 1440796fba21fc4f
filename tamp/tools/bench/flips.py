"""Regrasp queries on user-like meshes: placement-to-placement reorientations, planned with
motion and validated.

For each mesh of :mod:`tamp.tools.bench.generality` named (default: every one but the large
sphere), made at ``--size`` (its largest side, metres; default 0.07) and written as an STL
file (so it is loaded the way a user's file is), the object's stable placements are planned
and ``--pairs`` (start, goal) placement pairs are drawn (seeded; from every ordered pair, or
from a sample of 2,000 of them for an object with many placements), the goal a different
placement from the start, preferring pairs whose accessible grasps are disjoint (flips that
need a regrasp). The scene is written like ``examples/scenes/puzzle_flip.toml``: the default
Panda, two regrasp spots, no obstacles; the start at (0.5, 0.0), the goal at (0.42, 0.2), both
on the table. A pair is *connected at the placement level* when the placements' accessible
grasps (the grasps whose hand clears the table) join the start to the goal through shared
grasps, ignoring the robot: only those can be solved at all. The goal is a placement that
holds (:attr:`~midlevel.placements.Placement.holds`; the start may be any, as an object
found resting there is). Each query runs ``tamp reorient`` (all three tiers and the
validator), then executes the plan in physics (:func:`tamp.checks.simulate.simulate_plan`).

One row per query: ``mesh``, ``start``, ``goal`` (placement indices), ``flip`` (no shared
accessible grasp), ``connected``, ``status`` (``solved``, ``infeasible``, ``error``),
``valid``, ``regrasps``, ``seconds``, ``detail`` (the one-line failure), ``physics``
(``ok``, ``fails`` or ``None`` when not solved) and ``topples`` (the releases, at a regrasp
spot or the goal, after which the object did not stay put in the simulation). The summary
gives the share of connected queries solved and of solved queries valid (target: at least
90 % and all of them), and the releases that toppled (target: none).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from midlevel.grasps import plan_grasps
from midlevel.gripper import get_gripper
from midlevel.objects import load_object
from midlevel.placements import plan_placements
from midlevel.resting_poses import placement_at
from tamp.checks.simulate import load_plan_file, simulate_plan
from tamp.checks.simulate.report import RELEASE_MAX_DEG, RELEASE_MAX_MM
from tamp.tools.bench import progress as _progress
from tamp.tools.bench import write_rows
from tamp.tools.bench.generality import make_mesh
from tamp.tools.cli import main

__all__ = ["run", "placement_connected", "TABLE_KEYS"]

TABLE_KEYS = (
    "mesh", "start", "goal", "flip", "connected", "status", "valid", "regrasps", "seconds",
    "detail", "physics", "topples",
)  # fmt: skip
_START_XY, _GOAL_XY = (0.5, 0.0), (0.42, 0.2)
_MAX_CANDIDATES = 2000


def placement_connected(grasp_sets: list[np.ndarray], i: int, j: int) -> bool:
    """Whether placement ``i`` reaches placement ``j`` through placements that share
    accessible grasps (``grasp_sets[k]``: the grasp ids accessible in placement ``k``)."""
    sets = [set(np.asarray(g).tolist()) for g in grasp_sets]
    seen, todo = {i}, [i]
    while todo:
        k = todo.pop()
        if k == j:
            return True
        for m, s in enumerate(sets):
            if m not in seen and sets[k] & s:
                seen.add(m)
                todo.append(m)
    return False


def _pose_table(T: np.ndarray) -> str:
    rows = ", ".join("[" + ", ".join(f"{v:.9f}" for v in row) + "]" for row in T)
    return f"{{ matrix = [{rows}] }}"


def _scene(mesh_path: Path, T_start: np.ndarray, T_goal: np.ndarray) -> str:
    return (
        '[robot]\nname = "panda"\ngripper = "panda"\n\n'
        "[planner]\nmu = 0.3\nomega = 0.05\nseed = 0\n\n"
        "[[regrasp]]\nxy = [0.45, -0.25]\n\n[[regrasp]]\nxy = [0.45, 0.25]\nyaw = 0.5\n\n"
        f'[objects.part]\nmesh = "{mesh_path.name}"\n'
        f"start = {_pose_table(T_start)}\ngoal = {_pose_table(T_goal)}\n"
        "backward = [0, 0, 1]\n"
    )


def _query(folder: Path, mesh_path: Path, obj, placements, i: int, j: int, rng) -> dict:
    com = obj.center_of_mass
    T_s = placement_at(placements[i], _START_XY, float(rng.uniform(-np.pi, np.pi)), com)
    T_g = placement_at(placements[j], _GOAL_XY, float(rng.uniform(-np.pi, np.pi)), com)
    scene = folder / f"flip_{i}_{j}.toml"
    scene.write_text(_scene(mesh_path, T_s, T_g))
    out = folder / f"flip_{i}_{j}.json"
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["reorient", str(scene), "--object", "part", "--json", str(out)])
    row: dict[str, Any] = {"seconds": round(time.perf_counter() - t0, 2), "valid": None,
                           "regrasps": None, "physics": None, "topples": None}  # fmt: skip
    lines = [line for line in err.getvalue().splitlines() if line.startswith("error")]
    if code == 0:
        data = json.loads(out.read_text())
        row.update(status="solved", valid=True, regrasps=data["actions"][0]["regrasps"])
        row["detail"] = ""
        row.update(_physics(out))
    elif lines and "(mid-level)" in lines[0] and "reorient (" in lines[0]:
        row.update(status="infeasible", detail=lines[0])
    else:
        row.update(status="error", detail=lines[0] if lines else f"exit {code}")
        if out.exists() and "valid" in row["detail"]:
            row["valid"] = False
    return row


def _physics(plan_path: Path) -> dict:
    """``physics`` and ``topples`` of a solved query: the plan executed in MuJoCo."""
    plan, folder = load_plan_file(plan_path)
    report = simulate_plan(plan, base_dir=folder)
    topples = sum(
        t.rest is not None and t.rest.exceeds(RELEASE_MAX_MM, RELEASE_MAX_DEG)
        for a in report.actions
        for t in a.transfers
    )
    return {"physics": "ok" if report.ok else "fails", "topples": int(topples)}


def run(args: argparse.Namespace) -> int:
    rows: list[dict] = []
    gripper = get_gripper("panda")
    with tempfile.TemporaryDirectory(prefix="bench-flips-") as tmp:
        for name in args.meshes:
            folder = Path(tmp) / name
            folder.mkdir()
            mesh_path = folder / f"{name}.stl"
            make_mesh(name, args.size, seed=args.seed).export(mesh_path)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                obj = load_object(mesh_path)
            grasps = plan_grasps(obj, gripper)
            placements = plan_placements(obj, grasps, gripper)
            sets = [np.asarray(p.grasp_ids, dtype=np.int64) for p in placements]
            rng = np.random.default_rng(args.seed)
            # candidate pairs: every ordered pair of a few placements, or a seeded sample of
            # _MAX_CANDIDATES of them; flips (no shared accessible grasp) first
            n = len(sets)
            holds = [bool(p.holds) for p in placements]  # a goal must hold
            if n * (n - 1) <= _MAX_CANDIDATES:
                pairs = [(i, j) for i in range(n) for j in range(n) if i != j and holds[j]]
            else:
                drawn = rng.integers(n, size=(2 * _MAX_CANDIDATES, 2))
                pairs = list(
                    dict.fromkeys((int(i), int(j)) for i, j in drawn if i != j and holds[j])
                )
                pairs = pairs[:_MAX_CANDIDATES]
            is_flip = [not np.intersect1d(sets[i], sets[j]).size for i, j in pairs]
            flips = [p for p, f in zip(pairs, is_flip, strict=True) if f]
            rest = [p for p, f in zip(pairs, is_flip, strict=True) if not f]
            order = [flips[k] for k in rng.permutation(len(flips))]
            order += [rest[k] for k in rng.permutation(len(rest))]
            _progress(
                f"[flips] {name}: {len(grasps)} grasps, {len(placements)} placements, "
                f"{len(flips)} flip pairs of {len(pairs)} candidates"
            )
            for i, j in order[: args.pairs]:
                row = {"mesh": name, "start": i, "goal": j, "flip": (i, j) in set(flips),
                       "connected": placement_connected(sets, i, j)}  # fmt: skip
                row.update(_query(folder, mesh_path, obj, placements, i, j, rng))
                rows.append(row)
                _progress(
                    f"[flips] {name} {i}->{j}: {row['status']} ({row['seconds']:.1f} s) "
                    f"{row['detail'][:100]}"
                )
    head = (
        f"{'mesh':<14} {'pair':>7} {'flip':>4} {'conn':>4} {'status':<10} {'regr':>4} "
        f"{'physics':>7} {'topple':>6}  detail"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        regr = "-" if r["regrasps"] is None else r["regrasps"]
        print(
            f"{r['mesh']:<14} {r['start']:>3}->{r['goal']:<3} {'yes' if r['flip'] else 'no':>4} "
            f"{'yes' if r['connected'] else 'no':>4} {r['status']:<10} {regr:>4} "
            f"{r['physics'] or '-':>7} {'-' if r['topples'] is None else r['topples']:>6}  "
            f"{r['detail'][:80]}"
        )
    connected = [r for r in rows if r["connected"]]
    solved = [r for r in connected if r["status"] == "solved"]
    share = 100.0 * len(solved) / len(connected) if connected else float("nan")
    print(
        f"{len(rows)} queries ({sum(r['flip'] for r in rows)} flips), {len(connected)} connected "
        f"at the placement level: {len(solved)} solved ({share:.0f} %), "
        f"{sum(bool(r['valid']) for r in solved)} of them valid; in physics "
        f"{sum(r['physics'] == 'ok' for r in solved)} pass, "
        f"{sum(r['topples'] or 0 for r in solved)} releases toppled"
    )
    write_rows(args.json, rows)
    return 0
