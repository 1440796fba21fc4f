"""The action of ``tamp placements`` (:mod:`tamp.tools.commands.placements`): an object's
grasps and stable placements against the table and the ``--obstacle`` meshes, listed, written
and drawn; the words for a placement's support face."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence

import numpy as np

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.errors import InputError
from lowlevel.transform import make_transform, matrix_to_rpy, transform_points
from midlevel.cache import cached_plan_grasps, cached_plan_placements
from midlevel.grasps import GraspParams
from midlevel.gripper import get_gripper
from midlevel.objects import MeshScaleError, ObjectModel, load_object
from midlevel.placements import Placement, stable_placements
from midlevel.plotting import plot_placements
from tamp.tools.commands.common import (
    CLI_SCALE_HINT,
    OBSTACLE_SCALE_HINT,
    check_output_file,
    no_grasp_error,
)
from tamp.tools.commands.placements import parse_obstacle
from tamp.tools.outputs import grasps_json, placement_json

__all__ = ["run", "obstacle_intersections", "support_face_words"]

#: A support face whose outward normal is within this angle (degrees) of an object axis is
#: named by that axis.
_AXIS_DEG = 1.0


def support_face_words(normal: np.ndarray | Sequence[float] | None) -> str:
    """The face a placement rests on, in words, from its outward normal ``(3,)`` in the object
    frame: ``"its -z face"`` along an axis, else ``"a slanted face (normal 0.71, 0.00, -0.71)"``."""
    if normal is None:
        return "an unknown face"
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    axis = int(np.argmax(np.abs(n)))
    if abs(n[axis]) >= math.cos(math.radians(_AXIS_DEG)):
        return f"its {'+' if n[axis] > 0 else '-'}{'xyz'[axis]} face"
    return "a slanted face (normal " + ", ".join(f"{v:.2f}" for v in n) + ")"


def _rpy_text(T: np.ndarray) -> str:
    """``"[3.1416, 0, 0]"``: a placement's rotation as a scene's rpy (radians)."""
    rpy = [0.0 if abs(v) < 5e-5 else v for v in matrix_to_rpy(np.asarray(T)[:3, :3])]
    return "[" + ", ".join(f"{v:.4f}".rstrip("0").rstrip(".") for v in rpy) + "]"


def _build_obstacles(specs: list[str]):
    """A collision scene of the obstacles and their world meshes (for drawing)."""
    parsed = [parse_obstacle(s) for s in specs]  # check every spec before loading any mesh
    if not parsed:
        return None, [], []
    scene = CollisionScene()
    drawn, described = [], []
    for mesh_spec, xyz in parsed:
        try:
            model = load_object(mesh_spec)
        except MeshScaleError as exc:
            raise exc.with_hint(OBSTACLE_SCALE_HINT) from None
        name, k = model.name, 2
        while name in scene:
            name, k = f"{model.name}_{k}", k + 1
        T = make_transform(None, xyz)
        scene.add_mesh(name, model.vertices, model.faces, T)
        drawn.append((transform_points(T, model.vertices), model.faces))
        described.append({"name": name, "mesh": mesh_spec, "position": list(xyz)})
    return scene, drawn, described


def obstacle_intersections(
    obj: ObjectModel, placements: Sequence[Placement], obstacles: CollisionScene
) -> dict[str, list[int]]:
    """Obstacle name -> indices of the ``placements`` (poses of ``obj``) in which the object
    intersects that obstacle of the collision scene ``obstacles`` (lifted by 0.1 mm, so that
    both standing on the table is no contact)."""
    geometry = mesh_geometry(obj.vertices, obj.faces)
    hits: dict[str, list[int]] = {}
    for i, p in enumerate(placements):
        T = np.array(p.T_world_object, dtype=np.float64)
        T[2, 3] += 1e-4
        for name in obstacles.colliding(geometry, T):
            hits.setdefault(name, []).append(i)
    return hits


def _check_intersections(
    obj: ObjectModel,
    stable: Sequence[Placement],
    scene: CollisionScene,
    specs: Sequence[str],
) -> dict[str, list[int]]:
    """Error when an obstacle intersects the object in every placement; otherwise one warning
    line per obstacle that intersects it in some. ``specs`` are the ``--obstacle`` values, in
    the order of the scene's bodies. Returns :func:`obstacle_intersections`."""
    hits = obstacle_intersections(obj, stable, scene)
    spec = dict(zip(scene.names, specs, strict=True))
    for name, ids in hits.items():
        if len(ids) == len(stable):
            raise InputError(
                f"--obstacle {spec[name]}: the obstacle intersects the object {obj.name} in "
                f"every one of its {len(stable)} placements (the object's centre of mass is "
                "above the origin); move the obstacle away"
            )
    for name, ids in hits.items():
        print(
            f"warning: --obstacle {spec[name]}: the obstacle intersects the object {obj.name} "
            f"in placements {', '.join(f'#{i}' for i in ids)} (of {len(stable)})",
            file=sys.stderr,
        )
    return hits


