"""Cache keys: :func:`make_key` and the digests of grippers, grasp sets, robots and collision
scenes that go into keys.

A key is ``sha256(kind, schema version, algorithm version of the kind, parts)``, the parts
being every input of the result (an object's mesh digest, a gripper's name and geometry
digest, every field of the parameter dataclass, ...). The algorithm version (the kind's entry
of :data:`midlevel.cache.versions.ALGORITHM_VERSIONS`) is added by :func:`make_key` itself, so a
result computed by older code is never served.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import CollisionScene, geometry_support, halfspace_parameters
from midlevel.cache import versions

if TYPE_CHECKING:
    from lowlevel.robot import Robot
    from midlevel.grasps import GraspParams, GraspSet
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel
    from midlevel.placements import PlacementParams
    from midlevel.regrasp import RegraspSolver

__all__ = [
    "make_key",
    "gripper_digest",
    "grasps_digest",
    "robot_digest",
    "obstacles_digest",
    "grasps_key",
    "placements_key",
    "regrasp_solver_key",
]

_PLAIN = (str, int, bool, type(None))


def _jsonable(value):
    kind = type(value)
    if kind in _PLAIN:
        return value
    if kind is float:
        return value if math.isfinite(value) else repr(value)
    if kind is list or kind is tuple:
        kinds = set(map(type, value))
        if kinds <= {str, int, bool, float, type(None)} and (
            float not in kinds or all(math.isfinite(v) for v in value if type(v) is float)
        ):
            return list(value)  # plain scalars: as the general case below gives them
        return [_jsonable(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return {"dtype": str(value.dtype), "shape": list(value.shape), "data": value.tolist()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return repr(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def make_key(kind: str, **parts: object) -> str:
    """sha256 hex key of ``kind``, :data:`~midlevel.cache.versions.SCHEMA_VERSION`, the
    algorithm version of ``kind`` (:func:`~midlevel.cache.versions.algorithm_version`) and the
    keyword ``parts`` (strings, numbers, arrays, dataclasses, mappings and sequences of them)."""
    payload = {
        "kind": kind,
        "schema": versions.SCHEMA_VERSION,
        "algorithm": versions.algorithm_version(kind),
        "parts": _jsonable(parts),
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _hash_arrays(h, *arrays) -> None:
    for a in arrays:
        arr = np.ascontiguousarray(a)
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())


def gripper_digest(gripper: Gripper) -> str:
    """sha256 hex digest of a :class:`~midlevel.gripper.Gripper`'s name and geometry (stroke,
    pads, mount and every part's mesh, pose and finger sign)."""
    h = hashlib.sha256()
    h.update(
        json.dumps(
            [
                gripper.name,
                float(gripper.max_width),
                float(gripper.min_width),
                float(gripper.finger_length),
                float(gripper.pad_width),
            ]
        ).encode()
    )
    _hash_arrays(h, np.asarray(gripper.T_mount_tcp, dtype=np.float64))
    for part in gripper.parts:
        h.update(f"{part.name}|{int(part.finger_sign)}|{bool(part.is_box)}".encode())
        _hash_arrays(
            h,
            np.asarray(part.vertices, dtype=np.float64),
            np.asarray(part.faces, dtype=np.int64),
            np.asarray(part.T_tcp_part_closed, dtype=np.float64),
        )
    return h.hexdigest()


def grasps_digest(grasps: GraspSet) -> str:
    """sha256 hex digest of a :class:`~midlevel.grasps.GraspSet` (all arrays, gripper, mu)."""
    h = hashlib.sha256()
    h.update(f"{grasps.gripper}|{float(grasps.mu)!r}".encode())
    _hash_arrays(
        h, grasps.T_object_tcp, grasps.widths, grasps.contacts, grasps.normals, grasps.quality,
        grasps.robustness,
    )  # fmt: skip
    return h.hexdigest()


#: Directions in which mesh obstacles are fingerprinted (6 axes and 8 diagonals).
_FINGERPRINT_DIRECTIONS = np.vstack(
    [
        np.eye(3),
        -np.eye(3),
        np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) / np.sqrt(3.0),
    ]
)


