"""Batched IK solves/s and success, and robot collision checks/s (fcl, and coal for reference).

IK targets are the TCP poses of uniformly random configurations within the joint limits
(seeded), so every target is reachable; the reference configuration is the robot's home.
Collision checks: the robot with a held 6 cm box at the TCP against a scene with a table
half-space (z <= 0) and three obstacle meshes, at random configurations within the limits.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import trimesh

from lowlevel.collision import CollisionScene, box_geometry
from lowlevel.errors import InputError
from lowlevel.ik import IKParams, solve_ik
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.robots import load_robot
from lowlevel.transform import make_transform, pose_error
from tamp.tools.bench import progress
from tamp.tools.bench.regrasp import PAPER_OBJECTS, bench_object, make_task, print_table

if TYPE_CHECKING:  # pragma: no cover
    from lowlevel.robot import Robot

__all__ = ["run", "bench_ik", "bench_collision", "bench_scene"]


def bench_ik(robot: Robot, n: int, seed: int) -> dict:
    """Solve IK for ``n`` reachable targets; returns solves_per_s, success_rate, errors."""
    rng = np.random.default_rng(seed)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(n, robot.n_arm))
    T = robot.fk_batch(Q)
    params = IKParams(seed=seed)
    solve_ik(robot, T[: min(n, 200)], params=params)  # warm-up
    t0 = time.perf_counter()
    res = solve_ik(robot, T, params=params)
    dt = time.perf_counter() - t0
    pe, re = pose_error(T, robot.fk_batch(res.q))
    ok = res.success
    m = min(n, 1000)
    ex = IKParams(seed=seed, exhaustive=True)
    t1 = time.perf_counter()
    res_ex = solve_ik(robot, T[:m], params=ex)
    dt_ex = time.perf_counter() - t1
    # one target per call (the first ``m`` targets), success verified by forward kinematics
    t2 = time.perf_counter()
    single = np.array([solve_ik(robot, T[i], params=params).q[0] for i in range(m)])
    dt_single = time.perf_counter() - t2
    pe1, re1 = pose_error(T[:m], robot.fk_batch(single))
    ok1 = (pe1 < params.pos_tol) & (re1 < params.rot_tol)
    return {
        "n_targets": n,
        "solves_per_s": round(n / dt, 1),
        "success_rate": round(float(np.mean(ok)), 5),
        "ik_seconds": round(dt, 4),
        "max_pos_err_m": float(pe[ok].max()) if ok.any() else None,
        "max_rot_err_rad": float(re[ok].max()) if ok.any() else None,
        "within_limits": bool(np.all(robot.within_limits(res.q))),
        "exhaustive_solves_per_s": round(m / dt_ex, 1),
        "exhaustive_success_rate": round(res_ex.success_rate, 5),
        "single_target_solves_per_s": round(m / dt_single, 1),
        "single_target_success_rate": round(float(np.mean(ok1)), 5),
    }


def bench_scene() -> tuple[CollisionScene, dict[str, tuple[trimesh.Trimesh, list[float]]]]:
    """The benchmark scene: table half-space and three obstacle meshes (with their meshes)."""
    scene = CollisionScene()
    scene.add_halfspace("table")
    meshes = {
        "box_obstacle": (trimesh.creation.box([0.1, 0.3, 0.3]), [0.55, 0.35, 0.15]),
        "sphere_obstacle": (
            trimesh.creation.icosphere(subdivisions=2, radius=0.1),
            [0.5, -0.35, 0.3],
        ),
        "cylinder_obstacle": (
            trimesh.creation.cylinder(radius=0.06, height=0.5),
            [-0.3, 0.45, 0.25],
        ),
    }
    for name, (mesh, xyz) in meshes.items():
        scene.add_mesh(name, mesh.vertices, mesh.faces, make_transform(None, xyz))
    return scene, meshes


def bench_collision(robot: Robot, n: int, seed: int, coal: bool = True) -> dict:
    """Time ``is_valid_batch`` (fcl) and, optionally, pinocchio/coal computeCollisions."""
    scene, meshes = bench_scene()
    checker = RobotCollisionChecker(robot, scene)
    held = AttachedBody(
        "held_box", box_geometry([0.06, 0.06, 0.06]), make_transform(None, [0, 0, 0.03])
    )
    width = 0.06 if robot.width_limits[1] >= 0.06 else robot.width_limits[1]
    rng = np.random.default_rng(seed + 1)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(n, robot.n_arm))
    checker.is_valid_batch(Q[:100], width, held)  # warm-up
    t0 = time.perf_counter()
    ok = checker.is_valid_batch(Q, width, held)
    dt = time.perf_counter() - t0
    m = min(n, 500)
    t1 = time.perf_counter()
    for q in Q[:m]:
        checker.is_valid(q, width, held)
    dt_single = time.perf_counter() - t1
    out: dict[str, float | None] = {
        "checks_per_s": round(n / dt, 1),
        "single_checks_per_s": round(m / dt_single, 1),
        "valid_fraction": round(float(np.mean(ok)), 4),
        "n_checks": n,
    }
    if coal:
        try:
            c_rate, c_ok = _coal_checks(robot, checker, meshes, held, width, Q)
            out["coal_checks_per_s"] = round(c_rate, 1)
            out["coal_agreement"] = round(float(np.mean(c_ok == ok)), 4)
        except ImportError:  # pragma: no cover - coal ships with pin
            out["coal_checks_per_s"] = None
    return out


def _coal_checks(robot, checker, meshes, held, width, Q):
    """Reference: the same pairs in a pinocchio GeometryModel, checked by computeCollisions."""
    # optional: coal only for this reference figure (--no-coal skips it; missing: None)
    import coal

    model = robot.model
    gm = pin.GeometryModel()

    def bvh(vertices, faces):
        m = coal.BVHModelOBBRSS()
        m.beginModel(len(faces), len(vertices))
        m.addVertices(np.asarray(vertices, dtype=np.float64))
        m.addTriangles(np.asarray(faces, dtype=np.int64))
        m.endModel()
        return m

    def se3(T):
        return pin.SE3(np.array(T[:3, :3]), np.array(T[:3, 3]))

    ids = []
    for k, g in enumerate(robot.collision_geoms):
        if g.kind == "mesh":
            shape = bvh(g.vertices, g.faces)
        elif g.kind == "box":
            shape = coal.Box(*(2 * np.asarray(g.params)))
        elif g.kind == "sphere":
            shape = coal.Sphere(g.params[0])
        elif g.kind == "cylinder":
            shape = coal.Cylinder(g.params[0], 2 * g.params[1])
        else:
            shape = coal.Capsule(g.params[0], 2 * g.params[1])
        ids.append(
            gm.addGeometryObject(
                pin.GeometryObject(f"g{k}", g.joint_id, se3(g.M_joint_geom), shape)
            )
        )
    base = robot.T_world_base
    T_inv = np.linalg.inv(base)
    scene_ids = {}
    # the world half-space z <= 0 expressed in the base (model root) frame
    n_w = np.array([0.0, 0.0, 1.0])
    hs = coal.Halfspace(base[:3, :3].T @ n_w, float(-n_w @ base[:3, 3]))
    scene_ids["table"] = gm.addGeometryObject(
        pin.GeometryObject("table", 0, pin.SE3.Identity(), hs)
    )
    for name, (mesh, xyz) in meshes.items():
        T = np.eye(4)
        T[:3, 3] = xyz
        scene_ids[name] = gm.addGeometryObject(
            pin.GeometryObject(name, 0, se3(T_inv @ T), bvh(mesh.vertices, mesh.faces))
        )
    frame = model.frames[robot._tcp_frame_id]
    T_joint_obj = np.array(frame.placement.homogeneous) @ held.T_tcp_object
    held_id = gm.addGeometryObject(
        pin.GeometryObject("held", frame.parentJoint, se3(T_joint_obj), coal.Box(0.06, 0.06, 0.06))
    )
    links = [g.link for g in robot.collision_geoms]
    static = set(robot.static_links)
    for k in range(len(ids)):
        if links[k] not in static:
            for sid in scene_ids.values():
                gm.addCollisionPair(pin.CollisionPair(ids[k], sid))
        if links[k] not in robot.touch_links:
            gm.addCollisionPair(pin.CollisionPair(ids[k], held_id))
    for a, b in zip(checker._self_a.tolist(), checker._self_b.tolist(), strict=True):
        gm.addCollisionPair(pin.CollisionPair(ids[a], ids[b]))
    for sid in scene_ids.values():
        gm.addCollisionPair(pin.CollisionPair(held_id, sid))
    data = model.createData()
    gd = pin.GeometryData(gm)
    full = np.array([robot.full_configuration(q, width) for q in Q])
    t0 = time.perf_counter()
    ok = np.array([not pin.computeCollisions(model, data, gm, gd, qf, True) for qf in full])
    dt = time.perf_counter() - t0
    return len(Q) / dt, ok


def run(args: argparse.Namespace) -> int:
    if args.n < 1 or args.checks < 1:
        raise InputError("--n and --checks must be positive")
    robot = load_robot(args.robot)
    out = {"robot": robot.name, "seed": args.seed}
    progress(
        f"[ik] {robot.name}: IK for {args.n} targets (batched, then exhaustive, then one "
        "target per call) ..."
    )
    out.update(bench_ik(robot, args.n, args.seed))
    progress(
        f"[ik] {out['solves_per_s']:.0f} solves/s batched, "
        f"{out['single_target_solves_per_s']:.0f}/s one target per call; {args.checks} "
        "collision checks "
        f"(batched, then one by one{'' if args.no_coal else ', then coal'}) ..."
    )
    out.update(bench_collision(robot, args.checks, args.seed, coal=not args.no_coal))
    progress(
        f"[ik] {out['checks_per_s']:.0f} checks/s batched, "
        f"{out['single_checks_per_s']:.0f} checks/s one by one"
    )
    for key, value in out.items():
        print(f"{key}: {value}")
    if not args.no_objects and args.robot == "panda":
        print("\nregrasp solver per object (the paper's Table I columns), seconds:")
        rows = []
        for k, name in enumerate(PAPER_OBJECTS, 1):
            progress(f"[ik] regrasp solver: {name} ({k}/{len(PAPER_OBJECTS)}) ...")
            t0 = time.perf_counter()
            rows.extend(bench_object(make_task(name, robot, 300, None, False)))
            progress(f"[ik] regrasp solver: {name} done ({time.perf_counter() - t0:.1f} s)")
        print_table(rows)
        out["objects"] = rows
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0
