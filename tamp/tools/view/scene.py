"""The viewer's scene: every body of a plan (robot links, gripper, table, obstacles, objects)
with its mesh, colour and pose at every time sample, built once from the plan file and shared
by the live viewer and the self-contained HTML file.

Time: each action's trajectory (``trajectory.times``, seconds) is sampled at ``fps`` frames
per second, plus one sample exactly at every key pose; actions follow each other with a
short pause. Between two waypoints the joints and the jaw move linearly (as the validator
replays them). A plan without a trajectory is shown key pose to key pose (one joint-space
line each, :data:`KEYPOSE_STEP_S` apart).

Poses: every moving body follows a *track*, an ``(s, 4, 4)`` sequence of world poses
(``T_world_frame``) — one per robot joint frame, per gripper finger not in the URDF and per
object — and sits at a fixed offset ``T_track_body`` from it. The held object follows the TCP
(``T_world_object = T_world_tcp @ inv(T_object_tcp)``, the grasp of the transfer); a released
object stays where it was released.

Geometry: the robot's visual meshes from its URDF (decimated for display by vertex
clustering, :data:`VISUAL_CELL_M`), its collision geometry (a second layer), the gripper parts
of a gripper not in the URDF, and the objects and obstacles from the plan's own geometry.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from tamp.tools.captions import keypose_caption, node_text, parse_node
from tamp.tools.view.geometry import box_mesh, cluster_vertices, coal_mesh, transform_points

__all__ = [
    "FPS",
    "KEYPOSE_STEP_S",
    "ACTION_PAUSE_S",
    "VISUAL_CELL_M",
    "OBJECT_COLORS",
    "LAYERS",
    "ViewerMesh",
    "ViewerBody",
    "ViewerKeyPose",
    "ViewerLines",
    "ViewerLabel",
    "ViewerCamera",
    "ViewerScene",
    "DEFAULT_LAYERS",
    "fit_camera",
    "key_view_direction",
    "KEY_VIEW_ELEVATION_DEG",
    "DEFAULT_VIEW",
    "scene_from_plan",
    "scene_from_plan_file",
    "scene_from_scene_file",
]

#: Animation samples per second of plan time.
FPS = 30.0
#: Seconds between two key poses of a plan without a trajectory.
KEYPOSE_STEP_S = 1.5
#: Seconds the robot rests between two actions.
ACTION_PAUSE_S = 0.5
#: Cell side (m) of the vertex clustering that decimates the URDF's visual meshes.
VISUAL_CELL_M = 0.004
#: Colours (r, g, b in 0..1) of the objects, in the plan's object order.
OBJECT_COLORS = (
    (0.95, 0.50, 0.05),  # orange
    (0.10, 0.45, 0.90),  # blue
    (0.10, 0.70, 0.30),  # green
    (0.75, 0.25, 0.80),  # purple
    (0.90, 0.20, 0.25),  # red
    (0.05, 0.70, 0.75),  # teal
)
_ROBOT = (0.80, 0.81, 0.84)
_HAND = (0.30, 0.31, 0.35)
_COLLISION = (0.85, 0.30, 0.30)
_OBSTACLE = (0.62, 0.46, 0.34)
_TABLE = (0.86, 0.85, 0.80)
_PATH = (0.10, 0.10, 0.10)
#: The layers a body or a line set belongs to; the page toggles each but ``world``.
LAYERS = ("visual", "collision", "world", "goals", "grasps", "placements", "path")
#: The layers shown when the page of a plan opens.
DEFAULT_LAYERS = ("visual", "world", "goals", "path")


@dataclass(frozen=True, eq=False)
class ViewerMesh:
    """A triangle mesh: ``vertices`` ``(n, 3)`` float (m, in the body frame), ``faces``
    ``(m, 3)`` int."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(frozen=True, eq=False)
class ViewerBody:
    """One drawn body.

    Attributes:
        name: unique name (``robot/panda_link3``, ``object/item_2``, ...).
        kind: ``robot``, ``hand``, ``object``, ``obstacle``, ``table`` or ``ghost``.
        layer: one of :data:`LAYERS`.
        mesh: index into :attr:`ViewerScene.meshes`.
        color: ``(r, g, b)`` in 0..1.
        opacity: 0..1.
        track: index into :attr:`ViewerScene.tracks`, or -1 for a static body.
        T_track_body: ``(4, 4)`` the body in its track's frame (the world for a static body).
        window: ``(first, last)`` sample indices the body is shown in (inclusive).
    """

    name: str
    kind: str
    layer: str
    mesh: int
    color: tuple[float, float, float]
    opacity: float
    track: int
    T_track_body: np.ndarray
    window: tuple[int, int] | None = None