def robot_digest(robot: Robot) -> str:
    """sha256 hex digest of a :class:`~lowlevel.robot.Robot`: its URDF file, TCP frame, base
    pose, home configuration, joint limits and the geometry of a tool mounted on it."""
    h = hashlib.sha256()
    h.update(Path(robot.urdf_path).read_bytes())
    h.update(robot.tcp_frame.encode())
    for arr in (robot.T_world_base, robot.q_home, robot.q_lower, robot.q_upper):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    for part in getattr(robot.tool, "parts", ()) if robot.tool is not None else ():
        h.update(np.ascontiguousarray(part.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(part.T_flange_part, dtype=np.float64).tobytes())
    return h.hexdigest()


def obstacles_digest(obstacles: CollisionScene | None) -> str:
    """sha256 hex digest of a :class:`~lowlevel.collision.CollisionScene`: for every body (by
    name) its name, geometry type, world pose and shape.

    Boxes, spheres and half-spaces are hashed by their parameters, mesh bodies added with their
    triangles (:meth:`~lowlevel.collision.CollisionScene.add_mesh`) by those. A bare fcl mesh
    does not expose its triangles, so it is fingerprinted by its support function in 14 directions
    (its extent along the axes and diagonals, to 1e-8 m): changing a mesh's size or outline
    changes the key, an edit that leaves all 14 extents unchanged (a hole drilled inside the
    outline) does not.
    """
    if obstacles is None or len(obstacles) == 0:
        return "none"
    h = hashlib.sha256()
    for name in obstacles.names:
        body = obstacles.body(name)
        geom = body.geometry
        h.update(f"{name}|{type(geom).__name__}".encode())
        _hash_arrays(h, np.round(np.asarray(body.T_world_body, dtype=np.float64), 12))
        hs = halfspace_parameters(geom)
        mesh = getattr(body, "mesh", None)
        if mesh is not None:
            _hash_arrays(
                h,
                np.asarray(mesh[0], dtype=np.float64),
                np.asarray(mesh[1], dtype=np.int64),
            )
        elif hs is not None:
            _hash_arrays(h, np.round(hs[0], 12), np.round(np.array([hs[1]]), 12))
        elif hasattr(geom, "side"):
            _hash_arrays(h, np.round(np.asarray(geom.side, dtype=np.float64), 12))
        elif hasattr(geom, "radius") and not hasattr(geom, "lz"):
            _hash_arrays(h, np.round(np.array([float(geom.radius)]), 12))
        else:
            _hash_arrays(h, np.round(geometry_support(geom, _FINGERPRINT_DIRECTIONS), 8))
    return h.hexdigest()


def grasps_key(obj: ObjectModel, gripper: Gripper, params: GraspParams) -> str:
    """The ``"grasps"`` key of :func:`midlevel.grasps.plan_grasps` for ``obj`` (an
    :class:`~midlevel.objects.ObjectModel`), ``gripper`` and ``params``
    (:class:`~midlevel.grasps.GraspParams`)."""
    return make_key(
        "grasps", object=obj.digest, gripper=[gripper.name, gripper_digest(gripper)], params=params
    )


def placements_key(
    obj: ObjectModel,
    grasps: GraspSet,
    gripper: Gripper,
    obstacles: CollisionScene | None,
    params: PlacementParams,
) -> str:
    """The ``"placements"`` key of :func:`midlevel.placements.plan_placements`: the object, the
    gripper, the grasp set, the obstacle bodies (:func:`obstacles_digest`), ``params``
    (:class:`~midlevel.placements.PlacementParams`) and the drop test's version (entry
    ``"drop-test"``: the placements hold its verdicts)."""
    return make_key(
        "placements",
        object=obj.digest,
        gripper=[gripper.name, gripper_digest(gripper)],
        grasps=grasps_digest(grasps),
        obstacles=obstacles_digest(obstacles),
        params=params,
        drop_test=versions.version("drop-test"),
    )


def regrasp_solver_key(solver: RegraspSolver) -> str:
    """The ``"regrasp-solver"`` key of a :class:`~midlevel.regrasp.RegraspSolver`: its object,
    gripper, grasps, robot, placements, parameters, candidate grasps and the placements used at
    the regrasp spots (its nodes' keys hold it, with their scene and pose)."""
    return make_key(
        "regrasp-solver",
        object=solver.obj.digest,
        gripper=gripper_digest(solver.gripper),
        grasps=grasps_digest(solver.grasps),
        robot=robot_digest(solver.robot),
        placements=[(p.T_world_object.tolist(), list(p.grasp_ids)) for p in solver.placements],
        params=repr(solver.params),
        candidates=solver.candidate_ids.tolist(),
        spot_placements=solver.spot_placements.tolist(),
    )
