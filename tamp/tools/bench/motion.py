"""Free-motion planning of the low-level tier: times, path lengths, collision checks/s.

Free-motion segments (the joint-space motions between key poses that OMPL plans, see
:mod:`tamp.core.motion`) come from two sources:

* ``plan``: every free segment of the regrasp plans of the shipped scenes
  (``examples/scenes/*.toml``, each object with a goal), planned with
  :func:`tamp.core.motion.plan_action_motion`;
* ``random``: pairs of random collision-free configurations in a cluttered scene (the table
  and four boxes; a 3 cm cube rests among them), half of them holding a 3 cm cube between the
  fingers, planned with :func:`tamp.core.motion.plan_keypose_motion` as ``release -> pregrasp``
  (resting cube) or ``lift -> lower`` (held cube) segments.

Per source: the median and 95th percentile of the planning time per segment, the path length
in joint space before and after simplification, and how many segments needed the sampling
planner. The collision checker (robot + held cube vs the cluttered scene, and the robot vs
each shipped scene) is timed with single :meth:`~lowlevel.robot_collision.
RobotCollisionChecker.is_valid` calls (OMPL's state-validity callback), with
:meth:`~lowlevel.robot_collision.RobotCollisionChecker.is_valid_batch` on all configurations
at once, and as the planner's motion validator uses it (``edges``: the states of straight
pieces, ``EDGE_STATES`` per call, stopping at the first collision).

Targets: median planning time below 50 ms per free segment of the paper's tasks, at least
20,000 collision checks per second.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.errors import InputError, LowLevelError
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.robots import load_robot
from lowlevel.trajectory import SegmentKind, densify
from lowlevel.transform import make_transform
from midlevel.keyposes import KeyPose, KeyPoseKind
from midlevel.regrasp_search import RegraspFailure
from tamp.core.motion import MotionSettings, plan_action_motion, plan_keypose_motion
from tamp.core.scene import load_scene
from tamp.core.world import World, build_world

if TYPE_CHECKING:  # pragma: no cover
    from lowlevel.robot import Robot

__all__ = [
    "run",
    "cluttered_scene",
    "plan_segments",
    "random_segments",
    "bench_checks",
    "summarize",
    "shipped_scenes",
]

TARGET_MEDIAN_S = 0.05
TARGET_CHECKS_PER_S = 20_000.0
CUBE_SIZE = 0.03  # m, the resting / held cube of the random queries
OPEN = 0.08  # m, the Panda's jaws fully open
EDGE_STATES = 24  # states per batched call in the "edges" collision figure


def shipped_scenes() -> list[Path]:
    """The example scene files next to the package (empty when not shipped)."""
    folder = Path(__file__).resolve().parents[3] / "examples" / "scenes"
    return sorted(folder.glob("*.toml")) if folder.is_dir() else []


def cluttered_scene() -> CollisionScene:
    """The table half-space and four boxes around the robot's front workspace."""
    scene = CollisionScene()
    scene.add_halfspace("table")
    boxes = {
        "box_front": ([0.10, 0.30, 0.25], [0.60, 0.05, 0.125]),
        "box_left": ([0.20, 0.10, 0.40], [0.35, 0.45, 0.20]),
        "box_right": ([0.15, 0.15, 0.15], [0.40, -0.40, 0.075]),
        "shelf": ([0.30, 0.60, 0.02], [0.55, 0.0, 0.70]),
    }
    for name, (size, xyz) in boxes.items():
        m = trimesh.creation.box(size)
        scene.add_mesh(name, m.vertices, m.faces, make_transform(None, xyz))
    return scene


def _segment_rows(traj, source: str, label: str, held_flags) -> list[dict]:
    """Rows of the free segments of an :class:`~lowlevel.trajectory.ActionTrajectory`."""
    rows = []
    Q = np.asarray(traj.q)
    for s in traj.segments:
        if s.kind != SegmentKind.FREE:
            continue
        rows.append(
            {
                "kind": "segment",
                "source": source,
                "label": f"{label} {s.from_keypose}->{s.to_keypose}",
                "held": bool(held_flags[s.start] and held_flags[s.end]),
                "method": s.method,
                "planning_time_s": s.planning_time_s,
                "length_before_simplify": s.length_before_simplify,
                "length_after_simplify": s.length_after_simplify,
                "straight_length": float(np.linalg.norm(Q[s.end] - Q[s.start])),
                "n_validity_checks": s.n_validity_checks,
            }
        )
    return rows


def plan_segments(
    scene_files: Sequence[str | os.PathLike], settings: MotionSettings
) -> tuple[list[dict], list[World]]:
    """Free-segment rows of the regrasp plans of ``scene_files``, and the worlds built."""
    rows: list[dict] = []
    worlds: list[World] = []
    for path in scene_files:
        scene = load_scene(path)
        world = build_world(scene)
        worlds.append(world)
        for name, spec in scene.objects.items():
            if spec.T_world_goal is None:
                continue
            solver = world.solver(name)
            plan = solver.reorient(spec.T_world_start, spec.T_world_goal, tuple(spec.backward))
            label = f"{Path(path).stem}/{name}"
            if isinstance(plan, RegraspFailure):
                rows.append(
                    {"kind": "error", "source": "plan", "label": label, "error": plan.reason}
                )
                continue
            traj = plan_action_motion(world, name, plan, settings=settings)
            rows += _segment_rows(traj, "plan", label, traj.holding)
    return rows, worlds