@dataclass(frozen=True)
class ViewerKeyPose:
    """A key pose on the timeline: its exact sample, time (s), the action (0-based), its index
    in the action, kind, regrasp node, grasp index, the caption shown, the object the action
    moves and ``view``, the unit direction (world) the page looks at it and the hand from
    (:func:`key_view_direction`)."""

    sample: int
    time: float
    action: int
    index: int
    kind: str
    node: str
    grasp: int
    label: str
    object: str = ""
    view: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class ViewerLines:
    """Line segments ``segments`` ``(k, 2, 3)`` float (m, world) of one layer, shown in the
    sample ``window`` (inclusive; None: always)."""

    name: str
    layer: str
    segments: np.ndarray
    color: tuple[float, float, float]
    window: tuple[int, int] | None = None


@dataclass(frozen=True)
class ViewerLabel:
    """A text label at ``position`` ``(3,)`` (m, world) of one layer."""

    text: str
    position: tuple[float, float, float]
    layer: str
    window: tuple[int, int] | None = None


@dataclass(frozen=True)
class ViewerCamera:
    """A perspective camera looking from ``position`` at ``target`` (m, world; z up) with a
    vertical field of view ``fov_deg`` (degrees). ``bounds`` ``(lo, hi)`` (m, world) is what
    the whole scene spans over time (the robot's reach along the plan included): the page
    keeps the view direction and refits the distance to it and the bodies shown, for the
    canvas it has."""

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float = 40.0
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


@dataclass(frozen=True, eq=False)
class ViewerScene:
    """Everything the page draws.

    Attributes:
        title: the page title.
        meshes: shared meshes.
        bodies: every body.
        times: ``(s,)`` float, seconds, non-decreasing.
        tracks: ``(k, s, 4, 4)`` float world poses of the moving frames.
        track_names: ``k`` names.
        keyposes: the key poses in time order.
        actions: ``(name, first sample, last sample)`` per action.
        lines: line sets (TCP path, grasp glyphs).
        labels: text labels.
        camera: the initial camera.
        table_z: table height (m) or None.
        layers_on: the layers shown when the page opens.
    """

    title: str
    meshes: tuple[ViewerMesh, ...]
    bodies: tuple[ViewerBody, ...]
    times: np.ndarray
    tracks: np.ndarray
    track_names: tuple[str, ...]
    keyposes: tuple[ViewerKeyPose, ...]
    actions: tuple[tuple[str, int, int], ...]
    lines: tuple[ViewerLines, ...] = ()
    labels: tuple[ViewerLabel, ...] = ()
    camera: ViewerCamera = field(
        default_factory=lambda: ViewerCamera((1.6, -1.2, 1.1), (0.4, 0, 0.1))
    )
    table_z: float | None = 0.0
    layers_on: tuple[str, ...] = DEFAULT_LAYERS

    def body_names(self) -> list[str]:
        """Names of every body, in drawing order."""
        return [b.name for b in self.bodies]

    def pose(self, body: str, sample: int) -> np.ndarray:
        """``(4, 4)`` world pose of ``body`` at ``sample``."""
        b = next(x for x in self.bodies if x.name == body)
        if b.track < 0:
            return np.array(b.T_track_body)
        return self.tracks[b.track, sample] @ b.T_track_body


# ---------------------------------------------------------------------------------------------
# time sampling
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _Samples:
    """The samples of one action: times (s, from the action's start), arm ``Q`` ``(s, n)``,
    jaw ``W`` ``(s,)``, transfer index ``(s,)`` (-1 not holding), key pose index ``(s,)``."""

    t: np.ndarray
    Q: np.ndarray
    W: np.ndarray
    transfer: np.ndarray
    keypose: np.ndarray


def _transfer_runs(holding) -> np.ndarray:
    h = np.asarray(holding, dtype=bool)
    starts = h & ~np.concatenate([[False], h[:-1]])
    return np.where(h, np.cumsum(starts) - 1, -1).astype(np.int64)


