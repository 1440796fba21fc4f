"""Checks of a scene's starting state, shared by ``tamp reorient`` and ``tamp solve``.

:func:`build_checked_world` is how both build their :class:`~tamp.core.world.World`: it loads the
scene's meshes (a mesh in millimetres gets the scene file's way to rescale it as its hint)
and rejects, before any planning, a start state that the planners would otherwise take for
granted:

* an object whose start pose is not statically stable on the table: its centre of mass must
  project inside the support polygon (its vertices within 1 mm of the table) with at least
  the placement planner's minimum margin to spare (:meth:`~tamp.core.world.World.min_margin`: the
  scene's ``[planner] min_margin``, by default a thousandth of the object's radius, see
  :class:`~midlevel.placements.PlacementParams`), so an object balanced on an edge or a
  corner is refused;
* two objects that overlap at their start poses, or an object that overlaps an obstacle;
* a goal pose that is not statically stable on what supports it (:func:`check_goal_stability`):
  the table, an obstacle (the box floor) or another object at its goal pose
  (:func:`tamp.core.goal_support.goal_support`). The contacts are the object's vertices
  within :data:`~tamp.core.goal_support.GOAL_CONTACT_TOL` of the table or of an upward-facing
  face (normal within 45 degrees of ``+z``) of a supporting body, and the supporting body's
  vertices within that distance under a downward face of the object; the support polygon is
  their convex hull projected on the horizontal plane (where two faces' edges cross, the
  crossing is found to 0.5 mm by points along the object's edges), and the centre of mass
  must project at least that same minimum margin inside it. A goal must also *hold* the way
  the placements a plan releases on do: its tipping angle ``atan(margin / height)``, the
  height of the centre of mass above the highest contact, at least the placement planner's
  :attr:`~midlevel.placements.PlacementParams.min_tip_angle` (:mod:`midlevel.stability`). A
  start is not held to that: an object already resting there is taken as it is. A goal
  marked as held (``hold`` goal kind, when the scene format has one) is not released and is
  skipped.

The checks and the planner share one rule: a pose the placement planner counts as stable
passes them, and the plan states each object's minimum margin for the validator's release
check (``objects.<name>.stability_margin``).
"""

from __future__ import annotations

import os
from itertools import combinations
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import collide_pair, mesh_geometry
from lowlevel.errors import InputError
from midlevel.objects import MeshScaleError
from midlevel.resting_poses import resting_margin
from midlevel.stability import required_margin
from tamp.core.goal_support import GOAL_CONTACT_TOL, goal_support
from tamp.core.world import build_world

if TYPE_CHECKING:
    from tamp.core.scene import Scene
    from tamp.core.world import World

__all__ = [
    "SCENE_SCALE_HINT",
    "build_checked_world",
    "check_goal_stability",
    "check_start_state",
    "goal_overlap",
    "goal_problems",
    "start_problems",
]

#: How a scene file rescales a mesh in millimetres (the hint of a :class:`MeshScaleError`).
SCENE_SCALE_HINT = "set scale = {scale} in the scene entry"

#: Vertices this close to the lowest one (metres) are in contact with the table.
_CONTACT_TOL = 1e-3
#: A start pose lower than this above the table rests on it (higher: the solver reports it).
_RESTING_TOL = 1e-3
#: Objects are lifted this much (metres) before the overlap tests, so that resting contact
#: with the table or a touching neighbour's bottom edge is not an overlap.
_LIFT = 1e-3


def _mm(metres: float) -> str:
    """A length for a message: ``"2.0 mm"``, ``"0.039 mm"`` below a millimetre. The precision
    follows the rounded value, so 0.99999 mm and 1.0 mm both read ``"1.0 mm"``."""
    mm = 1000.0 * float(metres)
    return f"{mm:.1f} mm" if round(abs(mm), 1) >= 1.0 else f"{mm:.3f} mm"


