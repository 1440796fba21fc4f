"""Plan files: the one place where plans (and the tiers' objects in them) become JSON, and
JSON becomes plans again.

A plan is a :class:`~tamp.core.plan.Plan`; :func:`plan_json` writes it as the file's JSON and
:func:`plan_from_json` reads it back into the same objects (:func:`load_plan` from a file).
The other functions here write the tiers' objects as their entries of a plan file (key poses,
trajectories, actions).

The format (:data:`~tamp.formats.PLAN_FORMAT`, ``"reorient-plan/6"``) is defined once, as
typed models, in :mod:`tamp.formats` (``tamp schema plan`` prints its JSON Schema). Layout
(poses row-major 4x4, metres, radians)::

    {
      "format": "reorient-plan/6",
      "robot": {"name", "urdf", "tcp_frame", "base_pose", "joint_names", "home", "config",
                "gripper": {"name", "in_urdf", "min_width", "max_width", "jaw_axis",
                            "finger_length", "pad_width", "flange_frame", "T_flange_tcp",
                            "max_width_speed" (optional, m/s of jaw width),
                            "parts": [{"name", "finger_sign", "T_tcp_part_closed",
                                       "geometry"}]}},
      "world": {"table_z": 0.0, "friction": mu,
                "obstacles": [{"name", "mesh", "pose", "scale", "geometry"}]},
      "objects": {"<name>": {"mesh", "start_pose", "goal_pose", "scale", "geometry"}},
      "actions": [
        {"name": "<action>", "object": "<name>", "regrasps": int,
         "path": [...], "grasp_ids": [...], "grasps": [{"grasp": 4x4, "width": m}],
         "keyposes": [{"kind", "q", "gripper_width", "object_pose", "tcp_pose", "holding",
                       "node", "grasp"}],
         "trajectory": {"q", "gripper_width", "holding", "transfer", "keypose", "times",
                        "segments"},      # added by the low level when motion is planned
         "timings": {...}}
      ]
    }

References are portable: ``robot.urdf`` is a package URL into example-robot-data
(``package://example-robot-data/robots/panda_description/urdf/panda.urdf``) or a path
relative to the plan file, and every ``mesh`` is a catalogue name or a path relative to the
plan file (:func:`write_plan` turns absolute paths into relative ones).

Every body's geometry is written into the plan (``geometry``: ``vertices`` in metres in the
body's frame, ``faces``), and so is the gripper (its parts and how the fingers move with the
jaw width), so that a checker rebuilds robot, gripper and objects from the file alone, with
code of its own. ``world.friction`` is the friction coefficient the plan assumes.

Objects moved by an action must end at their ``goal_pose``; the others stay at their
``start_pose`` (obstacles for the robot), whatever their ``goal_pose``.

``tamp reorient`` writes one action; ``tamp solve`` one per symbolic action, plus
``symbolic_plan`` (every action of the accepted task plan, bookkeeping included), ``pddl``
(``domain`` and ``problem`` texts of the task as solved, learned objects and facts included,
so that any PDDL tool can replay ``symbolic_plan``), ``learned``, ``rounds`` and ``timings``. For the
convenience of single-object readers the top level of a one-action plan also repeats
``keyposes``, ``regrasps`` and ``object``.
"""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from lowlevel.trajectory import ActionTrajectory, MotionSegment, Trajectory
from midlevel.dual_regrasp import DualPlan
from midlevel.keyposes import KeyPose
from tamp.core.arms_motion import ArmsTrajectory
from tamp.core.pddl import problem_pddl
from tamp.core.plan import (
    GripperDescription,
    GripperPart,
    Mesh,
    ObjectDescription,
    ObstacleDescription,
    Plan,
    PlanAction,
    PlanFact,
    RobotDescription,
    describe_gripper,
    describe_world,
)
from tamp.formats import (
    PLAN_FORMAT,
    check_plan_version,
    is_mesh_file,
    parse_plan,
    portable_reference,
)