def run(args: argparse.Namespace) -> int:
    if not math.isfinite(args.mu) or args.mu < 0:
        raise InputError(f"--mu must be a finite number >= 0, got {args.mu}")
    json_path = check_output_file("--json", args.json)
    png_path = check_output_file("--png", args.png)
    scene, drawn, described = _build_obstacles(list(args.obstacle))
    try:
        obj = load_object(args.object, scale=args.scale)
    except MeshScaleError as exc:
        raise exc.with_hint(CLI_SCALE_HINT) from None
    gripper = get_gripper(args.gripper)
    use_cache = not args.no_cache
    # before the (slow) grasps: the same poses as plan_placements's, in the same order
    hits = (
        _check_intersections(obj, stable_placements(obj), scene, list(args.obstacle))
        if scene is not None
        else {}
    )

    t0 = time.perf_counter()
    grasps, grasps_hit = cached_plan_grasps(
        obj, gripper, GraspParams(mu=args.mu, seed=args.seed), args.cache_dir, use_cache
    )
    t1 = time.perf_counter()
    if len(grasps) == 0:
        raise no_grasp_error(obj, gripper, args.mu)
    placements, placements_hit = cached_plan_placements(
        obj, grasps, gripper, scene, None, args.cache_dir, use_cache
    )
    t2 = time.perf_counter()

    def status(hit: bool) -> str:
        return "cache off" if not use_cache else ("cache hit" if hit else "cache miss")

    print(f"object {obj.name}, gripper {gripper.name}, mu {args.mu:g}")
    print(f"grasps: {len(grasps)} ({t1 - t0:.3f} s, {status(grasps_hit)})")
    print(
        f"placements: {len(placements)} ({t2 - t1:.3f} s, {status(placements_hit)})"
        + (f", obstacles: {', '.join(scene.names)}" if scene is not None else "")
    )
    faces = [support_face_words(p.facet_normal) for p in placements]
    for i, p in enumerate(placements):
        blocked = [name for name, ids in hits.items() if i in ids]
        print(
            f"  #{i:<2d} on {faces[i]}, rpy = {_rpy_text(p.T_world_object)}; "
            f"{'holds' if p.holds else 'does not hold'}: {p.why}"
            + (f"; intersects {', '.join(blocked)}" if blocked else "")
        )
        print(
            f"      margin {1000 * p.margin:.2f} mm ({100 * p.relative_margin:.0f} % of the "
            f"support's inradius), fragility {p.fragility:.2f}, drop probability "
            f"{p.drop_probability:.3f}, grasps {len(p.grasp_ids)}"
        )
    if placements:
        print(
            "a scene goal names a placement by its index: goal = { placement = K, xy = [x, y], "
            'yaw = 0 } (with on = "NAME" it rests on that obstacle)'
        )
    if json_path is not None:
        doc = {
            "object": obj.name,
            "gripper": gripper.name,
            "mu": float(args.mu),
            "seed": int(args.seed),
            "scale": float(args.scale),
            "obstacles": described,
            "grasps": grasps_json(grasps),
            "placements": [
                {
                    "index": i,
                    "support_face": faces[i],
                    "rpy": [float(v) for v in matrix_to_rpy(p.T_world_object[:3, :3])],
                    **placement_json(p),
                }
                for i, p in enumerate(placements)
            ],
        }
        out = json_path
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc))
        print(f"wrote {out}")
    if png_path is not None:
        print(f"wrote {plot_placements(obj, placements, grasps, png_path, obstacles=drawn)}")
    return 0
