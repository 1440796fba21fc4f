"""A robot's derived self-collision matrix through the result cache:
:func:`cached_collision_matrix` (and how a :class:`~lowlevel.collision_matrix.CollisionMatrix`
is keyed and stored as arrays).

The key (kind ``"collision-matrix"``, version entry ``"collision-matrix"``) holds what the
matrix depends on: the URDF file's bytes, the collision geometries built from it and its
meshes (every link's shape, pose and hull), the mounted tool's geometry (parts, slides, jaw
axis, width limits, flange), the arm joints, the TCP frame and its pose, the jaw width, the
sample count, the seed and the "always" fraction. The stored value carries the version it was
computed by; a value of another version is not served.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from midlevel.cache import versions
from midlevel.cache.disk import ResultCache, _warn
from midlevel.cache.keys import make_key

if TYPE_CHECKING:
    from lowlevel.collision_matrix import CollisionMatrix
    from lowlevel.robot import Robot

__all__ = ["cached_collision_matrix", "collision_matrix_key", "robot_geometry_digest"]

_KIND = "collision-matrix"


def _update(h, *arrays) -> None:
    for a in arrays:
        arr = np.ascontiguousarray(a)
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())


def robot_geometry_digest(robot: Robot) -> str:
    """sha256 hex digest of what a robot's self-collisions depend on beyond its URDF text: its
    collision geometries (link, joint, pose, shape, hull, slide), the tool's jaw axis, width
    limits and flange, the arm joints and the TCP (frame name and pose on its joint)."""
    h = hashlib.sha256()
    for g in robot.collision_geoms:
        h.update(f"{g.link}|{g.joint_id}|{g.kind}|{list(map(float, g.params))}".encode())
        _update(h, np.asarray(g.M_joint_geom, dtype=np.float64), np.asarray(g.jaw_dir))
        if g.vertices is not None:
            _update(h, np.asarray(g.vertices, dtype=np.float64))
    tool = robot.tool
    if tool is not None:
        h.update(f"tool|{tool.flange_frame}|{list(tool.width_limits)}".encode())
        _update(h, np.asarray(tool.jaw_axis, dtype=np.float64), tool.T_flange_tcp)
        for part in tool.parts:
            h.update(f"{part.name}|{part.jaw_sign}".encode())
            _update(h, part.vertices, part.faces, part.T_flange_part)
    h.update(f"arm|{list(robot.arm_joint_names)}|tcp|{robot.tcp_frame}".encode())
    _update(h, robot.M_joint_tcp, robot.q_lower, robot.q_upper)
    return h.hexdigest()


def collision_matrix_key(
    robot: Robot,
    samples: int,
    seed: int,
    always_fraction: float = 0.95,
    width: float | None = None,
) -> str:
    """The ``"collision-matrix"`` key of
    :func:`lowlevel.collision_matrix.compute_collision_matrix` for ``robot`` and these
    arguments."""
    urdf = hashlib.sha256(Path(robot.urdf_path).read_bytes()).hexdigest()
    return make_key(
        "collision-matrix",
        urdf=urdf,
        geometry=robot_geometry_digest(robot),
        samples=int(samples),
        seed=int(seed),
        always_fraction=float(always_fraction),
        width=float(robot.width_limits[1] if width is None else width),
    )


def _to_arrays(m: CollisionMatrix) -> dict[str, np.ndarray]:
    return {
        "version": np.array(versions.version(_KIND), dtype=np.int64),
        "robot": np.array(m.robot),
        "links": np.array(m.links, dtype=str),
        "disabled": np.array(m.disabled, dtype=str).reshape(-1, 3),
        "checked": np.array(m.checked, dtype=str).reshape(-1, 2),
        "samples": np.array(m.samples, dtype=np.int64),
        "seed": np.array(m.seed, dtype=np.int64),
        "always_fraction": np.array(m.always_fraction, dtype=np.float64),
        "always_samples": np.array(m.always_samples, dtype=np.int64),
        "width": np.array(m.width, dtype=np.float64),
    }


def _from_arrays(a: Mapping[str, np.ndarray]) -> CollisionMatrix:
    # heavy: the robot's collision checker, loaded only when a matrix is computed or read
    from lowlevel.collision_matrix import CollisionMatrix

    stored = int(a["version"])
    if stored != versions.version(_KIND):
        raise ValueError(f"computed by version {stored}, not {versions.version(_KIND)}")
    return CollisionMatrix(
        robot=str(a["robot"]),
        links=tuple(str(x) for x in a["links"]),
        disabled=tuple((str(x), str(y), str(r)) for x, y, r in a["disabled"]),
        checked=tuple((str(x), str(y)) for x, y in a["checked"]),
        samples=int(a["samples"]),
        seed=int(a["seed"]),
        always_fraction=float(a["always_fraction"]),
        always_samples=int(a["always_samples"]),
        width=float(a["width"]),
    )


def cached_collision_matrix(
    robot: Robot,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    samples: int = 10_000,
    seed: int = 0,
    always_fraction: float = 0.95,
) -> tuple[CollisionMatrix, bool]:
    """:func:`lowlevel.collision_matrix.compute_collision_matrix` (jaw open) through the cache.

    Returns:
        ``(matrix, hit)`` where ``hit`` says whether the matrix came from the cache.
    """
    # heavy: the robot's collision checker, loaded only when a matrix is computed or read
    from lowlevel.collision_matrix import compute_collision_matrix

    def compute() -> CollisionMatrix:
        return compute_collision_matrix(robot, samples, seed, always_fraction=always_fraction)

    if not use_cache:
        return compute(), False
    cache = ResultCache(cache_dir)
    key = collision_matrix_key(robot, samples, seed, always_fraction)
    arrays = cache.get(key, _KIND)
    if arrays is not None:
        try:
            return _from_arrays(arrays), True
        except Exception as exc:  # a stored value that does not decode is recomputed
            _warn(
                f"result cache {cache.path}: {_KIND} entry {key[:12]} invalid ({exc}); recomputing"
            )
    matrix = compute()
    cache.put(key, _to_arrays(matrix), kind="collision-matrix")
    return matrix, False
