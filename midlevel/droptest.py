"""The placement planner's own physics check: each resting pose dropped on a plane in MuJoCo.

A placement is a pose in which the object rests on a horizontal table. Whether it *holds*
(stays where it was put) is a question of dynamics as much as of statics: released a little
above the table, an object on a narrow support rocks on landing and, with too little to
spare, tips over. :func:`drop_test` answers it for many poses at once: every pose is a free
body of the object's convex hull (on a plane only the hull touches) with the object's own
mass properties (the solid's centre of mass and inertia, not the hull's), released
:data:`DROP_HEIGHT` above its listed pose on a plane and simulated for :data:`SETTLE_S`
seconds. It *holds* when its centre of mass ends within :data:`HOLD_SHIFT` metres of the
listed pose and its orientation within :data:`HOLD_TILT` radians.

All poses of a call are bodies of one model, placed far apart and colliding only with the
plane (never with each other), so one compile and one simulation serve them all. Verdicts are
kept in memory (a :class:`~midlevel.cache.store.MemoryStore`) by the hull's content, the
mass, the poses and the drop test's version (entry ``"drop-test"`` of the cache layer's table,
:data:`midlevel.cache.versions.ALGORITHM_VERSIONS`); on disk they are part of the cached
placements (:func:`midlevel.cache.planners.cached_plan_placements`, whose key holds the mesh's
digest and that version).

This module builds its own MuJoCo model: the mid-level imports nothing of ``tamp`` (the
plan simulator, :mod:`tamp.checks.simulate`, builds its own from a plan file).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import ConvexHull

from lowlevel.errors import InputError, MidLevelError
from midlevel.cache.store import MemoryStore
from midlevel.cache.versions import version

# mujoco reads MUJOCO_GL as it is imported: offscreen rendering through EGL unless it says
# otherwise (as the plan simulator sets it, tamp.checks.simulate.model.import_mujoco)
os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402

if TYPE_CHECKING:
    import trimesh

    from midlevel.objects import ObjectModel

__all__ = [
    "DROP_HEIGHT",
    "SETTLE_S",
    "HOLD_SHIFT",
    "HOLD_TILT",
    "DROP_FRICTION",
    "DropResult",
    "drop_test",
    "drop_placements",
    "mass_properties",
]

#: Metres above its listed pose each object is released from (a hand opens a little above the
#: table, and the contact model's softness needs room).
DROP_HEIGHT = 1e-3
#: Simulated seconds after the release.
SETTLE_S = 1.0
#: A pose holds when its centre of mass ends within this many metres of the listed pose ...
HOLD_SHIFT = 5e-3
#: ... and its orientation within this many radians (5 degrees).
HOLD_TILT = np.radians(5.0)
#: Friction coefficient of the object on the plane (the planner's default μ).
DROP_FRICTION = 0.3
#: Density of the solid, kg/m³ (ABS plastic; mass cancels out of a drop on a plane, the
#: inertia's shape does not).
DENSITY = 1050.0
#: Simulation step (s) and contact softness: those of the plan simulator.
TIMESTEP = 0.002
SOLREF = (0.004, 1.0)
SOLIMP = (0.95, 0.99, 0.0005, 0.5, 2.0)
_TORSION = 0.005  # torsional friction length, m
#: Hull vertices MuJoCo keeps per mesh (its own hull of them); a finely tessellated curved
#: surface has tens of thousands, of which a few hundred describe its contact with a plane.
_MAX_HULL_VERTICES = 2000


@dataclass(frozen=True)
class DropResult:
    """What became of each dropped pose.

    Attributes:
        shift: ``(k,)`` metres the centre of mass moved from its listed position (the drop
            height removed: a pose that settles where it was listed has ~0).
        tilt: ``(k,)`` radians between the listed and the settled orientation.
        holds: ``(k,)`` bool, ``shift < HOLD_SHIFT`` and ``tilt < HOLD_TILT``.
    """

    shift: np.ndarray
    tilt: np.ndarray
    holds: np.ndarray

    def describe(self, i: int) -> str:
        """One phrase for pose ``i``: ``"holds (0.1 mm, 0.2°)"`` / ``"tips (31 mm, 88°)"``."""
        verdict = "holds" if self.holds[i] else "tips"
        return f"{verdict} ({1000 * self.shift[i]:.1f} mm, {np.degrees(self.tilt[i]):.1f}°)"


def mass_properties(mesh: trimesh.Trimesh) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass kg, centre of mass (3,), inertia (3, 3) about it)`` of the closed
    ``trimesh.Trimesh`` ``mesh`` (object frame) as a uniform solid of :data:`DENSITY`."""
    props = mesh.mass_properties  # unit density
    volume = float(props["volume"])
    if not (volume > 0.0):
        raise InputError("drop test: the object's mesh encloses no volume")
    return (
        DENSITY * volume,
        np.asarray(props["center_mass"], dtype=np.float64),
        DENSITY * np.asarray(props["inertia"], dtype=np.float64),
    )