def _cube():
    return trimesh.creation.box([CUBE_SIZE] * 3)


def random_segments(robot: Robot, n: int, seed: int, settings: MotionSettings) -> list[dict]:
    """``n`` free segments between random collision-free configurations (seeded)."""
    scene = cluttered_scene()
    cube = _cube()
    geometry = mesh_geometry(cube.vertices, cube.faces)
    T_rest = make_transform(None, [0.45, -0.15, CUBE_SIZE / 2])  # the resting cube
    grasp = np.eye(4)[None]  # held: the cube centred between the pads
    held_body = AttachedBody("object", geometry, np.eye(4))
    with_cube = scene.copy()
    with_cube.add("object", geometry, T_rest)
    free_checker = RobotCollisionChecker(robot, with_cube)
    held_checker = RobotCollisionChecker(robot, scene)
    rng = np.random.default_rng(seed)
    pools = {}
    for held in (False, True):
        Q = rng.uniform(robot.q_lower, robot.q_upper, size=(max(8 * n, 64), robot.n_arm))
        if held:
            ok = held_checker.is_valid_batch(Q, CUBE_SIZE, held_body)
        else:
            ok = free_checker.is_valid_batch(Q, OPEN)
        pools[held] = Q[ok]
    rows = []
    for i in range(n):
        held = bool(i % 2)
        pool = pools[held]
        a, b = rng.choice(len(pool), size=2, replace=False)
        if held:
            kinds, width, T_obj = (KeyPoseKind.LIFT, KeyPoseKind.LOWER), CUBE_SIZE, np.eye(4)
        else:
            kinds, width, T_obj = (KeyPoseKind.RELEASE, KeyPoseKind.PREGRASP), OPEN, T_rest
        keys = [
            KeyPose(kinds[0], pool[a], width, T_obj, robot.fk(pool[a]), held),
            KeyPose(kinds[1], pool[b], width, T_obj, robot.fk(pool[b]), held),
        ]
        label = f"random {i}"
        try:
            traj = plan_keypose_motion(
                robot, scene, cube.vertices, cube.faces, keys, grasp, settings, label=label
            )
        except LowLevelError as exc:
            rows.append({"kind": "error", "source": "random", "label": label, "error": str(exc)})
            continue
        rows += _segment_rows(traj, "random", label, [held] * len(traj))
    return rows


def _rate(fn, n: int) -> float:
    t0 = time.perf_counter()
    fn()
    return n / (time.perf_counter() - t0)


def bench_checks(
    robot: Robot, scene: CollisionScene, name: str, n: int, seed: int, held: bool
) -> list[dict]:
    """Checks/s of single ``is_valid`` and of ``is_valid_batch`` at random configurations."""
    checker = RobotCollisionChecker(robot, scene)
    body = None
    width = OPEN
    if held:
        cube = _cube()
        body = AttachedBody("object", mesh_geometry(cube.vertices, cube.faces), np.eye(4))
        width = CUBE_SIZE
    rng = np.random.default_rng(seed)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(n, robot.n_arm))
    checker.is_valid_batch(Q[:50], width, body)  # warm-up
    m = min(n, 1000)
    single = _rate(lambda: [checker.is_valid(q, width, body) for q in Q[:m]], m)
    batch = _rate(lambda: checker.is_valid_batch(Q, width, body), n)
    valid = float(np.mean(checker.is_valid_batch(Q, width, body)))
    # what the planner's edge checks do: the states of straight pieces between random
    # configurations every 0.02 rad, EDGE_STATES at a time, with stop_at_first
    E = _edge_states(Q, n)
    edges = _rate(
        lambda: [
            checker.is_valid_batch(E[i : i + EDGE_STATES], width, body, stop_at_first=True)
            for i in range(0, len(E), EDGE_STATES)
        ],
        len(E),
    )
    return [
        {
            "kind": "checks",
            "scene": name,
            "held": held,
            "mode": mode,
            "checks_per_s": rate,
            "n_checks": count,
            "valid_fraction": valid,
        }
        for mode, rate, count in (
            ("single", single, m),
            ("batch", batch, n),
            ("edges", edges, len(E)),
        )
    ]


