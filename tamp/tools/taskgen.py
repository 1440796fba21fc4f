"""Task generators shared by the benchmarks and the batch runner: scene and problem text.

Generated tasks are packing problems (the ``packing`` domain of ``domains/``): every moved
object ``item_i`` has one goal pose, its slot ``slot_i``. The scene of a generated task is a
template scene (robot, planner, obstacles, regrasp spots) edited line by line, so the comments
and the layout of the template survive:

* :func:`variant_scene` replaces the start pose of some objects;
* :func:`edit_scene` keeps some of the template's objects, sets the robot and the gripper and
  appends new object entries (:func:`object_entry`);
* :func:`packing_problem` writes the PDDL problem for a list of items;
* :func:`draw_start` draws a random resting start pose on the table (a stable placement of
  the mesh at a random yaw and position), :func:`start_overlaps` says what it would touch.

Every random choice takes a :class:`numpy.random.Generator` made from a seed by the caller.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import CollisionScene, collide_pair
from midlevel.resting_poses import placement_at

if TYPE_CHECKING:  # pragma: no cover
    import fcl

__all__ = [
    "variant_scene",
    "edit_scene",
    "object_entry",
    "packing_problem",
    "draw_start",
    "start_overlaps",
    "matrix_text",
]

#: Metres the objects are lifted for the overlap test of :func:`start_overlaps` (resting on
#: the table is not an overlap).
_LIFT = 1e-4


def matrix_text(T: np.ndarray) -> str:
    """A ``(4, 4)`` pose as a scene pose table ``{ matrix = [...] }`` (9 decimals)."""
    rows = ", ".join("[" + ", ".join(f"{v:.9f}" for v in row) + "]" for row in np.asarray(T))
    return f"{{ matrix = [{rows}] }}"


def _header(line: str) -> str | None:
    """The table name of a TOML header line (``[a.b]`` or ``[[a]]``), else None."""
    s = line.strip()
    if s.startswith("[[") and s.endswith("]]"):
        return s[2:-2].strip()
    if s.startswith("[") and s.endswith("]") and "=" not in s:
        return s[1:-1].strip()
    return None


def _object_of(table: str) -> str | None:
    """The object name of an ``objects.<name>`` (or ``objects.<name>.<sub>``) table."""
    if not table.startswith("objects."):
        return None
    rest = table[len("objects.") :]
    if rest.startswith('"'):
        return rest[1:].split('"', 1)[0]
    return rest.split(".", 1)[0].strip()


def variant_scene(text: str, starts: Mapping[str, np.ndarray]) -> str:
    """The scene TOML ``text`` with the ``start`` line of every object in ``starts`` (name ->
    ``(4, 4)`` world pose) replaced by a ``{ matrix = ... }`` pose.

    Raises:
        ValueError: an object of ``starts`` has no start line in ``text``.
    """
    lines = text.splitlines()
    current = None
    done: set[str] = set()
    for i, line in enumerate(lines):
        stripped = line.strip()
        table = _header(line)
        if table is not None:
            current = (
                table[len("objects.") :].strip().strip('"')
                if table.startswith("objects.")
                else None
            )
        elif (
            current is not None
            and current in starts
            and current not in done
            and stripped.startswith("start")
        ):
            lines[i] = f"start = {matrix_text(starts[current])}"
            done.add(current)
    missing = set(starts) - done
    if missing:
        raise ValueError(f"no start line for {', '.join(sorted(missing))}")
    return "\n".join(lines) + "\n"


def edit_scene(
    text: str,
    keep: Sequence[str] | None = None,
    robot: str | None = None,
    gripper: str | None = None,
    extra: Sequence[str] = (),
) -> str:
    """The scene TOML ``text`` edited line by line.

    Args:
        text: a scene file's text.
        keep: the names of the objects to keep (their ``[objects.<name>...]`` tables), or
            None to keep them all.
        robot, gripper: new values of ``[robot] name`` / ``gripper`` (a ``[robot]`` table is
            added when there is none), or None to leave them.
        extra: TOML text blocks appended at the end (e.g. :func:`object_entry` results).
    """
    wanted = None if keep is None else set(keep)
    set_keys = {k: v for k, v in (("name", robot), ("gripper", gripper)) if v is not None}
    out: list[str] = []
    table: str | None = None
    skipping = False
    seen_robot = False
    pending: dict[str, str] = {}

    def flush_robot() -> None:
        for key, value in pending.items():
            out.append(f'{key} = "{value}"')
        pending.clear()

    for line in text.splitlines():
        header = _header(line)
        if header is not None:
            if table == "robot":
                flush_robot()
            table = header
            obj = _object_of(header)
            skipping = wanted is not None and obj is not None and obj not in wanted
            if header == "robot":
                seen_robot = True
                pending = dict(set_keys)
        if skipping:
            continue
        if table == "robot" and header is None:
            key = line.split("=", 1)[0].strip() if "=" in line else None
            if key in set_keys:
                out.append(f'{key} = "{set_keys[key]}"')
                pending.pop(key, None)
                continue
        out.append(line)
    if table == "robot":
        flush_robot()
    if not seen_robot and set_keys:
        out = ["[robot]", *(f'{k} = "{v}"' for k, v in set_keys.items()), "", *out]
    body = "\n".join(out).rstrip() + "\n"
    for block in extra:
        body += "\n" + block.rstrip() + "\n"
    return body


def object_entry(
    name: str,
    mesh: str,
    start: np.ndarray,
    goal: np.ndarray,
    backward: Sequence[float] = (0.0, 0.0, 1.0),
    scale: float = 1.0,
) -> str:
    """An ``[objects.<name>]`` table: ``mesh`` (a catalogue name or a mesh file path), start
    and goal ``(4, 4)`` world poses, the retraction direction ``backward`` and the scale."""
    lines = [f"[objects.{name}]", f"mesh = {_quote(mesh)}"]
    if scale != 1.0:
        lines.append(f"scale = {float(scale)!r}")
    lines.append(f"start = {matrix_text(start)}")
    lines.append(f"goal = {matrix_text(goal)}")
    lines.append("backward = [" + ", ".join(repr(float(v)) for v in backward) + "]")
    return "\n".join(lines) + "\n"


def _quote(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


def packing_problem(items: Sequence[str], name: str = "generated") -> str:
    """The PDDL problem of the ``packing`` domain that packs ``items`` (names), ``item`` ``k``
    into ``slot_<k+1>``, every item waiting on nothing (``c0``)."""
    n = len(items)
    slots = [f"slot_{i + 1}" for i in range(n)]
    init = [f"(at-start {x})" for x in items]
    init += [f"(goal-slot {x} {s})" for x, s in zip(items, slots, strict=True)]
    init += [f"(slot-free {s})" for s in slots]
    init += [f"(waiting {x} c0)" for x in items]
    goal = " ".join(f"(packed {x} {s})" for x, s in zip(items, slots, strict=True))
    return (
        f";; Generated: pack {n} object{'s' if n != 1 else ''}.\n"
        f"(define (problem {name})\n  (:domain packing)\n"
        f"  (:objects {' '.join(items)} - item {' '.join(slots)} - slot)\n"
        f"  (:init {' '.join(init)})\n  (:goal (and {goal})))\n"
    )


def draw_start(
    rng: np.random.Generator,
    placements: Sequence,
    center_of_mass: np.ndarray,
    lower: Sequence[float],
    upper: Sequence[float],
) -> np.ndarray:
    """A random resting pose ``(4, 4)``: one of ``placements`` (stable placements of the mesh,
    :func:`midlevel.placements.stable_placements`), its centre of mass above a uniform point of
    the box ``lower``..``upper`` ``(2,)`` (m), at a uniform yaw in ``[-pi, pi)`` (rad)."""
    pl = placements[int(rng.integers(len(placements)))]
    xy = rng.uniform(np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64))
    yaw = float(rng.uniform(-np.pi, np.pi))
    return placement_at(pl, tuple(float(v) for v in xy), yaw, center_of_mass)


def start_overlaps(
    collision: CollisionScene,
    geometry: fcl.CollisionGeometry,
    T: np.ndarray,
    others: Mapping[str, tuple],
) -> list[str]:
    """Names of what an object (fcl ``geometry`` at pose ``T``, lifted off the table by
    0.1 mm) touches: bodies of the static ``collision`` scene other than the table, and
    ``others`` (name -> ``(geometry, pose)``)."""
    lifted = np.array(T, dtype=np.float64)
    lifted[2, 3] += _LIFT
    hits = list(collision.colliding(geometry, lifted, ignore=("table",)))
    for name, (g, T_other) in others.items():
        up = np.array(T_other, dtype=np.float64)
        up[2, 3] += _LIFT
        if collide_pair(geometry, lifted, g, up):
            hits.append(name)
    return hits