def _sink_depth(geom_a, T_a: np.ndarray, geom_b, T_b: np.ndarray, reach: float) -> float | None:
    """How far (metres) body ``a`` at ``T_a`` reaches into body ``b`` at ``T_b``: the least
    lift along ``+z`` that separates them (to 0.1 mm; zero when they are apart), or ``None``
    when ``reach`` metres of lift do not (``a`` is under ``b``)."""

    def apart(dz: float) -> bool:
        T = np.array(T_a, dtype=np.float64)
        T[2, 3] += dz
        return not collide_pair(geom_a, T, geom_b, T_b)

    if apart(0.0):
        return 0.0
    if not apart(reach):
        return None
    lo, hi = 0.0, reach
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if apart(mid) else (mid, hi)
    return hi


def _inside_words(depths: list[tuple[str, float | None]]) -> str:
    """``"block: it reaches 12.0 mm into it"`` for one body, ``"block, item_2: it reaches
    12.0 mm into block, 3.0 mm into item_2"`` for several (the depth is the lift that frees
    the object; a body it lies under says so)."""

    def one(depth: float | None, body: str | None) -> str:
        into = "it" if body is None else body
        if depth is None:
            return f"lies under {into} (lifting it does not free it)"
        return f"{_mm(depth)} into {into}"

    names = ", ".join(b for b, _ in depths)
    if len(depths) == 1:
        ((_, depth),) = depths
        text = one(depth, None)
    else:
        text = ", ".join(one(d, b) for b, d in depths)
    return f"{names}: it {'reaches ' if not text.startswith('lies') else ''}{text}"


def _vertical_reach(V_a: np.ndarray, V_b: np.ndarray) -> float:
    """A lift (metres) that puts every point of ``V_a`` above every point of ``V_b``."""
    return float(V_b[:, 2].max() - V_a[:, 2].min()) + 1e-3


def build_checked_world(
    scene: Scene, cache_dir: str | os.PathLike | None = None, use_cache: bool = True
) -> World:
    """:func:`tamp.core.world.build_world` followed by :func:`check_start_state`.

    Raises:
        MeshScaleError: a mesh of the scene is more than 2 m across (the message says to set
            ``scale = 0.001`` in the scene entry).
        InputError: an unstable or overlapping start (see :func:`check_start_state`) or any
            other error of the scene's meshes and robot.
    """
    try:
        world = build_world(scene, cache_dir=cache_dir, use_cache=use_cache)
    except MeshScaleError as exc:
        raise exc.with_hint(SCENE_SCALE_HINT) from None
    check_start_state(world)
    check_goal_stability(scene, world)
    return world