def _edge_states(Q: np.ndarray, n: int) -> np.ndarray:
    """About ``n`` states on straight pieces from each row of ``Q`` towards the next, 0.02 rad
    apart, each piece's states in a row (at most 4 * EDGE_STATES per piece)."""
    out, total = [], 0
    for a, b in zip(Q[:-1], Q[1:], strict=True):
        reach = min(1.0, 0.08 * EDGE_STATES / max(float(np.linalg.norm(b - a)), 1e-9))
        piece = densify(np.stack([a, a + (b - a) * reach]), 0.02)[1:]
        out.append(piece)
        total += len(piece)
        if total >= n:
            break
    return np.concatenate(out)[:n]


def summarize(rows: list[dict]) -> list[dict]:
    """Per source (and all together): median / p95 planning time and mean path lengths."""
    out = []
    segs = [r for r in rows if r["kind"] == "segment"]
    for source in [*sorted({r["source"] for r in segs}), "all"]:
        group = [r for r in segs if source in ("all", r["source"])]
        if not group:
            continue
        t = np.array([r["planning_time_s"] for r in group])
        before = np.array([r["length_before_simplify"] for r in group])
        after = np.array([r["length_after_simplify"] for r in group])
        sampled = [r for r in group if r["method"] != "straight"]
        checks = sum(r["n_validity_checks"] for r in sampled)
        t_sampled = sum(r["planning_time_s"] for r in sampled)
        errors = [r for r in rows if r["kind"] == "error" and source in ("all", r["source"])]
        out.append(
            {
                "kind": "summary",
                "source": source,
                "segments": len(group),
                "failures": len(errors),
                "sampled": len(sampled),
                "median_s": float(np.median(t)),
                "p95_s": float(np.percentile(t, 95)),
                "max_s": float(t.max()),
                "mean_length_before": float(before.mean()),
                "mean_length_after": float(after.mean()),
                "planner_checks_per_s": checks / t_sampled if t_sampled > 0 else None,
            }
        )
    return out


def _print(summary: list[dict], checks: list[dict]) -> None:
    head = (
        f"{'source':<8} {'segs':>5} {'fail':>5} {'sampled':>7} {'median_s':>9} {'p95_s':>8} "
        f"{'max_s':>7} {'len_before':>10} {'len_after':>9} {'planner chk/s':>13}"
    )
    print(head)
    print("-" * len(head))
    for r in summary:
        rate = r["planner_checks_per_s"]
        print(
            f"{r['source']:<8} {r['segments']:>5d} {r['failures']:>5d} {r['sampled']:>7d} "
            f"{r['median_s']:>9.4f} {r['p95_s']:>8.4f} {r['max_s']:>7.3f} "
            f"{r['mean_length_before']:>10.3f} {r['mean_length_after']:>9.3f} "
            f"{'-' if rate is None else f'{rate:.0f}':>13}"
        )
    print()
    head = f"{'collision scene':<22} {'held':>5} {'mode':>7} {'checks/s':>10} {'valid':>6}"
    print(head)
    print("-" * len(head))
    for r in checks:
        print(
            f"{r['scene']:<22} {r['held']!s:>5} {r['mode']:>7} {r['checks_per_s']:>10.0f} "
            f"{r['valid_fraction']:>6.2f}"
        )


def run(args: argparse.Namespace) -> int:
    if args.queries < 0 or args.checks < 1:
        raise InputError("--queries must be >= 0 and --checks positive")
    if not args.time_limit > 0:
        raise InputError(f"--time-limit must be positive, got {args.time_limit}")
    files = shipped_scenes() if args.scene is None else [Path(p) for p in args.scene]
    settings = MotionSettings(time_limit=args.time_limit, seed=args.seed)
    rows, worlds = plan_segments(files, settings)
    robot = worlds[0].robot if worlds else load_robot("panda")
    rows += random_segments(robot, args.queries, args.seed, settings)
    checks = bench_checks(robot, cluttered_scene(), "cluttered", args.checks, args.seed, True)
    for path, world in zip(files, worlds, strict=True):
        checks += bench_checks(
            world.robot, world.collision, Path(path).stem, args.checks, args.seed, False
        )
    summary = summarize(rows)
    for r in rows:
        if r["kind"] == "error":
            print(f"{r['label']}: {r['error']}")
    _print(summary, checks)
    plan_rows = [r for r in summary if r["source"] == "plan"]
    if plan_rows:
        med = plan_rows[0]["median_s"]
        verdict = "meets" if med < TARGET_MEDIAN_S else "misses"
        print(
            f"\nplan segments: median {med * 1000:.1f} ms {verdict} the "
            f"{TARGET_MEDIAN_S * 1000:g} ms target"
        )
    for mode in ("single", "batch", "edges"):
        worst = min(r["checks_per_s"] for r in checks if r["mode"] == mode)
        verdict = "meets" if worst >= TARGET_CHECKS_PER_S else "misses"
        print(
            f"{mode} checks: slowest {worst:.0f}/s {verdict} the {TARGET_CHECKS_PER_S:.0f}/s target"
        )
    if args.json:
        out = Path(args.json).expanduser()
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(rows + summary + checks, indent=1))
        print(f"wrote {out}")
    return 0 if all(r["kind"] != "error" for r in rows) else 1
