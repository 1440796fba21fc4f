"""The viewer's scene: every body of a plan (robot links, gripper, table, obstacles, objects)
with its mesh, colour and pose at every time sample, built once from the plan file and shared
by the live viewer and the self-contained HTML file.

Time: see :mod:`tamp.tools.view.timeline` (each action's trajectory sampled at ``fps`` frames
per second, plus one sample exactly at every key pose).

Poses: every moving body follows a *track*, an ``(s, 4, 4)`` sequence of world poses
(``T_world_frame``) — one per robot joint frame, per gripper finger not in the URDF and per
object — and sits at a fixed offset ``T_track_body`` from it. The held object follows the TCP
(``T_world_object = T_world_tcp @ inv(T_object_tcp)``, the grasp of the transfer); a released
object stays where it was released.

Several arms (a plan with ``arms``): every arm's bodies and tracks are named after it
(``left/robot/panda_link3``, ``left/collision/...``, ``left/joint/panda_joint2``, its TCP
``left/tcp``), each arm moves along its own trajectory on the plan's one time base
(:func:`~tamp.tools.view.timeline.arms_timeline`), the object follows the hand that holds it (at
a handover, where both hold, the one that held it first until it lets go), and every key pose
is captioned with its arm (``left: approach puzzle_l ...``) and framed with that arm's hand.

Geometry: the robot's visual meshes and collision geometry (:mod:`tamp.tools.view.robot`), the
gripper parts of a gripper not in the URDF, and the objects and obstacles from the plan's own
geometry. What a scene holds is defined in :mod:`tamp.tools.view.model`.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from tamp.core.plan_io import read_plan, world_json
from tamp.core.scene import load_scene
from tamp.core.world import build_world
from tamp.formats import PlanFile, parse_plan
from tamp.tools.captions import keypose_caption, node_text, parse_node
from tamp.tools.view.camera import fit_camera, key_view_direction
from tamp.tools.view.geometry import box_mesh, transform_points
from tamp.tools.view.model import (
    OBJECT_COLORS,
    SceneBuilder,
    ViewerKeyPose,
    ViewerLabel,
    ViewerLines,
    ViewerScene,
    point3,
)
from tamp.tools.view.overlays import plan_overlays
from tamp.tools.view.robot import RobotGeometry, robot_bodies
from tamp.tools.view.timeline import FPS, ArmsTimeline, Timeline, arms_timeline, plan_timeline

__all__ = ["scene_from_plan", "scene_from_plan_file", "scene_from_scene_file"]

_OBSTACLE = (0.62, 0.46, 0.34)
_TABLE = (0.86, 0.85, 0.80)
_PATH = (0.10, 0.10, 0.10)
#: A handover node of a plan of several arms: ``h0:left-right`` (handover 0, left to right).
_HANDOVER = re.compile(r"(h\d+):(.+)-(.+)")


def scene_from_plan(
    plan: PlanFile,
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
    if plan.arms is not None:
        return _scene_of_arms(plan, base, title, fps, overlays, cache_dir, use_cache, spots)
    rg = RobotGeometry(plan.robot, base)
    b = SceneBuilder()
    line = plan_timeline(plan, fps)
    tracks = _Tracks()
    tcp = _robot_tracks(tracks, rg, line)
    robot_bodies(b, rg, tracks.index)
    obj_tracks, keyposes, actions = _object_motion(plan, line, tcp, rg)
    for n in plan.objects:
        tracks.add(("object", n), f"object/{n}", obj_tracks[n])
    _world_bodies(b, plan, tracks.index)
    allpts = _scene_points(plan, [tcp], [rg.T_world_base], tracks.poses)
    table_z = plan.world.table_z
    if table_z is not None:
        _table_body(b, allpts, table_z)
    lines = _path_lines(tcp, actions)
    labels = _placement_labels(plan, keyposes, obj_tracks, actions)
    _mark_spots(spots, table_z, lines, labels)
    if overlays and plan.actions:
        _add_overlays(
            b, plan, obj_tracks, keyposes, actions, base, cache_dir, use_cache, lines, labels
        )
    return ViewerScene(
        title=title or "; ".join(a.name for a in plan.actions) or "scene",
        meshes=tuple(b.meshes),
        bodies=tuple(b.bodies),
        times=line.times,
        tracks=np.stack(tracks.poses) if tracks.poses else np.zeros((0, len(line.times), 4, 4)),
        track_names=tuple(tracks.names),
        keyposes=tuple(keyposes),
        actions=tuple(actions),
        lines=tuple(lines),
        labels=tuple(labels),
        camera=fit_camera(allpts),
        table_z=table_z,
    )


def _scene_of_arms(
    plan: PlanFile,
    base: Path | None,
    title: str,
    fps: float,
    overlays: bool,
    cache_dir,
    use_cache: bool,
    spots: tuple[tuple[float, float], ...],
) -> ViewerScene:
    """The viewer scene of a plan of several arms (``plan.arms``; the arguments are
    :func:`scene_from_plan`'s): every arm's bodies and tracks named after it (``left/robot/...``,
    ``left/joint/...``, its TCP ``left/tcp``), each arm on its own trajectory on the plan's one
    time base, the object following whichever hand holds it."""
    assert plan.arms is not None
    b = SceneBuilder()
    line = arms_timeline(plan, fps)
    tracks = _Tracks()
    rgs = {arm: RobotGeometry(spec, base) for arm, spec in plan.arms.items()}
    tcps: dict[str, np.ndarray] = {}
    for arm, rg in rgs.items():
        track_of: dict = {}
        joints, fingers, tcps[arm] = rg.frames(line.Q[arm], line.W[arm])
        for j, T in joints.items():
            tracks.add((arm, j), f"{arm}/joint/{rg.model.names[j]}", T)
            track_of[j] = tracks.index[(arm, j)]
        for gid, T in fingers.items():
            name = rg.robot.geom_model.geometryObjects[gid].name
            tracks.add((arm, "finger", gid), f"{arm}/finger/{name}", T)
            track_of[("finger", gid)] = tracks.index[(arm, "finger", gid)]
        tracks.add((arm, "tcp"), f"{arm}/tcp", tcps[arm])
        robot_bodies(b, rg, track_of, prefix=f"{arm}/")
    obj_tracks, keyposes, actions = _arms_object_motion(plan, line, tcps, rgs)
    for n in plan.objects:
        tracks.add(("object", n), f"object/{n}", obj_tracks[n])
    _world_bodies(b, plan, tracks.index)
    allpts = _scene_points(
        plan, list(tcps.values()), [rg.T_world_base for rg in rgs.values()], tracks.poses
    )
    table_z = plan.world.table_z
    if table_z is not None:
        _table_body(b, allpts, table_z)
    lines: list[ViewerLines] = []
    for arm, tcp in tcps.items():
        lines += _path_lines(tcp, actions, f"{arm} ")
    labels = _placement_labels(plan, keyposes, obj_tracks, actions)
    _mark_spots(spots, table_z, lines, labels)
    grippers = {spec.gripper.name for spec in plan.arms.values()}
    if overlays and plan.actions and len(grippers) > 1:
        warnings.warn(
            "no grasp or placement layer: the arms have different grippers "
            f"({', '.join(sorted(grippers))})",
            stacklevel=3,
        )
    elif overlays and plan.actions:
        _add_overlays(
            b, plan, obj_tracks, keyposes, actions, base, cache_dir, use_cache, lines, labels
        )
    return ViewerScene(
        title=title or "; ".join(a.name for a in plan.actions) or "scene",
        meshes=tuple(b.meshes),
        bodies=tuple(b.bodies),
        times=line.times,
        tracks=np.stack(tracks.poses),
        track_names=tuple(tracks.names),
        keyposes=tuple(keyposes),
        actions=tuple(actions),
        lines=tuple(lines),
        labels=tuple(labels),
        camera=fit_camera(allpts),
        table_z=table_z,
    )


def _arms_object_motion(
    plan, line: ArmsTimeline, tcps: dict[str, np.ndarray], rgs: dict[str, RobotGeometry]
) -> tuple[dict[str, np.ndarray], list[ViewerKeyPose], list[tuple[str, int, int]]]:
    """:func:`_object_motion` of a plan of several arms: a held object follows the hand that
    holds it (at a handover, where both hold, the hand that held it first, until it lets go);
    every key pose captioned with its arm (``left: approach ...``), seen across its arm's jaw
    and clear of the other arms."""
    s_total = len(line.times)
    names = list(plan.objects)
    current = {n: np.array(o.start_pose, dtype=np.float64) for n, o in plan.objects.items()}
    obj_tracks = {n: np.empty((s_total, 4, 4)) for n in names}
    actions: list[tuple[str, int, int]] = []
    for ai, a in enumerate(plan.actions):
        s0, s1 = int(line.starts[ai]), int(line.starts[ai + 1])
        T_tcp_object = [np.linalg.inv(np.array(g.grasp, dtype=np.float64)) for g in a.grasps]
        holder: str | None = None
        for s in range(s0, s1):
            holders = [arm for arm in line.arms if 0 <= line.transfer[arm][s] < len(T_tcp_object)]
            holder = holder if holder in holders else (holders[0] if holders else None)
            if holder is not None:
                k = int(line.transfer[holder][s])
                current[a.object] = tcps[holder][s] @ T_tcp_object[k]
            for n in names:
                obj_tracks[n][s] = current[n]
        actions.append((a.name, s0, s1 - 1))
    if not plan.actions:
        for n in names:
            obj_tracks[n][:] = current[n]
    keyposes = []
    for s, ai, k in line.keys:
        a = plan.actions[ai]
        arm = a.keyposes[k].arm or line.arms[0]
        jaw_axis = np.array(plan.arms[arm].gripper.jaw_axis, dtype=np.float64)
        kp = _keypose(a, ai, k, s, float(line.times[s]), tcps[arm][s], jaw_axis, rgs[arm])
        others = np.array([rg.T_world_base[:2, 3] for o, rg in rgs.items() if o != arm])
        view = key_view_direction(tcps[arm][s], jaw_axis, rgs[arm].T_world_base[:2, 3], others)
        keyposes.append(replace(kp, label=_arm_caption(a, k, arm), arm=arm, view=view))
    return obj_tracks, keyposes, actions


def _arm_caption(a, k: int, arm: str) -> str:
    """The caption of key pose ``k`` of action ``a``, moving ``arm``: ``left: approach ...``; a
    handover says who hands the object to whom."""
    kp = a.keyposes[k]
    text = keypose_caption(kp.kind, a.object, kp.node, kp.grasp, kp.gripper_width)
    m = _HANDOVER.fullmatch(kp.node)
    if m is not None:
        giver, taker = m.group(2), m.group(3)
        if kp.kind == "handover" and arm == giver:
            text = f"hand {a.object} over to {taker} (handover {m.group(1)})"
        elif kp.kind == "handover":
            jaw = f"jaw {1000 * kp.gripper_width:.0f} mm"
            text = f"take {a.object} from {giver} at grasp {kp.grasp} ({jaw})"
        else:
            text = text.replace(f"the {kp.node}", f"handover {m.group(1)}")
    return f"{arm}: {text}"


class _Tracks:
    """The pose tracks of a scene as they are added: names, ``(s, 4, 4)`` world poses, and the
    index of each by its key (a joint id, ``("finger", gid)`` or ``("object", name)``)."""

    def __init__(self) -> None:
        self.names: list[str] = []
        self.poses: list[np.ndarray] = []
        self.index: dict = {}

    def add(self, key, name: str, T: np.ndarray) -> None:
        """Append the track ``name`` with poses ``T`` ``(s, 4, 4)`` under ``key``."""
        self.index[key] = len(self.poses)
        self.names.append(name)
        self.poses.append(T)


def _robot_tracks(tracks: _Tracks, rg: RobotGeometry, line: Timeline) -> np.ndarray:
    """Add a track per robot joint frame and per sliding finger; the TCP poses ``(s, 4, 4)``."""
    joints, fingers, tcp = rg.frames(line.Q, line.W)
    for j, T in joints.items():
        tracks.add(j, f"joint/{rg.model.names[j]}", T)
    for gid, T in fingers.items():
        tracks.add(("finger", gid), f"finger/{rg.robot.geom_model.geometryObjects[gid].name}", T)
    return tcp


def _object_motion(
    plan, line: Timeline, tcp: np.ndarray, rg: RobotGeometry
) -> tuple[dict[str, np.ndarray], list[ViewerKeyPose], list[tuple[str, int, int]]]:
    """The objects' poses ``(s, 4, 4)`` by name (at their starts, moved by their actions, a
    held object following the TCP, a released one staying where it was released), the key
    poses on the time line and ``(name, first sample, last sample)`` per action."""
    s_total = len(line.times)
    names = list(plan.objects)
    current = {n: np.array(o.start_pose, dtype=np.float64) for n, o in plan.objects.items()}
    obj_tracks = {n: np.empty((s_total, 4, 4)) for n in names}
    keyposes: list[ViewerKeyPose] = []
    actions: list[tuple[str, int, int]] = []
    jaw_axis = np.array(plan.robot.gripper.jaw_axis, dtype=np.float64)
    for ai, a in enumerate(plan.actions):
        s0, s1 = int(line.starts[ai]), int(line.starts[ai + 1])
        smp = line.blocks[ai]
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
                keyposes.append(_keypose(a, ai, k, s, float(line.times[s]), tcp[s], jaw_axis, rg))
        actions.append((a.name, s0, s1 - 1))
    if not plan.actions:
        for n in names:
            obj_tracks[n][:] = current[n]
    return obj_tracks, keyposes, actions


def _keypose(
    a, ai: int, k: int, s: int, time: float, T_world_tcp: np.ndarray, jaw_axis, rg: RobotGeometry
) -> ViewerKeyPose:
    """Key pose ``k`` of action ``a`` (number ``ai``) at sample ``s`` (plan time ``time``, s),
    captioned, with the direction to look at its grasp from."""
    kp = a.keyposes[k]
    return ViewerKeyPose(
        sample=s,
        time=time,
        action=ai,
        index=k,
        kind=kp.kind,
        node=kp.node,
        grasp=kp.grasp,
        label=keypose_caption(kp.kind, a.object, kp.node, kp.grasp, kp.gripper_width),
        object=a.object,
        view=key_view_direction(T_world_tcp, jaw_axis, rg.T_world_base[:2, 3]),
    )


def _world_bodies(b: SceneBuilder, plan, track_of: dict) -> None:
    """The objects on their tracks, their goals as ghosts, and the obstacles."""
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


def _scene_points(
    plan, tcps: list[np.ndarray], bases: list[np.ndarray], tracks: list[np.ndarray]
) -> np.ndarray:
    """What the camera and the table must cover ``(n, 3)``: every arm's TCP ``(s, 4, 4)``, base
    ``(4, 4)`` and tracks, the objects (start and goal) and the obstacles."""
    pts = [T[:, :3, 3] for T in tcps] + [B[None, :3, 3] for B in bases]
    pts += [T[:, :3, 3] for T in tracks]
    for o in plan.objects.values():
        V, _ = o.geometry.arrays()
        for T in (o.start_pose, o.goal_pose):
            if T is not None:
                pts.append(transform_points(np.array(T), V))
    for o in plan.world.obstacles:
        pts.append(transform_points(np.array(o.pose), o.geometry.arrays()[0]))
    return np.concatenate(pts)


def _table_body(b: SceneBuilder, allpts: np.ndarray, table_z: float) -> None:
    """The table at height ``table_z``, 15 cm beyond ``allpts`` on every side."""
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


def _path_lines(
    tcp: np.ndarray, actions: list[tuple[str, int, int]], prefix: str = ""
) -> list[ViewerLines]:
    """The planned TCP path of each action, shown while it runs (named ``{prefix}tcp path N``;
    an arm of several: only where it moves)."""
    lines: list[ViewerLines] = []
    for ai, (_, s0, s1) in enumerate(actions):
        P = tcp[s0 : s1 + 1, :3, 3]
        seg = np.stack([P[:-1], P[1:]], axis=1)
        if prefix:
            seg = seg[np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1) > 1e-9]
        if len(seg):
            lines.append(ViewerLines(f"{prefix}tcp path {ai + 1}", "path", seg, _PATH, (s0, s1)))
    return lines


def _placement_labels(plan, keyposes, obj_tracks, actions) -> list[ViewerLabel]:
    """A label above the object at every place key pose on a regrasp placement node."""
    labels: list[ViewerLabel] = []
    for kp in keyposes:
        if kp.kind == "place" and parse_node(kp.node):
            a = plan.actions[kp.action]
            T = obj_tracks[a.object][kp.sample]
            labels.append(
                ViewerLabel(
                    node_text(kp.node),
                    point3(T[:3, 3] + [0.0, 0.0, 0.08]),
                    "placements",
                    actions[kp.action][1:],
                )
            )
    return labels


def _mark_spots(spots, table_z: float | None, lines: list, labels: list) -> None:
    """A labelled ring on the table at every regrasp spot ``(x, y)`` (m, world)."""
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


def _add_overlays(
    b: SceneBuilder, plan, obj_tracks, keyposes, actions, base, cache_dir, use_cache,
    lines: list, labels: list,
) -> None:  # fmt: skip
    """The grasp and placement layers (:func:`~tamp.tools.view.overlays.plan_overlays`): their
    lines and labels, and the placement ghosts as bodies."""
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
            mesh=b.mesh_id(("object", obj)),
            color=colors[obj],
            opacity=0.55 if chosen else 0.3,
            track=-1,
            T_track_body=T,
            window=window,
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
    scene = load_scene(path)
    world = build_world(scene, cache_dir=cache_dir, use_cache=use_cache)
    data = world_json(world)
    data["actions"] = []
    plan = parse_plan(data, str(path))
    spots = tuple((float(r.xy[0]), float(r.xy[1])) for r in scene.regrasp)
    return scene_from_plan(plan, None, title=Path(path).name, spots=spots, overlays=False)
