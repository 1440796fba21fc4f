"""The robot in the viewer: its kinematics (the validator's model of the plan's robot), one pose
track per joint frame (and per sliding finger of a gripper not in the URDF), and its bodies: the
URDF's visual meshes (decimated for display by vertex clustering, :data:`VISUAL_CELL_M`) and
its collision geometry (a second layer). In a plan of several arms each arm's tracks and
bodies are named after the arm (``left/robot/panda_link3``); arms of the same robot share
their meshes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from tamp.checks.validate.robot import load_plan_robot, urdf_package_dirs
from tamp.formats import resolve_reference
from tamp.tools.view.geometry import cluster_vertices, coal_mesh
from tamp.tools.view.model import SceneBuilder

__all__ = ["VISUAL_CELL_M", "RobotGeometry", "robot_bodies"]

#: Cell side (m) of the vertex clustering that decimates the URDF's visual meshes.
VISUAL_CELL_M = 0.004
_ROBOT = (0.80, 0.81, 0.84)
_HAND = (0.30, 0.31, 0.35)
_COLLISION = (0.85, 0.30, 0.30)


class RobotGeometry:
    """The plan's robot: pinocchio kinematics from the validator's model, the URDF's visual
    meshes and the collision geometry, with one track per joint frame (and per sliding
    finger of a gripper not in the URDF)."""

    def __init__(self, spec, base_dir: Path | None) -> None:
        self.robot = robot = load_plan_robot(spec, base_dir)
        #: what the geometry depends on (the robot but its base pose and home): the mesh key
        self.key = spec.model_dump_json(exclude={"base_pose", "home"})
        self.T_world_base = np.array(spec.base_pose, dtype=np.float64)
        model = robot.model
        self.model = model
        urdf = resolve_reference(spec.urdf, base_dir) if spec.urdf else None
        self.visual = None
        if urdf is not None:
            pkg = urdf_package_dirs(urdf)
            try:
                self.visual = pin.buildGeomFromUrdf(model, str(urdf), pin.VISUAL, package_dirs=pkg)
            except (RuntimeError, ValueError):
                self.visual = None  # no loadable visual meshes: the collision geometry is shown
        self.hand_links = {
            robot.geom_links[i] for i in range(len(robot.geom_links)) if robot.geom_hand[i]
        }
        self.finger_ids = {gid for gid, _ in robot.finger_placements(0.0)}

    def joint_ids(self) -> list[int]:
        """The joints whose frames are tracks: every joint carrying a geometry."""
        ids = {int(go.parentJoint) for go in self.robot.geom_model.geometryObjects}
        if self.visual is not None:
            ids |= {int(go.parentJoint) for go in self.visual.geometryObjects}
        return sorted(i for i in ids if i != 0)

    def frames(
        self, Q: np.ndarray, W: np.ndarray
    ) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], np.ndarray]:
        """World poses at ``s`` samples: joint id -> ``(s, 4, 4)``, finger geometry id ->
        ``(s, 4, 4)`` (its parent joint's frame times the finger's placement) and the TCP
        ``(s, 4, 4)``."""
        robot, model = self.robot, self.model
        data = model.createData()
        Qf = robot.full_configurations(Q, W)
        joints = self.joint_ids()
        out = {j: np.empty((len(Q), 4, 4)) for j in joints}
        fingers = {g: np.empty((len(Q), 4, 4)) for g in self.finger_ids}
        tcp = np.empty((len(Q), 4, 4))
        gos = robot.geom_model.geometryObjects
        B = self.T_world_base
        for s in range(len(Q)):
            pin.forwardKinematics(model, data, Qf[s])
            for j in joints:
                out[j][s] = B @ data.oMi[j].homogeneous
            tcp[s] = B @ pin.updateFramePlacement(model, data, robot.tcp_frame_id).homogeneous
            for gid, M in robot.finger_placements(float(W[s])):
                fingers[gid][s] = (
                    B @ data.oMi[int(gos[gid].parentJoint)].homogeneous @ M.homogeneous
                )
        return out, fingers, tcp


def robot_bodies(b: SceneBuilder, rg: RobotGeometry, track_of: dict, prefix: str = "") -> None:
    """Visual and collision bodies of the robot (``track_of``: joint id or ``("finger",
    gid)`` -> track index), their names starting with ``prefix`` (``"left/"``: an arm of
    several)."""
    robot = rg.robot
    gos = robot.geom_model.geometryObjects
    for gid, go in enumerate(gos):
        mesh = coal_mesh(go.geometry, np.asarray(go.meshScale))
        if mesh is None:
            continue
        link = robot.geom_links[gid]
        hand = bool(robot.geom_hand[gid])
        m = b.mesh(("collision", rg.key, gid), f"collision/{go.name}", *mesh)
        if gid in rg.finger_ids:
            track, T = track_of[("finger", gid)], np.eye(4)
        elif int(go.parentJoint) == 0:
            track, T = -1, rg.T_world_base @ go.placement.homogeneous
        else:
            track, T = track_of[int(go.parentJoint)], go.placement.homogeneous
        b.body(
            name=f"{prefix}collision/{go.name}",
            kind="hand" if hand else "robot",
            layer="collision",
            mesh=m,
            color=_COLLISION,
            opacity=0.55,
            track=track,
            T_track_body=T,
        )
        tool_part = link not in {f.name for f in rg.model.frames}
        if rg.visual is None or tool_part:  # shown as visual too: its only geometry
            b.body(
                name=f"{prefix}robot/{go.name}",
                kind="hand" if hand else "robot",
                layer="visual",
                mesh=m,
                color=_HAND if hand else _ROBOT,
                opacity=1.0,
                track=track,
                T_track_body=T,
            )
    if rg.visual is None:
        return
    for go in rg.visual.geometryObjects:
        mesh = coal_mesh(go.geometry, np.asarray(go.meshScale))
        if mesh is None:
            continue
        V, F = cluster_vertices(*mesh, VISUAL_CELL_M)
        if len(F) == 0:
            continue
        link = rg.model.frames[int(go.parentFrame)].name
        hand = link in rg.hand_links
        m = b.mesh(
            ("visual", go.meshPath, tuple(np.asarray(go.meshScale))), f"visual/{go.name}", V, F
        )
        if int(go.parentJoint) == 0:
            track, T = -1, rg.T_world_base @ go.placement.homogeneous
        else:
            track, T = track_of[int(go.parentJoint)], go.placement.homogeneous
        b.body(
            name=f"{prefix}robot/{go.name}",
            kind="hand" if hand else "robot",
            layer="visual",
            mesh=m,
            color=_visual_color(go, hand),
            opacity=1.0,
            track=track,
            T_track_body=T,
        )


def _visual_color(go, hand: bool) -> tuple[float, float, float]:
    """A visual mesh's colour: its URDF material's, else the robot's or the hand's grey."""
    if go.overrideMaterial:
        rgb = np.asarray(go.meshColor, dtype=np.float64)[:3]
        return (float(rgb[0]), float(rgb[1]), float(rgb[2]))
    return _HAND if hand else _ROBOT