def _waypoints(action) -> tuple[np.ndarray, ...]:
    """``(t, Q, W, transfer, keypose)`` of an action's waypoints (its key poses without a
    trajectory, one :data:`KEYPOSE_STEP_S` apart; a trajectory without times is spaced by
    its joint motion)."""
    tr = action.trajectory
    if tr is None:
        keys = action.keyposes
        Q = np.array([k.q for k in keys], dtype=np.float64)
        W = np.array([k.gripper_width for k in keys], dtype=np.float64)
        transfer = _transfer_runs([k.holding for k in keys])
        t = KEYPOSE_STEP_S * np.arange(len(keys), dtype=np.float64)
        return t, Q, W, transfer, np.arange(len(keys), dtype=np.int64)
    Q = np.array(tr.q, dtype=np.float64)
    W = np.array(tr.gripper_width, dtype=np.float64)
    if tr.times is not None:
        t = np.array(tr.times, dtype=np.float64)
    else:  # untimed: 1 rad or 5 cm of jaw per second, at least 0.2 s a step
        step = np.maximum(np.abs(np.diff(Q, axis=0)).max(axis=1), 20.0 * np.abs(np.diff(W)))
        t = np.concatenate([[0.0], np.cumsum(np.maximum(step, 0.2))])
    t = np.maximum.accumulate(t - t[0])
    return (
        t,
        Q,
        W,
        np.array(tr.transfer, dtype=np.int64),
        np.array(tr.keypose, dtype=np.int64),
    )


def _sample(action, fps: float) -> _Samples:
    t_w, Q_w, W_w, tr_w, kp_w = _waypoints(action)
    grid = np.arange(0.0, t_w[-1], 1.0 / fps) if t_w[-1] > 0 else np.zeros(0)
    key_rows = np.flatnonzero(kp_w >= 0)
    # samples: the grid, plus every key pose waypoint exactly (its row index kept)
    t_all = np.concatenate([grid, t_w[key_rows], [t_w[-1]]])
    row = np.concatenate([np.full(len(grid), -1), key_rows, [len(t_w) - 1]])
    order = np.lexsort((row, t_all))
    t_all, row = t_all[order], row[order]
    # drop grid samples closer than a tenth of a frame to an exact one
    exact_t = t_all[row >= 0]
    near = np.min(np.abs(t_all[:, None] - exact_t[None, :]), axis=1) < 0.1 / fps
    keep = (row >= 0) | ~near
    t_all, row = t_all[keep], row[keep]
    # drop repeated exact rows (the last waypoint is often a key pose too)
    _, first = np.unique(np.where(row >= 0, row, -1 - np.arange(len(row))), return_index=True)
    keep = np.sort(first)
    t_all, row = t_all[keep], row[keep]

    n = len(t_all)
    Q = np.empty((n, Q_w.shape[1]))
    W = np.empty(n)
    transfer = np.empty(n, dtype=np.int64)
    keypose = np.full(n, -1, dtype=np.int64)
    for s in range(n):
        if row[s] >= 0:
            i, f = int(row[s]), 0.0
        else:
            i = int(np.clip(np.searchsorted(t_w, t_all[s], side="right") - 1, 0, len(t_w) - 2))
            dt = t_w[i + 1] - t_w[i]
            f = 0.0 if dt <= 0 else float(np.clip((t_all[s] - t_w[i]) / dt, 0.0, 1.0))
        j = min(i + 1, len(t_w) - 1)
        Q[s] = Q_w[i] + f * (Q_w[j] - Q_w[i])
        W[s] = W_w[i] + f * (W_w[j] - W_w[i])
        transfer[s] = tr_w[i] if (f == 0.0 or tr_w[i] == tr_w[j]) else -1
        if row[s] >= 0:
            keypose[s] = kp_w[i]
    return _Samples(t_all, Q, W, transfer, keypose)


