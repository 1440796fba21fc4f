"""The MuJoCo model of a plan, built from the plan file alone.

* **Robot**: the plan's URDF (``robot.urdf``, a package URL or a path relative to the plan),
  read by MuJoCo's URDF importer after this module drops every ``<visual>`` (MuJoCo reads no
  ``.dae``) and resolves ``package://`` collision meshes (STL) to files. Fixed joints are kept
  as bodies (``fusestatic`` off), so the TCP and flange frames exist. The URDF root is placed
  at ``robot.base_pose``. Arm joints (``robot.joint_names``) get a position servo (stiffness
  :data:`ARM_KP`) and a velocity servo (:data:`ARM_KV`) each, with armature
  :data:`ARM_ARMATURE`; the controller (:mod:`tamp.checks.simulate.control`) also sets their
  positions and velocities to the reference at every step, so the servos only hold the arm
  during a step. The armature is huge on purpose: the arm is position-controlled as if of
  unlimited stiffness, and a light arm that contact forces (a held object's weight) move
  within a step, only to be set back at the next, ratchets the held object through the
  fingers (millimetres per second, whatever the friction); an arm that contacts cannot
  move within a step is exactly the arm the controller sets. Gravity is compensated on every robot body (as a robot's controller does).
* **Gripper**: ``robot.gripper``. In the URDF (the Panda hand): every prismatic joint that is
  not an arm joint is a finger, its displacement half the jaw width. Not in the URDF (the
  UR5's Robotiq-85): built here from the plan's ``parts`` on ``flange_frame`` at
  ``T_flange_tcp``; parts with ``finger_sign`` ±1 ride on slide joints along
  ``finger_sign * jaw_axis``. Each finger has a position servo whose force is limited to
  :data:`FINGER_FORCE_N`; the fingers are coupled to move together (the Panda's mimic joint,
  the Robotiq's linkage), so a held object stays centred between them.
* **Objects**: free bodies, a uniform solid of density :data:`DENSITY` (kg/m³, ABS plastic)
  over the plan's mesh, collision parts from :func:`tamp.checks.simulate.geometry.decompose`,
  at their ``start_pose``.
* **World**: the table is a static plane at ``world.table_z``; obstacles are static bodies
  (decomposed the same way). Every geom has the friction coefficient μ of the plan (or the
  caller's override); robot links do not collide with each other (the planners check self
  collisions; MuJoCo would collide convex hulls of the link meshes).
* **Several arms** (a plan with ``arms``): each arm is built as above from its own entry
  (``arms.<name>``: URDF, base pose, joints, gripper, actuators) and attached to one model as
  a subtree whose every name is prefixed ``<name>/`` (joints ``left/panda_joint1``, actuators
  ``left/pos/panda_joint1``, the TCP body ``left/<tcp_frame>``). An arm's links do not collide
  with each other, but they do with every other arm's (they are separate robots): each arm
  has a contact bit of its own in its ``contype`` and every other arm's in its
  ``conaffinity``.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, cast

import numpy as np

from lowlevel.errors import InputError
from tamp.checks.simulate.geometry import decompose, mass_properties
from tamp.formats import PlanFile, PlanRobot, resolve_reference

__all__ = [
    "TIMESTEP",
    "NOSLIP_ITERATIONS",
    "DENSITY",
    "ARM_KP",
    "ARM_KV",
    "ARM_ARMATURE",
    "FINGER_KP",
    "FINGER_ARMATURE",
    "FINGER_DAMPING",
    "FINGER_FORCE_N",
    "FINGER_SPEED",
    "FINGER_MASS",
    "SOLREF",
    "SOLIMP",
    "SimArm",
    "SimModel",
    "import_mujoco",
    "build_model",
]

#: Simulation step, seconds.
TIMESTEP = 0.002
#: Iterations of MuJoCo's no-slip solver: soft friction lets a held object creep in the hand
#: under a sustained load (millimetres per transfer); the no-slip pass removes that artefact.
NOSLIP_ITERATIONS = 10
#: Density of every object, kg/m³ (solid ABS plastic).
DENSITY = 1050.0
#: Arm joint position gain, N·m/rad.
ARM_KP = 4000.0
#: Arm joint velocity gain, N·m·s/rad.
ARM_KV = 200.0
#: Armature of every arm joint, kg·m²: large enough that no contact force moves the arm within
#: a step (see the module docstring); the controller sets its state at every step anyway.
ARM_ARMATURE = 1.0e4
#: Finger position gain, N/m (stiff: a squeezing finger is at its force limit).
FINGER_KP = 20000.0
#: Armature of every finger joint, kg (keeps the stiff servo stable at :data:`TIMESTEP`).
FINGER_ARMATURE = 0.05
#: Damping of every finger joint, N·s/m.
FINGER_DAMPING = 20.0
#: Largest force of each finger, N (the Franka Hand's continuous grasp force is 70 N).
FINGER_FORCE_N = 70.0
#: Finger speed of a gripper not in the URDF whose plan states no
#: ``robot.gripper.max_width_speed``, m/s per finger (a gripper in the URDF: its finger
#: joints' velocity limit).
FINGER_SPEED = 0.1
#: Mass of a finger built from the plan's description, kg.
FINGER_MASS = 0.05
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 2, 1  # robot: hits world and objects, not itself
_ARM_BIT0 = 4  # several arms: arm k has bit _ARM_BIT0 << k (hits the other arms, not itself)
_MAX_ARMS = 28  # contact bits left in MuJoCo's 32-bit masks
_WORLD_CONTYPE, _WORLD_CONAFFINITY = 1, 2
_OBJECT_CONTYPE, _OBJECT_CONAFFINITY = 3, 3
_CONDIM = 4  # sliding and torsional friction
#: Contact softness: time constant (s) and damping ratio, and impedance, of every geom. The
#: defaults (0.02 s) let a 70 N finger sink centimetres into a light object.
SOLREF = (0.004, 1.0)
SOLIMP = (0.95, 0.99, 0.0005, 0.5, 2.0)
_TORSION = 0.005  # torsional friction length, m
_ERD = "package://example-robot-data/"


def import_mujoco() -> ModuleType:
    """The ``mujoco`` module, imported on first use (offscreen rendering through EGL unless
    ``MUJOCO_GL`` says otherwise)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    # heavy: mujoco (tamp solve imports tamp.checks.simulate for --simulate; test_simulate.py::test_import_is_lazy)
    import mujoco

    return mujoco


