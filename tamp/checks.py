"""Checks of a scene's starting state, shared by ``tamp reorient`` and ``tamp solve``.

:func:`build_checked_world` is how both build their :class:`~tamp.world.World`: it loads the
scene's meshes (a mesh in millimetres gets the scene file's way to rescale it as its hint)
and rejects, before any planning, a start state that the planners would otherwise take for
granted:

* an object whose start pose is not statically stable on the table: its centre of mass must
  project inside the support polygon (its vertices within 1 mm of the table) with at least
  :attr:`~midlevel.placements.PlacementParams.min_margin` to spare, so an object balanced on
  an edge or a corner is refused;
* two objects that overlap at their start poses, or an object that overlaps an obstacle.
"""

from __future__ import annotations

import os
from itertools import combinations
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import collide_pair, mesh_geometry
from lowlevel.errors import InputError
from midlevel.objects import MeshScaleError
from midlevel.placements import PlacementParams, resting_margin

if TYPE_CHECKING:
    from tamp.scene import Scene
    from tamp.world import World

__all__ = ["build_checked_world", "check_start_state", "start_problems", "SCENE_SCALE_HINT"]

#: How a scene file rescales a mesh in millimetres (the hint of a :class:`MeshScaleError`).
SCENE_SCALE_HINT = "set scale = 0.001 in the scene entry"

#: Vertices this close to the lowest one (metres) are in contact with the table.
_CONTACT_TOL = 1e-3
#: A start pose lower than this above the table rests on it (higher: the solver reports it).
_RESTING_TOL = 1e-3
#: Objects are lifted this much (metres) before the overlap tests, so that resting contact
#: with the table or a touching neighbour's bottom edge is not an overlap.
_LIFT = 1e-3


def build_checked_world(
    scene: Scene, cache_dir: str | os.PathLike | None = None, use_cache: bool = True
) -> World:
    """:func:`tamp.world.build_world` followed by :func:`check_start_state`.

    Raises:
        MeshScaleError: a mesh of the scene is more than 2 m across (the message says to set
            ``scale = 0.001`` in the scene entry).
        InputError: an unstable or overlapping start (see :func:`check_start_state`) or any
            other error of the scene's meshes and robot.
    """
    from tamp.world import build_world

    try:
        world = build_world(scene, cache_dir=cache_dir, use_cache=use_cache)
    except MeshScaleError as exc:
        raise exc.with_hint(SCENE_SCALE_HINT) from None
    check_start_state(world)
    return world


def start_problems(world: World, min_margin: float | None = None) -> list[str]:
    """What is wrong with the start poses of ``world``'s objects, one sentence each (empty
    when nothing is): unstable starts first, then overlaps between objects, then overlaps with
    obstacles.

    Args:
        world: a :class:`~tamp.world.World` (its scene's objects and their start poses, its
            static collision scene with the table ``"table"`` and the obstacles).
        min_margin: metres the centre of mass must lie inside the support polygon; default
            :attr:`PlacementParams.min_margin`, the margin of the planner's stable placements.
    """
    margin_needed = PlacementParams().min_margin if min_margin is None else float(min_margin)
    specs = world.scene.objects
    problems: list[str] = []
    geometry = {}
    for name in specs:
        obj = world.objects[name]
        T = np.asarray(specs[name].T_world_start, dtype=np.float64)
        geometry[name] = mesh_geometry(obj.vertices, obj.faces)
        z_min = float((obj.vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min())
        if abs(z_min) > _RESTING_TOL:
            continue  # below or above the table: the regrasp solver names that
        margin, n_contacts = resting_margin(obj.vertices, T, obj.center_of_mass, _CONTACT_TOL)
        need = f"{margin_needed * 1000:.1f} mm"
        if not np.isfinite(margin):
            where = "a point" if n_contacts < 2 else "an edge"
            problems.append(
                f"object {name}: the start pose is not stable: it stands on {where} "
                f"({n_contacts} contact point{'s' if n_contacts != 1 else ''}), not on a face, "
                f"so its centre of mass has no support polygon to stay {need} inside"
            )
        elif margin < margin_needed:
            where = (
                f"{-margin * 1000:.1f} mm outside"
                if margin < 0
                else f"only {margin * 1000:.1f} mm inside"
            )
            problems.append(
                f"object {name}: the start pose is not stable: its centre of mass is {where} "
                f"the support polygon (at least {need} inside needed)"
            )
    lifted = {}
    for name in specs:
        T = np.array(specs[name].T_world_start, dtype=np.float64)
        T[2, 3] += _LIFT
        lifted[name] = T
    for a, b in combinations(specs, 2):
        if collide_pair(geometry[a], lifted[a], geometry[b], lifted[b]):
            problems.append(f"objects {a} and {b} overlap at their start poses")
    for name in specs:
        hits = world.collision.colliding(geometry[name], lifted[name], ignore=("table",))
        if hits:
            problems.append(
                f"object {name}: the start pose overlaps the obstacle{'s' if len(hits) > 1 else ''}"
                f" {', '.join(hits)}"
            )
    return problems


def check_start_state(world: World, min_margin: float | None = None) -> None:
    """Raise :class:`InputError` naming every problem of :func:`start_problems` (one line)."""
    problems = start_problems(world, min_margin)
    if problems:
        raise InputError("; ".join(problems))