# ---------------------------------------------------------------------------------------------
# the robot
# ---------------------------------------------------------------------------------------------
class _RobotGeometry:
    """The plan's robot: pinocchio kinematics from the validator's model, the URDF's visual
    meshes and the collision geometry, with one track per joint frame (and per sliding
    finger of a gripper not in the URDF)."""

    def __init__(self, spec, base_dir: Path | None) -> None:
        import pinocchio as pin

        from tamp.checks.validate.robot import load_plan_robot
        from tamp.formats import example_robot_data_share, resolve_reference

        self.robot = robot = load_plan_robot(spec, base_dir)
        self.T_world_base = np.array(spec.base_pose, dtype=np.float64)
        model = robot.model
        self.model = model
        urdf = resolve_reference(spec.urdf, base_dir) if spec.urdf else None
        share = example_robot_data_share()
        self.visual = None
        if urdf is not None:
            pkg = [str(p) for p in (share.parent if share else None, urdf.parent.parent) if p]
            pkg.append(str(urdf.parent.parent.parent))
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
        import pinocchio as pin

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


# ---------------------------------------------------------------------------------------------
# building
# ---------------------------------------------------------------------------------------------
class _Builder:
    def __init__(self) -> None:
        self.meshes: list[ViewerMesh] = []
        self.bodies: list[ViewerBody] = []
        self._mesh_ids: dict[tuple, int] = {}

    def mesh(self, key: tuple, name: str, V: np.ndarray, F: np.ndarray) -> int:
        if key not in self._mesh_ids:
            self._mesh_ids[key] = len(self.meshes)
            self.meshes.append(
                ViewerMesh(name, np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64))
            )
        return self._mesh_ids[key]

    def body(self, **kw) -> None:
        kw["T_track_body"] = np.asarray(kw.get("T_track_body", np.eye(4)), dtype=np.float64)
        self.bodies.append(ViewerBody(**kw))


def _robot_bodies(b: _Builder, rg: _RobotGeometry, track_of: dict) -> None:
    """Visual and collision bodies of the robot (``track_of``: joint id or ``("finger",
    gid)`` -> track index)."""
    robot = rg.robot
    gos = robot.geom_model.geometryObjects
    for gid, go in enumerate(gos):
        mesh = coal_mesh(go.geometry, np.asarray(go.meshScale))
        if mesh is None:
            continue
        link = robot.geom_links[gid]
        hand = bool(robot.geom_hand[gid])
        m = b.mesh(("collision", gid), f"collision/{go.name}", *mesh)
        if gid in rg.finger_ids:
            track, T = track_of[("finger", gid)], np.eye(4)
        elif int(go.parentJoint) == 0:
            track, T = -1, rg.T_world_base @ go.placement.homogeneous
        else:
            track, T = track_of[int(go.parentJoint)], go.placement.homogeneous
        b.body(
            name=f"collision/{go.name}",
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
                name=f"robot/{go.name}",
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
            name=f"robot/{go.name}",
            kind="hand" if hand else "robot",
            layer="visual",
            mesh=m,
            color=_HAND if hand else _ROBOT,
            opacity=1.0,
            track=track,
            T_track_body=T,
        )


#: Elevation range (degrees above the horizon) of a key pose's view direction.
KEY_VIEW_ELEVATION_DEG = (25.0, 70.0)
#: The default view direction (world, towards the camera): from the front right, above.
DEFAULT_VIEW = (1.0, -0.75, 0.8)


def key_view_direction(
    T_world_tcp: np.ndarray, jaw_axis: np.ndarray, base_xy: np.ndarray
) -> tuple[float, float, float]:
    """The direction (unit, world, from the hand towards the camera) to look at a grasp from:
    across the jaw (along the normal of the plane of the approach and closing axes, so both
    fingers and what is between them show), leaning towards the fingertips (the hand behind
    the object, not in front of it), on the upper side, else the side away from the robot's
    base (the arm behind the hand); its elevation clamped to :data:`KEY_VIEW_ELEVATION_DEG`.

    Args:
        T_world_tcp: ``(4, 4)`` the TCP (its z axis the approach axis).
        jaw_axis: ``(3,)`` the closing direction in the TCP frame.
        base_xy: ``(2,)`` the robot base's position (m, world).
    """
    R = np.asarray(T_world_tcp, dtype=np.float64)[:3, :3]
    approach = R[:, 2]
    n = np.cross(approach, R @ np.asarray(jaw_axis, dtype=np.float64))
    n /= max(float(np.linalg.norm(n)), 1e-12)
    outward = np.r_[np.asarray(T_world_tcp)[:2, 3] - np.asarray(base_xy, dtype=np.float64), 0.0]
    outward /= max(float(np.linalg.norm(outward)), 1e-12)
    default = np.array(DEFAULT_VIEW) / np.linalg.norm(DEFAULT_VIEW)
    if float(n @ (np.array([0.0, 0.0, 1.0]) + 0.5 * outward + 0.2 * default)) < 0:
        n = -n  # the side above first (a camera below the table sees nothing), then outward
    d = n + 0.4 * approach
    horizontal = np.r_[d[:2], 0.0]
    if np.linalg.norm(horizontal) < 1e-6:
        horizontal = np.r_[default[:2], 0.0]
    horizontal /= np.linalg.norm(horizontal)
    el = np.degrees(np.arcsin(np.clip(d[2] / np.linalg.norm(d), -1.0, 1.0)))
    el = np.radians(np.clip(el, *KEY_VIEW_ELEVATION_DEG))
    v = horizontal * np.cos(el) + np.array([0.0, 0.0, np.sin(el)])
    return tuple(float(x) for x in v)