def start_problems(world: World, min_margin: float | None = None) -> list[str]:
    """What is wrong with the start poses of ``world``'s objects, one sentence each (empty
    when nothing is): unstable starts first, then overlaps between objects, then overlaps with
    obstacles.

    Args:
        world: a :class:`~tamp.core.world.World` (its scene's objects and their start poses, its
            static collision scene with the table ``"table"`` and the obstacles).
        min_margin: metres the centre of mass must lie inside the support polygon; default
            :meth:`World.min_margin` of each object, the margin of the planner's stable
            placements.
    """
    specs = world.scene.objects
    problems: list[str] = []
    geometry = {}
    for name in specs:
        obj = world.objects[name]
        T = np.asarray(specs[name].T_world_start, dtype=np.float64)
        geometry[name] = mesh_geometry(obj.vertices, obj.faces)
        z_min = float((obj.vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min())
        if z_min < -_RESTING_TOL:
            problems.append(
                f"object {name}: the start pose is inside the table: its lowest point is "
                f"{_mm(-z_min)} below the table's top (z = 0)"
            )
            continue
        if z_min > _RESTING_TOL:
            continue  # above the table: the regrasp solver names that
        margin_needed = world.min_margin(name) if min_margin is None else float(min_margin)
        com = tuple(obj.center_of_mass)
        margin, n_contacts = resting_margin(obj.vertices, T, com, _CONTACT_TOL)
        need = _mm(margin_needed)
        if not np.isfinite(margin):
            where = "a point" if n_contacts < 2 else "an edge"
            problems.append(
                f"object {name}: the start pose is not stable: it stands on {where} "
                f"({n_contacts} contact point{'s' if n_contacts != 1 else ''}), not on a face, "
                f"so its centre of mass has no support polygon to stay {need} inside"
            )
        elif margin < margin_needed:
            where = f"{_mm(-margin)} outside" if margin < 0 else f"only {_mm(margin)} inside"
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
            V = _world_vertices(world.objects[name].vertices, lifted[name])
            depths: list[tuple[str, float | None]] = []
            for hit in hits:
                body = world.collision.body(hit)
                reach = _vertical_reach(V, _body_vertices(body))
                G, T_body = body.geometry, body.T_world_body
                depth = _sink_depth(geometry[name], lifted[name], G, T_body, reach)
                depths.append((hit, None if depth is None else depth + _LIFT))
            problems.append(f"object {name}: the start pose is inside {_inside_words(depths)}")
    return problems


def _world_vertices(vertices: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``(n, 3)`` world points of body-frame ``vertices`` at pose ``T`` (4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    return np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def _body_vertices(body) -> np.ndarray:
    """World points bounding a :class:`~lowlevel.collision.Body` from above: its mesh's
    vertices, or a point 1 m up for a body without a mesh."""
    if body.mesh is None:
        return np.array([[0.0, 0.0, float(np.asarray(body.T_world_body)[2, 3]) + 1.0]])
    return _world_vertices(body.mesh[0], body.T_world_body)


def check_start_state(world: World, min_margin: float | None = None) -> None:
    """Raise :class:`InputError` naming every problem of :func:`start_problems` (one line)."""
    problems = start_problems(world, min_margin)
    if problems:
        raise InputError("; ".join(problems))


def _goal_held(spec) -> bool:
    """Whether an object's goal keeps it in the hand (a ``hold`` goal, when the format has it)."""
    kind = getattr(spec, "goal_kind", None) or getattr(spec, "kind", None)
    return bool(getattr(spec, "hold", False)) or kind == "hold"


def goal_problems(
    scene: Scene, world: World, min_margin: float | None = None, min_tip_angle: float | None = None
) -> list[str]:
    """What is wrong with the goal poses of ``scene``'s objects, one sentence each (empty
    when every released goal holds: statically stable with ``min_margin`` metres to spare,
    default :meth:`World.min_margin` of each object, and, as the placements a plan releases
    on, a tipping angle of at least ``min_tip_angle`` radians, default the placement
    planner's :attr:`~midlevel.placements.PlacementParams.min_tip_angle`). Objects without a
    goal and held goals are skipped."""
    problems: list[str] = []
    if min_tip_angle is None:
        min_tip_angle = world.placement_params.min_tip_angle
    for name, spec in scene.objects.items():
        if spec.T_world_goal is None:
            continue
        inside = goal_overlap(name, scene, world)
        if inside:
            problems.append(inside)
            continue
        if _goal_held(spec):
            continue
        need_m = world.min_margin(name) if min_margin is None else float(min_margin)
        need = _mm(need_m)
        sup = goal_support(name, scene, world)
        on = ", ".join(sup.supports)
        if not sup.supports:
            problems.append(
                f"object {name}: the goal pose is not supported: its lowest point is "
                f"{sup.height * 1000:.1f} mm above the table and touches nothing, so released "
                f"there it falls (the centre of mass needs a support polygon to stay {need} "
                f"inside)"
            )
        elif not np.isfinite(sup.margin):
            where = "a point" if sup.n_contacts < 2 else "an edge"
            problems.append(
                f"object {name}: the goal pose is not stable: it rests on {where} "
                f"({sup.n_contacts} contact point{'s' if sup.n_contacts != 1 else ''} on {on}), "
                f"so its centre of mass has no support polygon to stay {need} inside"
            )
        elif sup.margin < need_m:
            where = (
                f"{_mm(-sup.margin)} outside"
                if sup.margin < 0
                else f"only {_mm(sup.margin)} inside"
            )
            problems.append(
                f"object {name}: the goal pose is not stable: its centre of mass is {where} "
                f"the support polygon on {on} (at least {need} inside needed)"
            )
        elif sup.tip_angle < min_tip_angle:
            needed = max(need_m, float(required_margin(sup.com_height, min_tip_angle)))
            problems.append(
                f"object {name}: the goal pose does not hold: released there it tips at "
                f"{np.degrees(sup.tip_angle):.1f}° (margin {_mm(sup.margin)} on {on}, centre "
                f"of mass {_mm(sup.com_height)} above the support); a margin of at least "
                f"{_mm(needed)} ({np.degrees(min_tip_angle):g}°) is needed"
            )
    return problems


def goal_overlap(name: str, scene: Scene, world: World) -> str:
    """What is wrong when object ``name``'s goal pose is inside the table, an obstacle or
    another object (at its goal, or its start when it has none), with how far it reaches in:
    one sentence, or ``""``. Resting contact (within
    :data:`~tamp.core.goal_support.GOAL_CONTACT_TOL`) is no overlap."""
    spec = scene.object(name)
    T = np.asarray(spec.T_world_goal, dtype=np.float64)
    obj = world.objects[name]
    V = _world_vertices(obj.vertices, T)
    z_min = float(V[:, 2].min())
    if z_min < -GOAL_CONTACT_TOL:
        return (
            f"object {name}: the goal pose is inside the table: its lowest point is "
            f"{_mm(-z_min)} below the table's top (z = 0)"
        )
    # resting contact is no overlap: a body the object rests on is freed by lifting the object
    # by the contact tolerance, one resting on the object by lowering it
    lifted, lowered = T.copy(), T.copy()
    lifted[2, 3] += GOAL_CONTACT_TOL
    lowered[2, 3] -= GOAL_CONTACT_TOL
    geometry = mesh_geometry(obj.vertices, obj.faces)
    bodies: list[tuple[str, object, np.ndarray, np.ndarray]] = []
    below = set(world.collision.colliding(geometry, lowered, ignore=("table",)))
    for body in world.collision.colliding(geometry, lifted, ignore=("table",)):
        if body in below:
            b = world.collision.body(body)
            bodies.append((body, b.geometry, b.T_world_body, _body_vertices(b)))
    for other, o in scene.objects.items():
        if other == name:
            continue
        T_o = np.asarray(o.T_world_goal if o.T_world_goal is not None else o.T_world_start)
        m = world.objects[other]
        g = mesh_geometry(m.vertices, m.faces)
        if collide_pair(geometry, lifted, g, T_o) and collide_pair(geometry, lowered, g, T_o):
            bodies.append((other, g, T_o, _world_vertices(m.vertices, T_o)))
    if not bodies:
        return ""
    depths: list[tuple[str, float | None]] = []
    for body, g, T_b, V_b in bodies:
        depth = _sink_depth(geometry, lifted, g, T_b, _vertical_reach(V, V_b))
        depths.append((body, None if depth is None else depth + GOAL_CONTACT_TOL))
    return f"object {name}: the goal pose is inside {_inside_words(depths)}"


def check_goal_stability(
    scene: Scene, world: World, min_margin: float | None = None, min_tip_angle: float | None = None
) -> None:
    """Raise :class:`InputError` naming every problem of :func:`goal_problems` (one line)."""
    problems = goal_problems(scene, world, min_margin, min_tip_angle)
    if problems:
        raise InputError("; ".join(problems))