if TYPE_CHECKING:  # pragma: no cover
    from lowlevel.robot import Robot
    from midlevel.gripper import Gripper
    from midlevel.regrasp_search import RegraspPlan
    from tamp.core.attachment import AttachmentResult, LearnedFact
    from tamp.core.solve import SolvedAction
    from tamp.core.world import World

__all__ = [
    "PLAN_FORMAT",
    # plans
    "plan_json",
    "plan_from_json",
    "write_plan",
    "read_plan",
    "load_plan",
    "portable_plan",
    "solved_plan",
    # the tiers' objects in a plan
    "keypose_json",
    "keypose_from_json",
    "trajectory_json",
    "trajectory_from_json",
    "action_json",
    "action_from_json",
    "learned_fact_json",
    # plans written piecewise (tests and checkers build plans this way)
    "world_json",
    "gripper_json",
    "mesh_json",
]


def _rows(T) -> list:
    return np.asarray(T, dtype=np.float64).tolist()


def _or_none(T) -> list | None:
    return None if T is None else _rows(T)


# --------------------------------------------------------------------------------------------
# bodies
# --------------------------------------------------------------------------------------------
def mesh_json(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """A plan ``geometry`` entry from ``vertices`` ``(n, 3)`` (m) and ``faces`` ``(m, 3)``."""
    return {
        "vertices": np.asarray(vertices, dtype=np.float64).tolist(),
        "faces": np.asarray(faces, dtype=np.int64).tolist(),
    }


def _mesh(data: Mapping) -> Mesh:
    return Mesh(data["vertices"], data["faces"])


def _gripper_json(g: GripperDescription) -> dict:
    return {
        "name": g.name,
        "in_urdf": g.in_urdf,
        "min_width": g.min_width,
        "max_width": g.max_width,
        "jaw_axis": g.jaw_axis.tolist(),
        "finger_length": g.finger_length,
        "pad_width": g.pad_width,
        "flange_frame": g.flange_frame,
        "T_flange_tcp": _or_none(g.T_flange_tcp),
        "max_width_speed": g.max_width_speed,
        "parts": [
            {
                "name": part.name,
                "finger_sign": part.finger_sign,
                "T_tcp_part_closed": _rows(part.T_tcp_part_closed),
                "geometry": mesh_json(part.geometry.vertices, part.geometry.faces),
            }
            for part in g.parts
        ],
    }


def _gripper(data: Mapping) -> GripperDescription:
    return GripperDescription(
        name=data["name"],
        in_urdf=data["in_urdf"],
        min_width=data["min_width"],
        max_width=data["max_width"],
        jaw_axis=data["jaw_axis"],
        finger_length=data["finger_length"],
        pad_width=data["pad_width"],
        flange_frame=data.get("flange_frame"),
        T_flange_tcp=data.get("T_flange_tcp"),
        max_width_speed=data.get("max_width_speed"),
        parts=tuple(
            GripperPart(
                p["name"], p.get("finger_sign", 0), p["T_tcp_part_closed"], _mesh(p["geometry"])
            )
            for p in data["parts"]
        ),  # fmt: skip
    )


def gripper_json(gripper: Gripper, robot: Robot) -> dict:
    """The plan's ``robot.gripper``: a :class:`~midlevel.gripper.Gripper` as mounted on
    ``robot`` (in its URDF when the robot has no separate tool)."""
    return _gripper_json(describe_gripper(gripper, robot))


def _robot_json(r: RobotDescription) -> dict:
    return {
        "name": r.name,
        "urdf": r.urdf,
        "tcp_frame": r.tcp_frame,
        "base_pose": _rows(r.T_world_base),
        "joint_names": list(r.joint_names),
        "home": None if r.q_home is None else r.q_home.tolist(),
        "gripper": _gripper_json(r.gripper),
        "config": r.config,
        "srdf": r.srdf,
        "disabled_collisions": sorted(sorted(p) for p in r.disabled_collisions),
    }


def _robot(data: Mapping) -> RobotDescription:
    return RobotDescription(
        name=data["name"],
        urdf=data.get("urdf"),
        tcp_frame=data["tcp_frame"],
        T_world_base=data["base_pose"],
        joint_names=data["joint_names"],
        q_home=data.get("home"),
        gripper=_gripper(data["gripper"]),
        config=data.get("config"),
        srdf=data.get("srdf"),
        disabled_collisions=frozenset(frozenset(p) for p in data.get("disabled_collisions", [])),
    )


def _obstacle_json(o: ObstacleDescription) -> dict:
    return {
        "name": o.name,
        "mesh": o.mesh,
        "pose": _rows(o.T_world_obstacle),
        "scale": o.scale,
        "geometry": mesh_json(o.geometry.vertices, o.geometry.faces),
    }


def _object_json(o: ObjectDescription) -> dict:
    return {
        "mesh": o.mesh,
        "start_pose": _rows(o.T_world_start),
        "goal_pose": _or_none(o.T_world_goal),
        "scale": o.scale,
        "geometry": mesh_json(o.geometry.vertices, o.geometry.faces),
        "goal_kind": o.goal_kind,
        "stability_margin": o.stability_margin,
    }


def _object(data: Mapping) -> ObjectDescription:
    return ObjectDescription(
        mesh=data["mesh"],
        T_world_start=data["start_pose"],
        T_world_goal=data.get("goal_pose"),
        scale=data.get("scale", 1.0),
        geometry=_mesh(data["geometry"]),
        goal_kind=data.get("goal_kind", "place"),
        stability_margin=data.get("stability_margin"),
    )


# --------------------------------------------------------------------------------------------
# key poses, trajectories, actions
# --------------------------------------------------------------------------------------------
def keypose_json(k: KeyPose) -> dict:
    """A key pose as its plan entry."""
    return {
        "kind": k.kind.value,
        "q": [float(v) for v in k.q],
        "gripper_width": k.gripper_width,
        "object_pose": k.T_world_object.tolist(),
        "tcp_pose": k.T_world_tcp.tolist(),
        "holding": k.holding,
        "node": k.node,
        "grasp": k.grasp_id,
        **({"arm": k.arm} if k.arm else {}),
    }


def keypose_from_json(data: Mapping) -> KeyPose:
    """The key pose of a plan entry."""
    return KeyPose(
        kind=data["kind"],
        q=data["q"],
        gripper_width=data["gripper_width"],
        T_world_object=data["object_pose"],
        T_world_tcp=data["tcp_pose"],
        holding=data["holding"],
        node=data.get("node", ""),
        grasp_id=data.get("grasp", -1),
        arm=data.get("arm") or "",
    )


def _segment_json(s: MotionSegment) -> dict:
    out = {
        "from": s.from_keypose,
        "to": s.to_keypose,
        "kind": str(s.kind),
        "start": s.start,
        "end": s.end,
        "planning_time_s": float(s.planning_time_s),
    }
    for key in ("method", "n_validity_checks"):
        if getattr(s, key) is not None:
            out[key] = getattr(s, key)
    for key in ("length_before_simplify", "length_after_simplify"):
        if getattr(s, key) is not None:
            out[key] = float(getattr(s, key))
    return out


def _segment(data: Mapping) -> MotionSegment:
    return MotionSegment(
        from_keypose=data["from"],
        to_keypose=data["to"],
        kind=data["kind"],
        start=data["start"],
        end=data["end"],
        planning_time_s=data.get("planning_time_s") or 0.0,
        method=data.get("method"),
        n_validity_checks=data.get("n_validity_checks"),
        length_before_simplify=data.get("length_before_simplify"),
        length_after_simplify=data.get("length_after_simplify"),
    )


def trajectory_json(trajectory: ActionTrajectory | Trajectory) -> dict:
    """An :class:`~lowlevel.trajectory.ActionTrajectory` as a plan action's ``trajectory``
    entry (a bare :class:`~lowlevel.trajectory.Trajectory`: its waypoints, widths, holding
    flags and times)."""
    if isinstance(trajectory, Trajectory):
        return {
            "waypoints": trajectory.waypoints.tolist(),
            "gripper_width": trajectory.gripper_width.tolist(),
            "holding": trajectory.holding.tolist(),
            "times": None if trajectory.times is None else trajectory.times.tolist(),
        }
    t = trajectory.trajectory
    return {
        "q": t.waypoints.tolist(),
        "gripper_width": t.gripper_width.tolist(),
        "holding": t.holding.tolist(),
        "transfer": trajectory.transfer.tolist(),
        "keypose": trajectory.keypose.tolist(),
        "times": None if t.times is None else t.times.tolist(),
        "segments": [_segment_json(s) for s in trajectory.segments],
    }


def trajectory_from_json(data: Mapping) -> ActionTrajectory:
    """The :class:`~lowlevel.trajectory.ActionTrajectory` of a plan action's ``trajectory``."""
    trajectory = Trajectory(
        np.asarray(data["q"], dtype=np.float64),
        np.asarray(data["gripper_width"], dtype=np.float64),
        np.asarray(data["holding"], dtype=bool),
        data.get("times"),
    )
    return ActionTrajectory(
        trajectory,
        data["transfer"],
        data["keypose"],
        tuple(_segment(s) for s in data["segments"]),
    )


def _action_json(a: PlanAction) -> dict:
    out = {
        "name": a.name,
        "object": a.object_name,
        "regrasps": a.regrasps,
        "path": list(a.path),
    }
    if a.grasp_ids is not None:
        out["grasp_ids"] = list(a.grasp_ids)
    grasps: list[dict] = [
        {"grasp": T.tolist(), "width": float(w)}
        for T, w in zip(a.grasps_in_object, a.grasp_widths, strict=True)
    ]
    if a.grasp_arms is not None:
        for entry, arm in zip(grasps, a.grasp_arms, strict=True):
            entry["arm"] = arm
    out["grasps"] = grasps
    out["keyposes"] = [keypose_json(k) for k in a.keyposes]
    if a.timings is not None:
        out["timings"] = dict(a.timings)
    if a.trajectory is not None:
        out["trajectory"] = trajectory_json(a.trajectory)
    if a.arm_trajectories is not None:
        out["arm_trajectories"] = {arm: trajectory_json(t) for arm, t in a.arm_trajectories.items()}
    return out


def action_json(
    name: str, object_name: str, plan: RegraspPlan, trajectory: ActionTrajectory | None = None
) -> dict:
    """One action of a plan from a :class:`~midlevel.regrasp_search.RegraspPlan` and, when motion
    was planned, its :class:`~lowlevel.trajectory.ActionTrajectory`."""
    return _action_json(PlanAction.from_regrasp_plan(name, object_name, plan, trajectory))


def action_from_json(data: Mapping) -> PlanAction:
    """The :class:`~tamp.core.plan.PlanAction` of a plan's action entry."""
    grasps = data["grasps"]
    trajectory = data.get("trajectory")
    return PlanAction(
        name=data["name"],
        object_name=data["object"],
        regrasps=data["regrasps"],
        path=tuple(data.get("path", ())),
        grasp_ids=data.get("grasp_ids"),
        grasps_in_object=np.array([g["grasp"] for g in grasps], dtype=np.float64).reshape(-1, 4, 4),
        grasp_widths=np.array([g["width"] for g in grasps], dtype=np.float64),
        keyposes=tuple(keypose_from_json(k) for k in data["keyposes"]),
        trajectory=None if trajectory is None else trajectory_from_json(trajectory),
        timings=data.get("timings"),
        grasp_arms=tuple(g["arm"] for g in grasps) if grasps and "arm" in grasps[0] else None,
        arm_trajectories=None
        if data.get("arm_trajectories") is None
        else {arm: trajectory_from_json(t) for arm, t in data["arm_trajectories"].items()},
    )


def learned_fact_json(fact: PlanFact | LearnedFact) -> dict:
    """A learned fact (:class:`~tamp.core.plan.PlanFact` or the attachment loop's
    :class:`~tamp.core.attachment.LearnedFact`) as the plan file writes it."""
    return {"text": fact.text, "pddl": fact.pddl, "round": fact.round}


# --------------------------------------------------------------------------------------------
# plans
# --------------------------------------------------------------------------------------------
def plan_json(plan: Plan) -> dict:
    """The plan file's JSON content of ``plan`` (file references as the plan holds them;
    :func:`write_plan` makes them relative to the file)."""
    data: dict = {
        "format": PLAN_FORMAT,
        "robot": _robot_json(plan.robot),
        **(
            {"arms": {name: _robot_json(r) for name, r in plan.arms.items()}}
            if plan.arms is not None
            else {}
        ),
        "world": {
            "table_z": plan.table_z,
            "friction": plan.friction,
            "obstacles": [_obstacle_json(o) for o in plan.obstacles],
        },
        "objects": {name: _object_json(o) for name, o in plan.objects.items()},
        "actions": [_action_json(a) for a in plan.actions],
    }
    if len(plan.actions) == 1:  # for single-object readers: the one action's essentials
        only = data["actions"][0]
        data.update(object=only["object"], regrasps=only["regrasps"], keyposes=only["keyposes"])
    if plan.symbolic_plan is not None:
        data["symbolic_plan"] = list(plan.symbolic_plan)
    if plan.pddl is not None:
        data["pddl"] = {"domain": plan.pddl[0], "problem": plan.pddl[1]}
    if plan.learned is not None:
        data["learned"] = [learned_fact_json(f) for f in plan.learned]
    if plan.rounds is not None:
        data["rounds"] = plan.rounds
    if plan.timings is not None:
        data["timings"] = plan.timings
    return data


def plan_from_json(data: Mapping, label: str = "plan") -> Plan:
    """The :class:`~tamp.core.plan.Plan` of a plan file's JSON content.

    Raises:
        InputError: the content does not match the plan format (names the key path).
    """
    parse_plan(data, label)
    world = data["world"]
    pddl = data.get("pddl")
    learned = data.get("learned")
    arms = data.get("arms")
    return Plan(
        robot=_robot(data["robot"]),
        arms=None if arms is None else {name: _robot(r) for name, r in arms.items()},
        friction=world["friction"],
        objects={name: _object(o) for name, o in data["objects"].items()},
        actions=tuple(action_from_json(a) for a in data["actions"]),
        table_z=world.get("table_z", 0.0),
        obstacles=tuple(
            ObstacleDescription(
                o["name"], o["mesh"], o["pose"], o.get("scale", 1.0), _mesh(o["geometry"])
            )
            for o in world.get("obstacles", ())
        ),  # fmt: skip
        symbolic_plan=data.get("symbolic_plan"),
        pddl=None if pddl is None else (pddl["domain"], pddl["problem"]),
        learned=None if learned is None else tuple(PlanFact(**f) for f in learned),
        rounds=data.get("rounds"),
        timings=data.get("timings"),
    )


def world_json(world: World, goals: Iterable[str] | None = None) -> dict:
    """Robot, gripper, table, obstacles and objects of a :class:`~tamp.core.world.World`, each
    body with its geometry, and no actions (:func:`tamp.core.plan.describe_world`)."""
    data = plan_json(describe_world(world, goals))
    del data["actions"]
    return data


def _solved_action(a: SolvedAction) -> PlanAction:
    if isinstance(a.plan, DualPlan):
        arms = a.trajectory.arms if isinstance(a.trajectory, ArmsTrajectory) else None
        return PlanAction.from_dual_plan(str(a.action), a.object_name, a.plan, arms)
    assert not isinstance(a.trajectory, ArmsTrajectory), "one arm, one trajectory"
    return PlanAction.from_regrasp_plan(str(a.action), a.object_name, a.plan, a.trajectory)


def solved_plan(
    world: World, actions: Sequence[SolvedAction], att: AttachmentResult, timings: dict
) -> Plan:
    """The plan of a solved task: the world (:func:`~tamp.core.plan.describe_world`), one
    action per :class:`~tamp.core.solve.SolvedAction` and the task's record (symbolic plan,
    PDDL as solved, learned facts, rounds, timings) from the attachment loop's result ``att``."""
    pddl = None if att.problem is None else problem_pddl(att.problem)
    return describe_world(world).with_actions(
        (_solved_action(a) for a in actions),
        symbolic_plan=tuple(str(g) for g in att.symbolic_plan),
        pddl=pddl,
        learned=tuple(PlanFact(f.text, f.pddl, f.round) for f in att.learned),
        rounds=att.rounds,
        timings=timings,
    )


def portable_plan(data: dict, plan_dir: str | os.PathLike) -> dict:
    """A copy of ``data`` whose absolute file references (a custom URDF, mesh files) are
    package URLs or paths relative to ``plan_dir``."""
    out = copy.copy(data)

    def rel(ref):
        if isinstance(ref, str) and Path(ref).is_absolute():
            return portable_reference(ref, plan_dir)
        return ref

    if isinstance(data.get("robot"), dict):
        out["robot"] = {**data["robot"], "urdf": rel(data["robot"].get("urdf"))}
    world = data.get("world")
    if isinstance(world, dict) and isinstance(world.get("obstacles"), list):
        out["world"] = {
            **world,
            "obstacles": [
                {**o, "mesh": rel(o["mesh"])} if is_mesh_file(str(o.get("mesh", ""))) else o
                for o in world["obstacles"]
            ],
        }
    if isinstance(data.get("objects"), dict):
        out["objects"] = {
            n: {**o, "mesh": rel(o["mesh"])} if is_mesh_file(str(o.get("mesh", ""))) else o
            for n, o in data["objects"].items()
        }
    return out


def write_plan(path: str | os.PathLike, data: Plan | dict) -> Path:
    """Check ``data`` (a :class:`~tamp.core.plan.Plan` or its JSON content) against the plan
    format and write it to ``path`` (file references made relative to its folder).

    Raises:
        InputError: the plan does not match the format (names the key path), or the file
            cannot be written.
    """
    p = Path(path)
    if isinstance(data, Plan):
        data = plan_json(data)
    parse_plan(data, "plan to write")
    out = portable_plan(data, p.parent.resolve() if p.parent.exists() else p.parent.absolute())
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(out, indent=1))
    except OSError as exc:
        raise InputError(f"cannot write the plan {p}: {exc.strerror}") from None
    return p


def read_plan(path: str | os.PathLike) -> dict:
    """The JSON content of a plan file of the current version (checked in full by
    :func:`tamp.checks.validate.validate_plan`; file references are relative to the file's folder).

    Raises:
        InputError: missing file, not JSON, not a plan, or a plan of another version.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"plan file not found: {p}")
    try:
        data = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{p}: not a JSON plan ({exc})") from None
    check_plan_version(data, str(p))
    return data


def load_plan(path: str | os.PathLike) -> Plan:
    """The :class:`~tamp.core.plan.Plan` a plan file holds (file references as written:
    relative to the file's folder).

    Raises:
        InputError: missing file, not JSON, not a plan, a plan of another version, or
            content that does not match the format (names the key path).
    """
    return plan_from_json(read_plan(path), str(path))
