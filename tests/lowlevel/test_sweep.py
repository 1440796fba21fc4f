"""The swept-distance bound between checked states: measured against forward kinematics, and
a thin plate that the old 0.02 rad joint step tunnelled through near full reach."""

from __future__ import annotations

import numpy as np
import pytest

from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError
from lowlevel.motion import WORKSPACE_STEP, JointPath, MotionParams, plan_joint_motion
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robots import load_robot
from lowlevel.trajectory import densify, step_counts
from lowlevel.transform import make_transform


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _points(robot, Q, width, held_offsets):
    """World positions ``(k, p, 3)`` of every hull vertex / box corner of the robot's collision
    geometry and of points rigid with the TCP at ``held_offsets`` ``(h, 3)`` (TCP frame)."""
    G, T_tcp = robot.geom_and_tcp_poses(Q, width)
    pts = []
    for k, g in enumerate(robot.collision_geoms):
        if g.vertices is not None:
            local = g.vertices
        elif g.kind == "box":
            h = np.asarray(g.params)
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
        else:
            continue
        pts.append(np.einsum("kij,pj->kpi", G[:, k, :3, :3], local) + G[:, k, None, :3, 3])
    pts.append(np.einsum("kij,pj->kpi", T_tcp[:, :3, :3], held_offsets) + T_tcp[:, None, :3, 3])
    return np.concatenate(pts, axis=1)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_no_point_moves_more_than_the_workspace_step_between_checked_states(name):
    robot = load_robot(name)
    r_held = 0.12  # a held object reaching 12 cm from the TCP
    radii = robot.sweep_radii(r_held)
    assert np.all(radii >= robot.sweep_radii()) and np.all(radii > 0)
    rng = np.random.default_rng(3)
    offsets = rng.normal(size=(64, 3))
    offsets *= r_held / np.linalg.norm(offsets, axis=1, keepdims=True)
    worst = 0.0
    for _ in range(12):
        qa, qb = rng.uniform(robot.q_lower, robot.q_upper, (2, robot.n_arm))
        states = densify(np.stack([qa, qb]), 0.02, radii, WORKSPACE_STEP)
        assert len(states) - 1 == step_counts((qb - qa)[None], 0.02, radii, WORKSPACE_STEP)[0]
        P = _points(robot, states, robot.width_limits[1], offsets)
        step = np.linalg.norm(np.diff(P, axis=0), axis=-1).max()
        worst = max(worst, float(step))
    print(f"{name}: largest step between checked states {worst * 1000:.2f} mm")
    assert worst <= WORKSPACE_STEP + 1e-12
    # the bound is not vacuous: at the old 0.02 rad Euclidean step points moved much further
    old = densify(np.stack([qa, qb]), 0.02)
    P = _points(robot, old, robot.width_limits[1], offsets)
    assert np.linalg.norm(np.diff(P, axis=0), axis=-1).max() > WORKSPACE_STEP


def test_sweep_radii_reject_a_bad_radius(panda):
    with pytest.raises(InputError, match="attached_radius"):
        panda.sweep_radii(-1.0)
    with pytest.raises(InputError, match="workspace_step"):
        MotionParams(workspace_step=0.0)