@dataclass(frozen=True)
class SimArm:
    """One arm of a compiled model: its name (the plan's ``arms`` key; a plan of one arm: its
    robot's name) and the indices its controller needs (the fields of :class:`SimModel` of
    the same names, for this arm)."""

    name: str
    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    arm_pos_act: np.ndarray
    arm_vel_act: np.ndarray
    finger_qpos: np.ndarray
    finger_act: np.ndarray
    finger_speed: float
    tcp_body: int
    min_width: float
    max_width: float


@dataclass(frozen=True)
class SimModel:
    """A compiled model and the indices the controller and the report need.

    Attributes:
        model, spec: the ``mujoco.MjModel`` and the ``mujoco.MjSpec`` it came from.
        arm_qpos, arm_dof: ``(n_arm,)`` int, qpos / dof addresses of the arm joints, in the
            plan's ``joint_names`` order.
        arm_pos_act, arm_vel_act: ``(n_arm,)`` int, actuator ids of their servos.
        finger_qpos: ``(k,)`` int, qpos addresses of the finger joints (each at width / 2).
        finger_act: ``(k,)`` int, their actuator ids.
        finger_speed: m/s per finger, the rate at which finger commands move.
        tcp_body: body id of the TCP frame.
        object_bodies: object name -> body id; object_qpos: name -> qpos address of its free
            joint (position then quaternion ``w, x, y, z``).
        object_mass: name -> kg.
        decomposition: body name -> method used (``convex``, ``boxes``, ``coacd``).
        min_width, max_width: the gripper's jaw range, metres.
        robot_geom, world_geom: ``(ngeom,)`` bool, which geoms belong to the robot (gripper
            included; several arms: to any arm), and to the table and the obstacles.
        arms: every arm (:class:`SimArm`), in the plan's order; one for a plan of one arm.
            ``arm_qpos`` ... ``max_width`` (properties) are the first arm's.
        geom_arm: ``(ngeom,)`` int, the index in ``arms`` of the arm owning each geom, -1 for
            the geoms of no robot.
    """

    model: Any
    spec: Any
    object_bodies: dict[str, int]
    object_qpos: dict[str, int]
    object_mass: dict[str, float]
    decomposition: dict[str, str]
    robot_geom: np.ndarray
    world_geom: np.ndarray
    arms: tuple[SimArm, ...]
    geom_arm: np.ndarray

    # the first arm's indices (a plan of one arm: its only one)
    @property
    def arm_qpos(self) -> np.ndarray:
        return self.arms[0].arm_qpos

    @property
    def arm_dof(self) -> np.ndarray:
        return self.arms[0].arm_dof

    @property
    def arm_pos_act(self) -> np.ndarray:
        return self.arms[0].arm_pos_act

    @property
    def arm_vel_act(self) -> np.ndarray:
        return self.arms[0].arm_vel_act

    @property
    def finger_qpos(self) -> np.ndarray:
        return self.arms[0].finger_qpos

    @property
    def finger_act(self) -> np.ndarray:
        return self.arms[0].finger_act

    @property
    def finger_speed(self) -> float:
        return self.arms[0].finger_speed

    @property
    def tcp_body(self) -> int:
        return self.arms[0].tcp_body

    @property
    def min_width(self) -> float:
        return self.arms[0].min_width

    @property
    def max_width(self) -> float:
        return self.arms[0].max_width