_MEMO_LIMIT = 512
_MEMO = MemoryStore({"drop-test": _MEMO_LIMIT})


def _key(
    hull: np.ndarray, mass: tuple, poses: np.ndarray, friction: float, height: float, settle: float
) -> str:
    drop = version("drop-test")
    h = hashlib.sha256(f"drop/{drop}/{friction!r}/{height!r}/{settle!r}".encode())
    for a in (hull, mass[1], mass[2], poses):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    h.update(np.float64(mass[0]).tobytes())
    return h.hexdigest()


def drop_test(
    hull_vertices: np.ndarray,
    mass: tuple[float, np.ndarray, np.ndarray],
    T_world_object: np.ndarray,
    friction: float = DROP_FRICTION,
    height: float = DROP_HEIGHT,
    settle_s: float = SETTLE_S,
) -> DropResult:
    """Drop the object in each of the poses ``T_world_object`` ``(k, 4, 4)`` (resting on
    ``z = 0``) on a plane and report how far each moved (see the module docstring).

    Args:
        hull_vertices: ``(n, 3)`` the vertices of the object's convex hull, object frame (m).
        mass: ``(mass kg, centre of mass (3,), inertia (3, 3) about it)`` in the object
            frame, e.g. :func:`mass_properties`.
        T_world_object: ``(k, 4, 4)`` listed poses.
        friction: μ of the object on the plane.
        height: metres above the listed poses the objects are let go (default
            :data:`DROP_HEIGHT`); settle_s: seconds simulated (default :data:`SETTLE_S`).

    Raises:
        MidLevelError: MuJoCo refuses the hull (fewer than four affinely independent vertices).
    """
    poses = np.asarray(T_world_object, dtype=np.float64).reshape(-1, 4, 4)
    hull = np.asarray(hull_vertices, dtype=np.float64).reshape(-1, 3)
    if len(poses) == 0:
        empty = np.zeros(0)
        return DropResult(empty, empty, np.zeros(0, dtype=bool))
    if not (0.0 <= height < 1.0 and 0.0 < settle_s < 60.0):
        raise InputError(f"drop test: height {height} m / settle {settle_s} s out of range")
    key = _key(hull, mass, poses, float(friction), float(height), float(settle_s))
    found = _MEMO.get(key, "drop-test")
    if found is not None:
        assert isinstance(found, DropResult)  # _MEMO holds only drop results
        return found
    result = _simulate(hull, mass, poses, float(friction), float(height), float(settle_s))
    _MEMO.put(key, result, "drop-test")
    return result


def _verdicts(shift: np.ndarray, tilt: np.ndarray) -> DropResult:
    shift, tilt = np.asarray(shift, dtype=np.float64), np.asarray(tilt, dtype=np.float64)
    holds = (shift < HOLD_SHIFT) & (tilt < HOLD_TILT)
    for a in (shift, tilt, holds):
        a.setflags(write=False)
    return DropResult(shift, tilt, holds)