def test_a_thin_plate_the_old_resolution_tunnelled_through_is_caught(panda):
    # a nearly stretched Panda holds a 2 mm needle reaching 28 cm past the TCP, radially
    # outwards; the base turns by 0.2 rad, so the needle's tip (about 1.2 m from the base axis)
    # moves 21 mm between the old 0.02 rad checks
    import trimesh

    from lowlevel.collision import mesh_geometry
    from lowlevel.kinematics import _z_aligning_rotation
    from lowlevel.robot_collision import AttachedBody

    q_a = np.array([0.0, 1.1, 0.0, -0.35, 0.0, 1.6, 0.785])
    q_b = q_a.copy()
    q_b[0] += 0.2
    T = panda.fk(q_a)
    k = int(np.argmax(np.abs(T[:3, :3].T @ [1.0, 0.0, 0.0])))  # the TCP axis most radial
    axis = np.zeros(3)
    axis[k] = np.sign(T[0, k])
    length = 0.25
    needle = trimesh.creation.box([0.002, 0.002, length])
    T_tcp_needle = make_transform(_z_aligning_rotation(axis), axis * (0.03 + length / 2))
    body = AttachedBody("needle", mesh_geometry(needle.vertices, needle.faces), T_tcp_needle)
    r_held = 0.03 + length + 0.002  # the needle's far corners, from the TCP
    # a 3 mm plate across the tip's path, halfway between two of the old checked states
    states_old = densify(np.stack([q_a, q_b]), 0.02)
    Tt = panda.fk_batch(states_old)
    tip = Tt[:, :3, :3] @ (axis * (0.03 + length - 0.01)) + Tt[:, :3, 3]
    step = np.linalg.norm(np.diff(tip, axis=0), axis=1)
    assert step.min() > 0.02
    g = len(step) // 2
    n = (tip[g + 1] - tip[g]) / step[g]
    y = np.cross([0.0, 0.0, 1.0], n)
    y /= np.linalg.norm(y)
    R = np.stack([n, y, np.cross(n, y)], axis=1)
    scene = CollisionScene()
    scene.add_box("plate", [0.003, 0.03, 0.03], make_transform(R, 0.5 * (tip[g] + tip[g + 1])))
    checker = RobotCollisionChecker(panda, scene)
    # the old checks all pass ...
    assert checker.is_valid_batch(states_old, 0.0, attached=body).all()
    # ... although the motion crosses the plate (independent check every 0.1 mrad)
    fine = densify(np.stack([q_a, q_b]), 1e-4)
    assert not checker.is_valid_batch(fine, 0.0, attached=body).all()

    def is_valid(q):
        return checker.is_valid(q, 0.0, attached=body)

    def batch(Q):
        return checker.is_valid_batch(Q, 0.0, attached=body)

    old = plan_joint_motion(is_valid, q_a, q_b, panda.q_lower, panda.q_upper, MotionParams())
    assert isinstance(old, JointPath) and old.method == "straight"  # tunnelled
    params = MotionParams(sweep_radii=tuple(panda.sweep_radii(r_held)), time_limit=5.0)
    new = plan_joint_motion(
        is_valid, q_a, q_b, panda.q_lower, panda.q_upper, params, is_valid_batch=batch
    )
    assert not (isinstance(new, JointPath) and new.method == "straight")
    if isinstance(new, JointPath):  # the planner went around: nothing crosses the plate
        assert checker.is_valid_batch(densify(new.waypoints, 1e-4), 0.0, attached=body).all()


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_configuration_dependent_bounds_hold_and_are_tighter(name):
    robot = load_robot(name)
    r_held = 0.12
    rng = np.random.default_rng(5)
    offsets = rng.normal(size=(64, 3))
    offsets *= r_held / np.linalg.norm(offsets, axis=1, keepdims=True)
    worst, ratios = 0.0, []
    for _ in range(12):
        qa = rng.uniform(robot.q_lower, robot.q_upper)
        d = rng.normal(size=robot.n_arm)
        qb = np.clip(
            qa + d * rng.uniform(0.05, 2.0) / np.linalg.norm(d), robot.q_lower, robot.q_upper
        )
        (bound,) = robot.sweep_bounds(np.stack([qa, qb]), r_held)
        constant = float(robot.sweep_radii(r_held) @ np.abs(qb - qa))
        assert 0.0 < bound <= constant + 1e-12
        ratios.append(bound / constant)
        m = max(1, int(np.ceil(bound / WORKSPACE_STEP)))
        states = qa + np.linspace(0.0, 1.0, m + 1)[:, None] * (qb - qa)
        P = _points(robot, states, robot.width_limits[1], offsets)
        worst = max(worst, float(np.linalg.norm(np.diff(P, axis=0), axis=-1).max()) * m / bound)
    assert worst <= 1.0  # no point moved further than bound / m within a part
    assert np.mean(ratios) < 0.85  # and the bound is clearly tighter than the constant one
    radii = robot.axis_radii(np.stack([qa, qb]), r_held)
    assert radii.shape == (2, robot.n_arm) and np.all(radii <= robot.sweep_radii(r_held) + 1e-12)