def _quat(R: np.ndarray) -> list[float]:
    """``(w, x, y, z)`` of the rotation matrix ``R``."""
    mujoco = import_mujoco()
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q.tolist()


def _urdf_text(path: Path, label: str = "robot") -> str:
    """The URDF without visuals, its meshes resolved to files, fixed joints kept (``label``:
    the plan entry of the robot, for messages)."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"{label}.urdf: cannot read {path}: {exc}") from None
    for link in root.iter("link"):
        for visual in list(link.findall("visual")):
            link.remove(visual)
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            file = resolve_reference(name, None)
        else:
            file = Path(name) if Path(name).is_absolute() else path.parent / name
        if not file.is_file():
            raise InputError(f"{label}.urdf: collision mesh {name} not found ({file})")
        mesh.set("filename", str(file))
    for old in root.findall("mujoco"):
        root.remove(old)
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(
        ext, "compiler", {"fusestatic": "false", "strippath": "false", "discardvisual": "true"}
    )
    return ET.tostring(root, encoding="unicode")


#: Mesh files MuJoCo reads itself; others (COLLADA ``.dae``) are read with trimesh and given
#: to MuJoCo as vertices and faces.
_MUJOCO_MESH_SUFFIXES = (".stl", ".obj", ".msh")


def _inline_foreign_meshes(spec, urdf: Path, label: str = "robot") -> None:
    """Give MuJoCo the vertices and faces of every mesh file it cannot read (``.dae``)."""
    # heavy: trimesh, only for a robot with meshes MuJoCo does not read
    import trimesh

    for mesh in spec.meshes:
        if not mesh.file or mesh.file.lower().endswith(_MUJOCO_MESH_SUFFIXES):
            continue
        try:
            # a Trimesh with force="mesh" (typed as any geometry)
            tm = cast(trimesh.Trimesh, trimesh.load(mesh.file, force="mesh"))
        except Exception as exc:  # trimesh raises many types on broken files
            raise InputError(
                f"{label}.urdf: cannot read mesh {mesh.file} of {urdf.name}: {exc}"
            ) from None
        mesh.file = ""
        mesh.uservert = np.asarray(tm.vertices, dtype=np.float64).ravel().tolist()
        mesh.userface = np.asarray(tm.faces, dtype=np.int32).ravel().tolist()


def _add_parts(spec, body, decomposition, name: str, friction: float, group: tuple[int, int]):
    """Collision geoms of ``decomposition`` on ``body`` (the parts in the body frame)."""
    mujoco = import_mujoco()
    for i, part in enumerate(decomposition.parts):
        g = body.add_geom()
        g.name = f"{name}/{i}"
        if part.kind == "box":
            g.type = mujoco.mjtGeom.mjGEOM_BOX
            g.size = list(part.half_size)
            g.pos = list(part.center)
        else:
            mesh = spec.add_mesh()
            mesh.name = f"{name}/mesh{i}"
            mesh.uservert = np.asarray(part.vertices, dtype=np.float64).ravel().tolist()
            g.type = mujoco.mjtGeom.mjGEOM_MESH
            g.meshname = mesh.name
        g.friction = [friction, _TORSION, 0.0001]
        g.condim = _CONDIM
        g.solref, g.solimp = list(SOLREF), list(SOLIMP)
        g.contype, g.conaffinity = group
        g.density = 0.0


def _set_pose(body, T: np.ndarray) -> None:
    body.pos = np.asarray(T[:3, 3], dtype=np.float64).tolist()
    body.quat = _quat(T[:3, :3])


def _compose_top(body, T_world_base: np.ndarray) -> None:
    """Put the top-level URDF ``body`` (pose relative to the URDF root) at ``T_world_base``."""
    mujoco = import_mujoco()
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(body.quat, dtype=np.float64))
    T = np.eye(4)
    T[:3, :3] = R.reshape(3, 3)
    T[:3, 3] = body.pos
    _set_pose(body, T_world_base @ T)


def build_model(
    plan: PlanFile,
    base_dir: str | os.PathLike | None = None,
    friction: float | None = None,
    density: float = DENSITY,
) -> SimModel:
    """Compile the MuJoCo model of ``plan`` (see the module docstring): its robot, or every
    arm of a plan with ``arms``.

    Args:
        plan: a parsed plan file.
        base_dir: the plan's folder, for relative references (default: the current folder).
        friction: μ of every contact (default: the plan's ``world.friction``).
        density: object density, kg/m³.

    Raises:
        InputError: a missing URDF or mesh, an unknown joint, TCP or flange frame (naming the
            plan entry: ``robot`` or ``arms.<name>``).
    """
    mujoco = import_mujoco()
    mu = float(plan.world.friction if friction is None else friction)
    built: list[tuple[str, str, list[str], float]] = []  # name, prefix, fingers, speed
    if plan.arms is None:
        robot = plan.robot
        spec, urdf = _robot_spec(mujoco, robot, base_dir, mu)
        _set_options(mujoco, spec)
        fingers, speed = _arm_and_gripper(mujoco, spec, robot, urdf, mu)
        built.append((robot.name, "", fingers, speed))
    else:
        if len(plan.arms) > _MAX_ARMS:
            raise InputError(
                f"arms: the simulator runs at most {_MAX_ARMS} arms, the plan has {len(plan.arms)}"
            )
        spec = mujoco.MjSpec()
        _set_options(mujoco, spec)
        bits = [_ARM_BIT0 << k for k in range(len(plan.arms))]
        for k, (name, robot) in enumerate(plan.arms.items()):
            label = f"arms.{name}"
            group = (_ROBOT_CONTYPE | bits[k], _ROBOT_CONAFFINITY | (sum(bits) - bits[k]))
            child, urdf = _robot_spec(mujoco, robot, base_dir, mu, label, group)
            fingers, speed = _arm_and_gripper(mujoco, child, robot, urdf, mu, label, group)
            frame = spec.worldbody.add_frame()
            try:
                spec.attach(child, prefix=f"{name}/", frame=frame)
            except ValueError as exc:
                raise InputError(f"{label}: MuJoCo cannot attach {urdf.name}: {exc}") from None
            built.append((name, f"{name}/", fingers, speed))
    decomposition = _world_bodies(mujoco, spec, plan, mu)
    masses = _object_bodies(spec, plan, mu, density, decomposition)
    light = spec.worldbody.add_light()
    light.pos = [0.5, 0.0, 2.0]
    light.dir = [0.0, 0.0, -1.0]
    try:
        model = spec.compile()
    except ValueError as exc:
        raise InputError(f"plan: MuJoCo cannot compile the model: {exc}") from None
    return _sim_model(mujoco, model, spec, plan, built, masses, decomposition)


def _set_options(mujoco, spec) -> None:
    """The simulation options (step, integrator, friction cone, no-slip) and the offscreen
    buffer on the model's root ``spec``."""
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.noslip_iterations = NOSLIP_ITERATIONS
    spec.compiler.degree = False
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960


def _arm_and_gripper(
    mujoco,
    spec,
    robot: PlanRobot,
    urdf: Path,
    mu: float,
    label: str = "robot",
    group: tuple[int, int] = (_ROBOT_CONTYPE, _ROBOT_CONAFFINITY),
) -> tuple[list[str], float]:
    """The arm's servos, its gripper (in the URDF or mounted on the flange) and the finger
    servos on the robot's ``spec``; ``(finger joints, jaw speed m/s)``."""
    _arm_actuators(mujoco, spec, robot, urdf, label)
    if robot.gripper.in_urdf:
        fingers, speed = _urdf_fingers(mujoco, spec, robot, urdf, label)
    else:
        fingers, speed = _mounted_gripper(mujoco, spec, robot, urdf, mu, label, group)
    _finger_actuators(mujoco, spec, fingers)
    return fingers, speed


def _robot_spec(
    mujoco,
    robot: PlanRobot,
    base_dir,
    mu: float,
    label: str = "robot",
    group: tuple[int, int] = (_ROBOT_CONTYPE, _ROBOT_CONAFFINITY),
):
    """``(spec, urdf path)``: the MuJoCo spec of ``robot``'s URDF placed at its base pose, its
    links gravity-compensated and its geoms given the contact parameters (friction ``mu``,
    ``group``: contype and conaffinity); ``label`` names the robot's plan entry in
    messages."""
    if robot.urdf is None:
        raise InputError(f"{label}.urdf: the plan names no URDF; the simulator needs one")
    urdf = resolve_reference(robot.urdf, base_dir)
    if not urdf.is_file():
        raise InputError(f"{label}.urdf: {robot.urdf}: file not found ({urdf})")
    try:
        spec = mujoco.MjSpec.from_string(_urdf_text(urdf, label))
    except ValueError as exc:
        raise InputError(f"{label}.urdf: MuJoCo cannot read {urdf.name}: {exc}") from None
    _inline_foreign_meshes(spec, urdf, label)

    base = np.asarray(robot.base_pose, dtype=np.float64)
    for body in list(spec.worldbody.bodies):
        _compose_top(body, base)
    robot_bodies = [b for b in spec.bodies if b.name != "world"]
    for b in robot_bodies:
        b.gravcomp = 1.0
    for g in spec.geoms:
        g.contype, g.conaffinity = group
        g.friction = [mu, _TORSION, 0.0001]
        g.condim = _CONDIM
        g.solref, g.solimp = list(SOLREF), list(SOLIMP)
    return spec, urdf


def _arm_actuators(mujoco, spec, robot: PlanRobot, urdf: Path, label: str = "robot") -> None:
    """A position and a velocity actuator on every arm joint (``robot.joint_names``)."""
    joints = {j.name: j for j in spec.joints}
    missing = [n for n in robot.joint_names if n not in joints]
    if missing:
        raise InputError(
            f"{label}.joint_names: {', '.join(missing)} not in {urdf.name} "
            f"(joints: {', '.join(joints)})"
        )
    for name in robot.joint_names:
        joints[name].armature = ARM_ARMATURE
        joints[name].damping = [0.0, 0.0, 0.0]
        joints[name].frictionloss = 0.0
        pos = spec.add_actuator()
        pos.name = f"pos/{name}"
        pos.target = name
        pos.trntype = mujoco.mjtTrn.mjTRN_JOINT
        pos.set_to_position(kp=ARM_KP)
        vel = spec.add_actuator()
        vel.name = f"vel/{name}"
        vel.target = name
        vel.trntype = mujoco.mjtTrn.mjTRN_JOINT
        vel.set_to_velocity(kv=ARM_KV)


def _urdf_fingers(
    mujoco, spec, robot: PlanRobot, urdf: Path, label: str = "robot"
) -> tuple[list[str], float]:
    """``(finger joints, jaw speed m/s)`` of a gripper in the URDF: its prismatic joints
    besides the arm's, at the URDF's slowest finger velocity limit."""
    bodies = {b.name: b for b in spec.bodies}
    if robot.tcp_frame not in bodies:
        raise InputError(f"{label}.tcp_frame: {robot.tcp_frame!r} is not a link of {urdf.name}")
    fingers: list[str] = []
    others = [j for j in spec.joints if j.name not in robot.joint_names]
    for j in others:
        if j.type != mujoco.mjtJoint.mjJNT_SLIDE:
            raise InputError(
                f"{label}: joint {j.name} of {urdf.name} is neither an arm joint "
                f"({label}.joint_names) nor a prismatic finger joint"
            )
        fingers.append(j.name)
    if not fingers:
        raise InputError(
            f"{label}.gripper.in_urdf: {urdf.name} has no prismatic finger joint besides "
            f"{label}.joint_names"
        )
    limits = _urdf_velocity_limits(urdf)
    speeds = [limits[f] for f in fingers if limits.get(f, 0.0) > 0]
    return fingers, (min(speeds) if speeds else FINGER_SPEED)


def _mounted_gripper(
    mujoco,
    spec,
    robot: PlanRobot,
    urdf: Path,
    mu: float,
    label: str = "robot",
    group: tuple[int, int] = (_ROBOT_CONTYPE, _ROBOT_CONAFFINITY),
) -> tuple[list[str], float]:
    """Mount a gripper not in the URDF on its flange: the TCP body and one body per part,
    each sliding finger on a joint along the jaw axis; ``(finger joints, jaw speed m/s)``."""
    grip = robot.gripper
    bodies = {b.name: b for b in spec.bodies}
    fingers: list[str] = []
    speed = FINGER_SPEED
    flange = bodies.get(grip.flange_frame or "")
    if flange is None:
        raise InputError(
            f"{label}.gripper.flange_frame: {grip.flange_frame!r} is not a link of {urdf.name}"
        )
    tcp = flange.add_body()
    tcp.name = robot.tcp_frame
    _set_pose(tcp, np.asarray(grip.T_flange_tcp, dtype=np.float64))
    tcp.gravcomp = 1.0
    axis = np.asarray(grip.jaw_axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    for part in grip.parts:
        v, f = part.geometry.arrays()
        dec = decompose(v, f, f"{label}.gripper.parts.{part.name}")
        T = np.asarray(part.T_tcp_part_closed, dtype=np.float64)
        body = tcp.add_body()
        body.name = f"gripper/{part.name}"
        _set_pose(body, T)
        body.gravcomp = 1.0
        if part.finger_sign != 0:
            j = body.add_joint()
            j.name = f"gripper/{part.name}/slide"
            j.type = mujoco.mjtJoint.mjJNT_SLIDE
            # the joint axis is in the part frame: finger_sign * jaw_axis (TCP frame)
            j.axis = (T[:3, :3].T @ (part.finger_sign * axis)).tolist()
            j.range = [0.0, grip.max_width / 2]
            j.limited = mujoco.mjtLimited.mjLIMITED_TRUE
            body.explicitinertial = True
            body.mass = FINGER_MASS
            body.inertia = [1e-5, 1e-5, 1e-5]
            fingers.append(j.name)
        _add_parts(spec, body, dec, f"gripper/{part.name}", mu, group)
    if not fingers:
        raise InputError(f"{label}.gripper.parts: no part moves (finger_sign 0 everywhere)")
    if grip.max_width_speed is not None:  # the plan states the jaws' speed
        speed = float(grip.max_width_speed) / 2
    return fingers, speed


def _finger_actuators(mujoco, spec, fingers: list[str]) -> None:
    """A force-limited position actuator on every finger joint, the jaws coupled to move
    together."""
    finger_joints = {j.name: j for j in spec.joints}
    for name in fingers:
        finger_joints[name].armature = FINGER_ARMATURE
        finger_joints[name].damping = [FINGER_DAMPING, 0.0, 0.0]
        act = spec.add_actuator()
        act.name = f"finger/{name}"
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_position(kp=FINGER_KP)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-FINGER_FORCE_N, FINGER_FORCE_N]

    for name in fingers[1:]:  # the jaws move together (mimic joint, or a linkage)
        eq = spec.add_equality()
        eq.name = f"couple/{name}"
        eq.type = mujoco.mjtEq.mjEQ_JOINT
        eq.name1, eq.name2 = name, fingers[0]
        eq.data[:5] = [0.0, 1.0, 0.0, 0.0, 0.0]
        eq.solref = list(SOLREF)


def _world_bodies(mujoco, spec, plan: PlanFile, mu: float) -> dict[str, str]:
    """The table plane and the obstacles (convex decompositions); obstacle name -> the
    decomposition method."""
    decomposition: dict[str, str] = {}
    if plan.world.table_z is not None:
        table = spec.worldbody.add_geom()
        table.name = "table"
        table.type = mujoco.mjtGeom.mjGEOM_PLANE
        table.size = [2.0, 2.0, 0.01]
        table.pos = [0.0, 0.0, float(plan.world.table_z)]
        table.friction = [mu, _TORSION, 0.0001]
        table.condim = _CONDIM
        table.solref, table.solimp = list(SOLREF), list(SOLIMP)
        table.contype, table.conaffinity = _WORLD_CONTYPE, _WORLD_CONAFFINITY
        table.rgba = [0.8, 0.75, 0.65, 1.0]
    for i, obs in enumerate(plan.world.obstacles):
        v, f = obs.geometry.arrays()
        dec = decompose(v, f, f"world.obstacles[{i}] ({obs.name})")
        decomposition[obs.name] = dec.method
        body = spec.worldbody.add_body()
        body.name = f"obstacle/{obs.name}"
        _set_pose(body, np.asarray(obs.pose, dtype=np.float64))
        _add_parts(
            spec, body, dec, f"obstacle/{obs.name}", mu, (_WORLD_CONTYPE, _WORLD_CONAFFINITY)
        )
        for g in body.geoms:
            g.rgba = [0.55, 0.55, 0.6, 1.0]
    return decomposition


def _object_bodies(
    spec, plan: PlanFile, mu: float, density: float, decomposition: dict[str, str]
) -> dict[str, float]:
    """The objects as free bodies at their start poses, of uniform ``density``; object name
    -> mass (kg). Each object's decomposition method is added to ``decomposition``."""
    palette = [[0.85, 0.3, 0.25, 1], [0.25, 0.55, 0.85, 1], [0.3, 0.7, 0.35, 1], [0.9, 0.7, 0.2, 1]]
    masses: dict[str, float] = {}
    for k, (name, obj) in enumerate(plan.objects.items()):
        v, f = obj.geometry.arrays()
        label = f"objects.{name}"
        dec = decompose(v, f, label)
        props = mass_properties(v, f, density, label)
        decomposition[name] = dec.method
        masses[name] = props.mass
        body = spec.worldbody.add_body()
        body.name = f"object/{name}"
        _set_pose(body, np.asarray(obj.start_pose, dtype=np.float64))
        body.add_freejoint().name = f"object/{name}/free"
        body.explicitinertial = True
        body.mass = props.mass
        body.ipos = list(props.center)
        I = np.asarray(props.inertia)
        body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        _add_parts(spec, body, dec, f"object/{name}", mu, (_OBJECT_CONTYPE, _OBJECT_CONAFFINITY))
        for g in body.geoms:
            g.rgba = palette[k % len(palette)]
    return masses


def _sim_model(
    mujoco, model, spec, plan: PlanFile, built: list[tuple[str, str, list[str], float]],
    masses, decomposition,
) -> SimModel:  # fmt: skip
    """The :class:`SimModel` of the compiled ``model``: the indices of every arm's and its
    fingers' joints and actuators (``built``: each arm's name, name prefix, finger joints and
    jaw speed), the TCP and object bodies, which geoms are the robots' (and whose) and which
    the world's."""
    robots = [plan.robot] if plan.arms is None else list(plan.arms.values())

    def jid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def aid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    body_names = [model.body(b).name for b in range(model.nbody)]
    geom_body = [body_names[int(b)] for b in model.geom_bodyid]
    world_geom = np.array(
        [b == "world" or b.startswith("obstacle/") for b in geom_body], dtype=bool
    )
    robot_geom = np.array(
        [not (w or b.startswith("object/")) for w, b in zip(world_geom, geom_body, strict=True)],
        dtype=bool,
    )
    geom_arm = np.where(robot_geom, 0, -1)
    arms: list[SimArm] = []
    for k, (robot, (name, prefix, fingers, speed)) in enumerate(zip(robots, built, strict=True)):
        if prefix:
            mine = np.array([b.startswith(prefix) for b in geom_body], dtype=bool)
            geom_arm[robot_geom & mine] = k
        arm_j = [jid(prefix + n) for n in robot.joint_names]
        fin_j = [jid(prefix + n) for n in fingers]
        arms.append(
            SimArm(
                name=name,
                arm_qpos=np.array([model.jnt_qposadr[j] for j in arm_j], dtype=int),
                arm_dof=np.array([model.jnt_dofadr[j] for j in arm_j], dtype=int),
                arm_pos_act=np.array([aid(f"{prefix}pos/{n}") for n in robot.joint_names], dtype=int),
                arm_vel_act=np.array([aid(f"{prefix}vel/{n}") for n in robot.joint_names], dtype=int),
                finger_qpos=np.array([model.jnt_qposadr[j] for j in fin_j], dtype=int),
                finger_act=np.array([aid(f"{prefix}finger/{n}") for n in fingers], dtype=int),
                finger_speed=float(speed),
                tcp_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + robot.tcp_frame),
                min_width=float(robot.gripper.min_width),
                max_width=float(robot.gripper.max_width),
            )
        )  # fmt: skip
    objects = {
        n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"object/{n}") for n in plan.objects
    }
    return SimModel(
        model=model,
        spec=spec,
        object_bodies=objects,
        object_qpos={n: int(model.jnt_qposadr[model.body_jntadr[b]]) for n, b in objects.items()},
        object_mass=masses,
        decomposition=decomposition,
        robot_geom=robot_geom,
        world_geom=world_geom,
        arms=tuple(arms),
        geom_arm=geom_arm,
    )


def _urdf_velocity_limits(path: Path) -> dict[str, float]:
    """Joint name -> URDF ``<limit velocity>`` (rad/s or m/s)."""
    out: dict[str, float] = {}
    for joint in ET.parse(path).getroot().iter("joint"):
        limit = joint.find("limit")
        if limit is not None and limit.get("velocity"):
            try:
                out[joint.get("name", "")] = float(limit.get("velocity", "0"))
            except ValueError:
                continue
    return out
