"""A robot's collision geometries: built from the URDF's collision elements and a tool's parts.

Primitive shapes stay primitives; every mesh (URDF link mesh or tool part) is replaced by its
convex hull. Each geometry is posed in the frame of the pinocchio joint it is rigid with; a tool
part sliding with the jaw also carries its slide per metre of half jaw width.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from lowlevel.errors import InputError
from lowlevel.kinematics import frame_id, se3_to_matrix
from lowlevel.tool import Tool

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["CollisionGeom", "collision_geoms", "geometry_radius"]


@dataclass(frozen=True)
class CollisionGeom:
    """One collision geometry of the robot, posed in pinocchio's frame of its joint."""

    link: str
    joint_id: int
    M_joint_geom: np.ndarray  # (4, 4) the geometry frame in its joint's frame (oMi)
    kind: str  # "mesh", "box", "sphere", "cylinder", "capsule"
    params: tuple = field(default=())  # box half sides / radius, half length
    vertices: np.ndarray | None = None  # convex-hull vertices for meshes (geometry frame)
    faces: np.ndarray | None = None
    # tool parts sliding with the jaw: the translation per metre of half width, in the joint
    # frame; zero for rigid geometries
    jaw_dir: np.ndarray = field(default_factory=lambda: np.zeros(3))


def geometry_radius(g: CollisionGeom) -> float:
    """Largest distance (m) from a geometry's joint origin to a point of the geometry."""
    T = g.M_joint_geom
    if g.kind == "mesh":
        return float(np.linalg.norm(g.vertices @ T[:3, :3].T + T[:3, 3], axis=1).max())
    p = np.asarray(g.params, dtype=np.float64)
    if g.kind == "box":
        extent = float(np.linalg.norm(p))
    elif g.kind == "sphere":
        extent = float(p[0])
    elif g.kind == "cylinder":
        extent = float(np.hypot(p[0], p[1]))
    else:  # capsule
        extent = float(p[0] + p[1])
    return float(np.linalg.norm(T[:3, 3])) + extent


def collision_geoms(
    model: pin.Model,
    geom_model: pin.GeometryModel,
    tool: Tool | None,
    tool_joint: int | None,
    M_joint_flange: np.ndarray | None,
) -> tuple[list[CollisionGeom], dict[str, str | None], tuple[str, ...]]:
    """Collision geometries, geometric parent link of every link, static links.

    Args:
        model, geom_model: the pinocchio model and its collision geometry model.
        tool: the mounted tool or ``None``; its parts follow the URDF geometries.
        tool_joint, M_joint_flange: the joint the tool's flange is rigid with and the flange
            in that joint's frame ``(4, 4)`` (unused without a tool).
    """
    geoms = [_urdf_geom(model, go) for go in geom_model.geometryObjects]
    if tool is not None:
        assert tool_joint is not None and M_joint_flange is not None, "a tool has its flange"
        geoms += _tool_geoms(tool, tool_joint, M_joint_flange)
    parents = _link_parents(model, geoms, tool)
    static = tuple(sorted({g.link for g in geoms if g.joint_id == 0}))
    return geoms, parents, static


def _urdf_geom(model: pin.Model, go: pin.GeometryObject) -> CollisionGeom:
    """The :class:`CollisionGeom` of one pinocchio geometry object (a mesh as its convex hull)."""
    # heavy: coal (tamp --help imports this module, via tamp.tools.workers.warm)
    import coal

    # heavy: trimesh (tamp --help imports this module, via tamp.tools.workers.warm)
    import trimesh

    link = model.frames[go.parentFrame].name
    j = int(go.parentJoint)
    M = se3_to_matrix(go.placement)
    shape = go.geometry
    scale = np.array(go.meshScale, dtype=np.float64)
    if isinstance(shape, coal.Box):
        kind, params = "box", tuple(np.array(shape.halfSide, dtype=np.float64))
    elif isinstance(shape, coal.Sphere):
        kind, params = "sphere", (float(shape.radius),)
    elif isinstance(shape, coal.Capsule):
        kind, params = "capsule", (float(shape.radius), float(shape.halfLength))
    elif isinstance(shape, coal.Cylinder):
        kind, params = "cylinder", (float(shape.radius), float(shape.halfLength))
    elif go.meshPath and Path(go.meshPath).is_file():
        kind, params = "mesh", ()
    else:
        raise InputError(
            f"collision geometry {go.name!r} of link {link!r}: unsupported shape "
            f"{type(shape).__name__}"
        )
    verts = faces = None
    if kind == "mesh":
        try:
            # a Trimesh with force="mesh" (typed as any geometry)
            mesh = cast(trimesh.Trimesh, trimesh.load(go.meshPath, force="mesh"))
        except Exception as exc:  # trimesh raises many types on broken files
            raise InputError(f"cannot load collision mesh {go.meshPath}: {exc}") from None
        hull = trimesh.Trimesh(mesh.vertices * scale, mesh.faces).convex_hull
        verts = np.array(hull.vertices, dtype=np.float64)
        faces = np.array(hull.faces, dtype=np.int64)
    return CollisionGeom(link, j, M, kind, params, verts, faces)


def _tool_geoms(tool: Tool, tool_joint: int, M_joint_flange: np.ndarray) -> list[CollisionGeom]:
    """The tool's parts as convex-hull meshes on the flange's joint, with their jaw slides."""
    # heavy: trimesh (tamp --help imports this module, via tamp.tools.workers.warm)
    import trimesh

    geoms = []
    for part in tool.parts:
        hull = trimesh.Trimesh(part.vertices, part.faces).convex_hull
        M = M_joint_flange @ part.T_flange_part
        d_pin = part.jaw_sign * (M_joint_flange[:3, :3] @ tool.jaw_axis)
        geoms.append(
            CollisionGeom(
                part.name,
                tool_joint,
                M,
                "mesh",
                (),
                np.array(hull.vertices, dtype=np.float64),
                np.array(hull.faces, dtype=np.int64),
                d_pin,
            )
        )
    return geoms


def _link_parents(
    model: pin.Model, geoms: list[CollisionGeom], tool: Tool | None
) -> dict[str, str | None]:
    """Per link (and tool part) with geometry, the nearest ancestor link with geometry."""
    # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
    import pinocchio as pin

    has_geom = {g.link for g in geoms}

    def parent_link(fid: int) -> str | None:
        f = model.frames[model.frames[fid].parentFrame]
        k = model.frames[fid].parentFrame
        while True:
            if f.type == pin.FrameType.BODY and f.name in has_geom:
                return f.name
            if k == 0 or f.parentFrame == k:
                return None
            k = f.parentFrame
            f = model.frames[k]

    parents: dict[str, str | None] = {}
    for fid, f in enumerate(model.frames):
        if f.type == pin.FrameType.BODY and f.name in has_geom:
            parents[f.name] = parent_link(fid)
    if tool is not None:
        flange_parent = None
        fid = frame_id(model, tool.flange_frame)
        f = model.frames[fid]
        flange_parent = f.name if f.name in has_geom else parent_link(fid)
        for part in tool.parts:
            parents[part.name] = flange_parent
    return parents