def _quaternion(R: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q.tolist()


def _simulate(
    hull: np.ndarray, mass: tuple, poses: np.ndarray, friction: float, height: float,
    settle_s: float,
) -> DropResult:  # fmt: skip
    m, com, inertia = mass
    com = np.asarray(com, dtype=np.float64)
    radius = float(np.max(np.linalg.norm(hull - com, axis=1)))
    spec = mujoco.MjSpec()
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    plane = spec.worldbody.add_geom()
    plane.type = mujoco.mjtGeom.mjGEOM_PLANE
    plane.size = [0.0, 0.0, 1.0]
    plane.contype, plane.conaffinity = 2, 1
    for g in (plane,):
        g.friction = [friction, _TORSION, 0.0001]
        g.condim = 4
        g.solref, g.solimp = list(SOLREF), list(SOLIMP)
    mesh = spec.add_mesh()
    mesh.name = "hull"
    mesh.uservert = hull.ravel().tolist()
    mesh.maxhullvert = _MAX_HULL_VERTICES  # MuJoCo's own hull of them, at most this many
    # principal axes of the inertia, for the body's inertial frame
    values, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1.0
    values = np.maximum(values, 1e-12 * max(float(values.max()), 1e-30))
    spacing = 3.0 * radius + 0.01
    side = int(np.ceil(np.sqrt(len(poses))))
    offsets = np.zeros((len(poses), 3))
    offsets[:, 0] = spacing * (np.arange(len(poses)) % side)
    offsets[:, 1] = spacing * (np.arange(len(poses)) // side)
    for i, T in enumerate(poses):
        body = spec.worldbody.add_body()
        body.name = f"pose{i}"
        body.pos = (T[:3, 3] + offsets[i] + [0.0, 0.0, height]).tolist()
        body.quat = _quaternion(T[:3, :3])
        body.mass = float(m)
        body.ipos = com.tolist()
        body.iquat = _quaternion(axes)
        body.inertia = values.tolist()
        body.explicitinertial = True
        body.add_freejoint()
        g = body.add_geom()
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = "hull"
        g.contype, g.conaffinity = 1, 2
        g.friction = [friction, _TORSION, 0.0001]
        g.condim = 4
        g.solref, g.solimp = list(SOLREF), list(SOLIMP)
        g.density = 0.0
    try:
        model = spec.compile()
    except ValueError as exc:
        raise MidLevelError(f"drop test: MuJoCo cannot build the object's hull ({exc})") from None
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    steps = int(round(settle_s / TIMESTEP))
    mujoco.mj_step(model, data, nstep=steps)
    qpos = data.qpos.reshape(-1, 7)
    position, quat = qpos[:, :3] - offsets, qpos[:, 3:]
    R_rows = np.zeros((len(poses), 9))
    for i in range(len(poses)):
        mujoco.mju_quat2Mat(R_rows[i], quat[i])
    R = R_rows.reshape(-1, 3, 3)
    listed_com = poses[:, :3, :3] @ com + poses[:, :3, 3]
    final_com = R @ com + position
    shift = np.linalg.norm(final_com - listed_com, axis=1)
    relative = np.einsum("kji,kjl->kil", poses[:, :3, :3], R)  # R_listed^T R_final
    cos = np.clip((np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return _verdicts(shift, np.arccos(cos))


def drop_placements(
    obj: ObjectModel, poses: Sequence[np.ndarray] | np.ndarray, friction: float = DROP_FRICTION,
    height: float = DROP_HEIGHT, settle_s: float = SETTLE_S,
) -> DropResult:  # fmt: skip
    """:func:`drop_test` of ``obj`` (an :class:`~midlevel.objects.ObjectModel`) in
    ``poses`` ``(k, 4, 4)``: its convex hull and its solid's mass properties."""
    V = np.asarray(obj.vertices, dtype=np.float64)
    hull = V[ConvexHull(V).vertices]
    return drop_test(hull, mass_properties(obj.mesh), np.asarray(poses), friction, height, settle_s)
