"""A robot frozen at one configuration as bodies of a collision scene: what a second arm must
avoid while the first holds still (its links, its hand at its jaw width, and a body it holds).

:func:`add_robot_bodies` adds every collision geometry of a :class:`~lowlevel.robot.Robot` at
configuration ``q`` to a :class:`~lowlevel.collision.CollisionScene`, each named
``PREFIX/LINK`` (``PREFIX/LINK/k`` for the k-th geometry of a link with several), so that a
collision report names the arm and its link. The low level knows nothing of grasps: a held
object is added by its caller like any other body.
"""

from __future__ import annotations

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision import fcl_geometry

__all__ = ["add_robot_bodies", "robot_body_names"]


def robot_body_names(robot: Robot, prefix: str) -> list[str]:
    """The scene body names :func:`add_robot_bodies` gives ``robot``'s geometries, in
    ``robot.collision_geoms`` order."""
    counts: dict[str, int] = {}
    for g in robot.collision_geoms:
        counts[g.link] = counts.get(g.link, 0) + 1
    seen: dict[str, int] = {}
    names = []
    for g in robot.collision_geoms:
        k = seen.get(g.link, 0)
        seen[g.link] = k + 1
        names.append(f"{prefix}/{g.link}" if counts[g.link] == 1 else f"{prefix}/{g.link}/{k}")
    return names


def add_robot_bodies(
    scene: CollisionScene,
    robot: Robot,
    q: np.ndarray,
    width: float,
    prefix: str,
    skip_static: bool = True,
) -> list[str]:
    """Add ``robot`` at configuration ``q`` ``(n_arm,)`` (rad or m) and jaw ``width`` (m) to
    ``scene``, one body per collision geometry; return their names.

    Args:
        scene: the scene to add to (bodies of the same names are replaced: call again to
            move the arm).
        robot: the arm, at its base pose.
        q: its configuration, within the limits.
        width: its jaw width, metres.
        prefix: the names' prefix (the arm's name), non-empty and without ``/``.
        skip_static: leave out the geometries fixed to the base (the base sits on the table;
            another arm reaching the first one's base is rare and the base is still checked
            by the self-collision of neither) — False adds them too.
    """
    if not prefix or "/" in prefix:
        raise InputError(f"robot body prefix must be a non-empty name without '/', got {prefix!r}")
    q = robot.check_q(np.asarray(q, dtype=np.float64))
    poses = robot.geom_poses(q[None], float(width))[0]
    names = robot_body_names(robot, prefix)
    added = []
    for g, T, name in zip(robot.collision_geoms, poses, names, strict=True):
        if skip_static and g.joint_id == 0:
            continue
        geometry = fcl_geometry(g)
        mesh = None if g.vertices is None or g.faces is None else (g.vertices, g.faces)
        scene.add(name, geometry, T, mesh=mesh)
        added.append(name)
    return added