def fit_camera(points: np.ndarray, fov_deg: float = 40.0) -> ViewerCamera:
    """A camera from the front right, above, that sees ``points`` ``(n, 3)`` (their bounding
    sphere fits the vertical field of view; the page refits it to its canvas)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    target = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 0.2)
    direction = np.array(DEFAULT_VIEW)
    direction /= np.linalg.norm(direction)
    dist = radius / np.sin(np.radians(fov_deg) / 2.0)
    pos = target + dist * direction
    return ViewerCamera(
        tuple(float(v) for v in pos),
        tuple(float(v) for v in target),
        fov_deg,
        (tuple(float(v) for v in lo), tuple(float(v) for v in hi)),
    )


def scene_from_plan(
    plan,
    base_dir: str | os.PathLike | None = None,
    title: str = "",
    fps: float = FPS,
    overlays: bool = True,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    spots: tuple[tuple[float, float], ...] = (),
) -> ViewerScene:
    """The viewer scene of a parsed plan (:class:`~tamp.formats.PlanFile`).

    Args:
        plan: the plan.
        base_dir: the folder relative references of the plan are relative to.
        title: page title (default: the actions).
        fps: animation samples per second of plan time.
        overlays: add the grasp and placement layers (:mod:`tamp.tools.view.overlays`; plans the
            objects' grasps and placements, or reads them from the result cache).
        cache_dir, use_cache: the result cache.
        spots: regrasp spots ``(x, y)`` (m, world) to mark on the table.

    Raises:
        InputError: the plan's robot cannot be loaded (URDF, frames, joints).
    """
    if not fps > 0:
        raise InputError(f"--fps must be > 0, got {fps}")
    base = None if base_dir is None else Path(base_dir)
    rg = _RobotGeometry(plan.robot, base)
    b = _Builder()

    # time line: one block of samples per action, a pause between two
    blocks: list[_Samples] = []
    offsets: list[float] = []
    t0 = 0.0
    for a in plan.actions:
        smp = _sample(a, fps)
        offsets.append(t0)
        blocks.append(smp)
        t0 += float(smp.t[-1]) + ACTION_PAUSE_S
    if not blocks:  # a scene without actions: the robot at home, one sample
        home = np.array(plan.robot.home or np.zeros(len(plan.robot.joint_names)), dtype=float)
        w = float(plan.robot.gripper.max_width)
        blocks = [_Samples(np.zeros(1), home[None], np.array([w]), np.array([-1]), np.array([-1]))]
        offsets = [0.0]
    times = np.concatenate([blk.t + off for blk, off in zip(blocks, offsets, strict=True)])
    Q = np.concatenate([blk.Q for blk in blocks])
    W = np.concatenate([blk.W for blk in blocks])
    s_total = len(times)
    starts = np.cumsum([0] + [len(blk.t) for blk in blocks])

    joints, fingers, tcp = rg.frames(Q, W)
    track_names: list[str] = []
    tracks: list[np.ndarray] = []
    track_of: dict = {}
    for j, T in joints.items():
        track_of[j] = len(tracks)
        track_names.append(f"joint/{rg.model.names[j]}")
        tracks.append(T)
    for gid, T in fingers.items():
        track_of[("finger", gid)] = len(tracks)
        track_names.append(f"finger/{rg.robot.geom_model.geometryObjects[gid].name}")
        tracks.append(T)
    _robot_bodies(b, rg, track_of)

    # objects: start poses, moved by their actions, held objects following the TCP
    names = list(plan.objects)
    current = {n: np.array(o.start_pose, dtype=np.float64) for n, o in plan.objects.items()}
    obj_tracks = {n: np.empty((s_total, 4, 4)) for n in names}
    keyposes: list[ViewerKeyPose] = []
    actions: list[tuple[str, int, int]] = []
    jaw_axis = np.array(plan.robot.gripper.jaw_axis, dtype=np.float64)
    for ai, a in enumerate(plan.actions):
        s0, s1 = int(starts[ai]), int(starts[ai + 1])
        smp = blocks[ai]
        T_tcp_object = [np.linalg.inv(np.array(g.grasp, dtype=np.float64)) for g in a.grasps]
        for s in range(s0, s1):
            k = int(smp.transfer[s - s0])
            if k >= 0 and k < len(T_tcp_object):
                current[a.object] = tcp[s] @ T_tcp_object[k]
            for n in names:
                obj_tracks[n][s] = current[n]
        for s in range(s0, s1):
            k = int(smp.keypose[s - s0])
            if k >= 0:
                kp = a.keyposes[k]
                keyposes.append(
                    ViewerKeyPose(
                        sample=s,
                        time=float(times[s]),
                        action=ai,
                        index=k,
                        kind=kp.kind,
                        node=kp.node,
                        grasp=kp.grasp,
                        label=keypose_caption(
                            kp.kind, a.object, kp.node, kp.grasp, kp.gripper_width
                        ),
                        object=a.object,
                        view=key_view_direction(tcp[s], jaw_axis, rg.T_world_base[:2, 3]),
                    )
                )
        actions.append((a.name, s0, s1 - 1))
    if not plan.actions:
        for n in names:
            obj_tracks[n][:] = current[n]
    for n in names:
        track_of[("object", n)] = len(tracks)
        track_names.append(f"object/{n}")
        tracks.append(obj_tracks[n])

    for i, (n, o) in enumerate(plan.objects.items()):
        V, F = o.geometry.arrays()
        m = b.mesh(("object", n), f"object/{n}", V, F)
        color = OBJECT_COLORS[i % len(OBJECT_COLORS)]
        b.body(
            name=f"object/{n}",
            kind="object",
            layer="world",
            mesh=m,
            color=color,
            opacity=1.0,
            track=track_of[("object", n)],
        )
        if o.goal_pose is not None:
            b.body(
                name=f"goal/{n}",
                kind="ghost",
                layer="goals",
                mesh=m,
                color=color,
                opacity=0.22,
                track=-1,
                T_track_body=np.array(o.goal_pose, dtype=np.float64),
            )
    for o in plan.world.obstacles:
        V, F = o.geometry.arrays()
        m = b.mesh(("obstacle", o.name), f"obstacle/{o.name}", V, F)
        b.body(
            name=f"obstacle/{o.name}",
            kind="obstacle",
            layer="world",
            mesh=m,
            color=_OBSTACLE,
            opacity=1.0,
            track=-1,
            T_track_body=np.array(o.pose, dtype=np.float64),
        )

    # what the camera and the table must cover: objects (start and goal), obstacles, the TCP
    pts = [tcp[:, :3, 3], rg.T_world_base[None, :3, 3]] + [T[:, :3, 3] for T in tracks]
    for o in plan.objects.values():
        V, _ = o.geometry.arrays()
        for T in (o.start_pose, o.goal_pose):
            if T is not None:
                pts.append(transform_points(np.array(T), V))
    for o in plan.world.obstacles:
        pts.append(transform_points(np.array(o.pose), o.geometry.arrays()[0]))
    allpts = np.concatenate(pts)
    table_z = plan.world.table_z
    if table_z is not None:
        lo, hi = allpts.min(axis=0) - 0.15, allpts.max(axis=0) + 0.15
        half = np.array([(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.005])
        V, F = box_mesh(half)
        T = np.eye(4)
        T[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, table_z - 0.005]
        b.body(
            name="table",
            kind="table",
            layer="world",
            mesh=b.mesh(("table",), "table", V, F),
            color=_TABLE,
            opacity=1.0,
            track=-1,
            T_track_body=T,
        )

    # the planned TCP path of the current action
    lines: list[ViewerLines] = []
    for ai, (_, s0, s1) in enumerate(actions):
        P = tcp[s0 : s1 + 1, :3, 3]
        if len(P) >= 2:
            lines.append(
                ViewerLines(
                    f"tcp path {ai + 1}", "path", np.stack([P[:-1], P[1:]], axis=1), _PATH, (s0, s1)
                )
            )
    labels: list[ViewerLabel] = []
    for kp in keyposes:
        if kp.kind == "place" and parse_node(kp.node):
            a = plan.actions[kp.action]
            T = obj_tracks[a.object][kp.sample]
            labels.append(
                ViewerLabel(
                    node_text(kp.node),
                    tuple(float(v) for v in T[:3, 3] + [0.0, 0.0, 0.08]),
                    "placements",
                    actions[kp.action][1:],
                )
            )
    for j, (x, y) in enumerate(spots):
        z = 0.0 if table_z is None else table_z
        labels.append(
            ViewerLabel(f"regrasp spot {j}", (float(x), float(y), z + 0.01), "placements")
        )
        ring = np.linspace(0.0, 2.0 * np.pi, 33)
        P = np.stack([x + 0.04 * np.cos(ring), y + 0.04 * np.sin(ring), np.full(33, z + 0.001)], 1)
        lines.append(
            ViewerLines(f"spot {j}", "placements", np.stack([P[:-1], P[1:]], 1), (0.3, 0.3, 0.3))
        )
    if overlays and plan.actions:
        from tamp.tools.view.overlays import plan_overlays

        more, ghosts, more_labels = plan_overlays(
            plan, obj_tracks, keyposes, actions, base, cache_dir, use_cache
        )
        lines += more
        labels += more_labels
        colors = {n: OBJECT_COLORS[i % len(OBJECT_COLORS)] for i, n in enumerate(plan.objects)}
        for obj, T, window, chosen, tag in ghosts:
            b.body(
                name=f"placement/{obj}/{tag}@{window[0]}",
                kind="ghost",
                layer="placements",
                mesh=b._mesh_ids[("object", obj)],
                color=colors[obj],
                opacity=0.55 if chosen else 0.3,
                track=-1,
                T_track_body=T,
                window=window,
            )

    return ViewerScene(
        title=title or "; ".join(a.name for a in plan.actions) or "scene",
        meshes=tuple(b.meshes),
        bodies=tuple(b.bodies),
        times=times,
        tracks=np.stack(tracks) if tracks else np.zeros((0, s_total, 4, 4)),
        track_names=tuple(track_names),
        keyposes=tuple(keyposes),
        actions=tuple(actions),
        lines=tuple(lines),
        labels=tuple(labels),
        camera=fit_camera(allpts),
        table_z=table_z,
    )


def scene_from_plan_file(
    path: str | os.PathLike,
    fps: float = FPS,
    title: str = "",
    overlays: bool = True,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> ViewerScene:
    """The viewer scene of a plan file (checked against the plan format).

    Raises:
        InputError: missing file, not JSON, not a plan, or a plan that does not parse.
    """
    from tamp.core.plan_io import read_plan
    from tamp.formats import parse_plan

    p = Path(path)
    data = read_plan(p)
    plan = parse_plan(data, str(p))
    return scene_from_plan(
        plan,
        p.parent,
        title=title or (f"{p.parent.name}/{p.name}" if p.parent.name else p.name),
        fps=fps,
        overlays=overlays,
        cache_dir=cache_dir,
        use_cache=use_cache,
    )


def scene_from_scene_file(
    path: str | os.PathLike,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> ViewerScene:
    """The viewer scene of a scene file before planning: the robot at home, the objects at
    their starts, their goals as ghosts, the regrasp spots marked.

    Raises:
        InputError: the scene file does not load (names the file and the problem).
    """
    from tamp.core.plan_io import world_json
    from tamp.core.scene import load_scene
    from tamp.core.world import build_world
    from tamp.formats import parse_plan

    scene = load_scene(path)
    world = build_world(scene, cache_dir=cache_dir, use_cache=use_cache)
    data = world_json(world)
    data["actions"] = []
    plan = parse_plan(data, str(path))
    spots = tuple((float(r.xy[0]), float(r.xy[1])) for r in scene.regrasp)
    return scene_from_plan(plan, None, title=Path(path).name, spots=spots, overlays=False)
