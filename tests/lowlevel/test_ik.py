import numpy as np
import pinocchio as pin
import pytest

from lowlevel.errors import InputError
from lowlevel.ik import (
    SMALL_BATCH,
    IKParams,
    solve_ik,
    solve_ik_path,
)
from lowlevel.robots import load_robot
from lowlevel.transform import (
    interpolate_poses,
    make_transform,
    pose_error,
    rotation_about_axis,
    rpy_to_matrix,
    so3_exp,
    so3_log,
)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def random_targets(robot, n, seed):
    rng = np.random.default_rng(seed)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(n, robot.n_arm))
    return Q, robot.fk_batch(Q)


def pin_pose_error(robot, q, T):
    """Position / rotation errors computed with pinocchio (independent of the numpy FK)."""
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.full_configuration(q))
    pin.updateFramePlacements(robot.model, data)
    M = data.oMf[robot.model.getFrameId(robot.tcp_frame)]
    dp = np.linalg.norm(M.translation - T[:3, 3])
    dr = np.linalg.norm(pin.log3(T[:3, :3] @ M.rotation.T))
    return dp, dr


def reference_solve(robot, T, q0, iters=300):
    """Per-target damped Newton IK with pinocchio's Jacobian and log6 (the textbook loop)."""
    model, data = robot.model, robot.model.createData()
    fid = model.getFrameId(robot.tcp_frame)
    target = pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())
    q = robot.full_configuration(q0)
    idx = [model.joints[model.getJointId(n)].idx_v for n in robot.arm_joint_names]
    for _ in range(iters):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        err = pin.log6(data.oMf[fid].actInv(target)).vector
        if np.linalg.norm(err[:3]) < 1e-6 and np.linalg.norm(err[3:]) < 1e-6:
            break
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[:, idx]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), err)
        q[idx] = np.clip(q[idx] + dq, robot.q_lower, robot.q_upper)
    return q[idx]


def test_fk_of_ik_reaches_targets_within_limits(panda):
    _, T = random_targets(panda, 400, seed=11)
    res = solve_ik(panda, T)
    assert res.q.shape == (400, 7) and res.success.dtype == bool
    assert res.success_rate >= 0.99
    ok = res.success
    pe, re = pose_error(T[ok], panda.fk_batch(res.q[ok]))
    assert pe.max() <= 1e-4 and re.max() <= 1e-3
    np.testing.assert_allclose(pe, res.pos_err[ok], atol=1e-12)
    assert np.all(res.q >= panda.q_lower) and np.all(res.q <= panda.q_upper)
    # independent check with pinocchio on a few
    for i in np.flatnonzero(ok)[:10]:
        dp, dr = pin_pose_error(panda, res.q[i], T[i])
        assert dp <= 1e-4 and dr <= 1e-3


def test_ur5_ik(ur5):
    _, T = random_targets(ur5, 300, seed=12)
    res = solve_ik(ur5, T)
    assert res.success_rate >= 0.99
    assert ur5.within_limits(res.q).all()


def test_agrees_with_per_target_pinocchio_solver(panda):
    rng = np.random.default_rng(2)
    q_ref = panda.q_home
    # targets near the reference so that both solvers converge to the same local branch
    Q = np.clip(q_ref + rng.uniform(-0.3, 0.3, size=(6, 7)), panda.q_lower, panda.q_upper)
    T = panda.fk_batch(Q)
    res = solve_ik(panda, T, q_ref=q_ref)
    assert res.success.all()
    for i in range(len(T)):
        q_pin = reference_solve(panda, T[i], q_ref)
        dp, dr = pin_pose_error(panda, q_pin, T[i])
        assert dp < 1e-5 and dr < 1e-5  # the reference solver succeeds too
        np.testing.assert_allclose(panda.fk(res.q[i]), panda.fk(q_pin), atol=2e-4)
        # the returned solution is the one near the reference (same branch as the Newton
        # solve from q_ref): as close to q_ref as the reference solver's
        assert np.linalg.norm(res.q[i] - q_ref) <= np.linalg.norm(q_pin - q_ref) + 0.05


def test_exhaustive_returns_closest_success(panda):
    _, T = random_targets(panda, 60, seed=4)
    q_ref = panda.q_home
    greedy = solve_ik(panda, T, q_ref=q_ref)
    full = solve_ik(panda, T, q_ref=q_ref, params=IKParams(exhaustive=True))
    both = greedy.success & full.success
    assert both.mean() > 0.95
    d_greedy = np.linalg.norm(greedy.q - q_ref, axis=1)
    d_full = np.linalg.norm(full.q - q_ref, axis=1)
    # the greedy rounds draw the same random seeds as the single exhaustive round, so the
    # exhaustive minimum over all of them can only be closer
    assert np.all(d_full[both] <= d_greedy[both] + 1e-9)
    assert np.any(d_full[both] < d_greedy[both] - 1e-3)  # more restarts found closer branches


def test_per_target_reference_configurations(panda):
    Q, T = random_targets(panda, 50, seed=8)
    res = solve_ik(panda, T, q_ref=Q)  # seeded at the generating configuration
    assert res.success.all()
    np.testing.assert_allclose(res.q, Q, atol=1e-6)  # already solved: restart 0 stays put


def test_unreachable_target_fails_cleanly(panda):
    T = panda.fk(panda.q_home)
    far = T.copy()
    far[:3, 3] += [3.0, 0.0, 0.0]
    res = solve_ik(panda, np.stack([T, far]), params=IKParams(n_restarts=3))
    np.testing.assert_array_equal(res.success, [True, False])
    assert res.pos_err[1] > 2.0
    assert panda.within_limits(res.q[1])


def test_deterministic_for_a_seed(panda):
    _, T = random_targets(panda, 80, seed=21)
    a = solve_ik(panda, T, params=IKParams(seed=5))
    b = solve_ik(panda, T, params=IKParams(seed=5))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.success, b.success)


def test_single_target_and_bad_input(panda):
    T = panda.fk(panda.q_home + 0.05)
    res = solve_ik(panda, T)
    assert res.q.shape == (1, 7) and bool(res.success[0])
    with pytest.raises(InputError):
        solve_ik(panda, np.eye(3))
    with pytest.raises(InputError):
        solve_ik(panda, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(InputError):
        solve_ik(panda, T, q_ref=np.zeros(3))
    with pytest.raises(InputError):
        IKParams(pos_tol=0.0)


def test_so3_log_exp_against_pinocchio():
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate(
        [rng.uniform(0, np.pi, 44), [0.0, 1e-10, np.pi - 1e-7, np.pi, 3.0, 1e-5]]
    )
    w = axes * angles[:, None]
    R = so3_exp(w)
    for wi, Ri in zip(w, R, strict=True):
        np.testing.assert_allclose(Ri, pin.exp3(wi), atol=1e-12)
    logs = so3_log(R)
    for li, Ri in zip(logs, R, strict=True):
        np.testing.assert_allclose(so3_exp(li), Ri, atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(li), np.linalg.norm(pin.log3(Ri)), atol=1e-7)


def test_ik_path_tracks_a_straight_segment(panda):
    q0 = panda.q_home
    T0 = panda.fk(q0)
    T1 = T0 @ make_transform(rotation_about_axis([0, 0, 1], 0.3), [0.1, 0.05, -0.1])
    path, ok = solve_ik_path(panda, T0, T1, 11, q0)
    assert ok and path.shape == (11, 7)
    expected = interpolate_poses(T0[None], T1[None], np.linspace(0, 1, 11))[0]
    pe, re = pose_error(expected, panda.fk_batch(path))
    assert pe.max() <= 1e-4 and re.max() <= 1e-3
    assert np.max(np.abs(np.diff(path, axis=0))) < 0.2
    np.testing.assert_allclose(path[0], q0, atol=1e-6)


def test_ik_path_batched_and_reports_failures(panda):
    Q, T = random_targets(panda, 5, seed=30)
    shift = make_transform(None, [0.0, 0.0, 0.05])
    starts = T
    goals = T @ shift
    far = goals.copy()
    far[2, :3, 3] += [3.0, 0.0, 0.0]  # segment 2 leaves the workspace
    paths, ok = solve_ik_path(panda, starts, far, 8, Q)
    assert paths.shape == (5, 8, 7) and ok.shape == (5,)
    assert not ok[2]
    single, ok_single = solve_ik_path(panda, starts[0], far[0], 8, Q[0])
    np.testing.assert_allclose(single, paths[0])
    assert ok_single == bool(ok[0])
    # a jump threshold below the needed joint motion marks the segment as not ok
    _, ok_tight = solve_ik_path(panda, starts[:1], goals[:1], 2, Q[:1], max_joint_step=1e-4)
    assert not ok_tight[0]
    with pytest.raises(InputError):
        solve_ik_path(panda, starts, goals, 1, Q)


@pytest.mark.parametrize("n", [1, 3, SMALL_BATCH])
def test_small_batches_match_the_numpy_batch(panda, monkeypatch, n):
    """A few targets go one at a time through pinocchio's kinematics; they must get the solver's
    own answers: the same successes and the same solutions as the numpy batch (the same seeds
    and steps), on the robot as loaded and on one whose base is moved and turned."""
    import copy

    import lowlevel.ik as ik_module

    moved = copy.copy(panda)
    moved.T_world_base = make_transform(rpy_to_matrix(0.1, -0.2, 0.7), [0.3, -0.1, 0.2])
    for robot in (panda, moved):
        _, T = random_targets(robot, n, seed=21 + n)
        if n > 1:  # and one target out of reach
            T[-1] = robot.T_world_base @ make_transform(None, [3.0, 0.0, 0.5])
        small = solve_ik(robot, T)
        monkeypatch.setattr(ik_module, "SMALL_BATCH", 0)
        batch = solve_ik(robot, T)
        monkeypatch.setattr(ik_module, "SMALL_BATCH", SMALL_BATCH)
        np.testing.assert_array_equal(small.success, batch.success)
        np.testing.assert_allclose(small.q, batch.q, atol=1e-6)
        assert small.success[: n - 1 if n > 1 else 1].all() and (n == 1 or not small.success[-1])
        for q, target in zip(small.q[small.success], T[small.success], strict=True):
            # pinocchio's pose is in the base frame
            pe, re = pin_pose_error(robot, q, np.linalg.inv(robot.T_world_base) @ target)
            assert pe < 1e-4 and re < 1e-3


def test_ik_path_keeps_a_full_turn_joint_on_its_turn():
    # the UR10's joints span +-2 pi: the solver may hand back another turn of a joint, which
    # is the same pose and no motion; the tracked path keeps the angle nearest the last step
    from lowlevel.robot import Robot
    from lowlevel.robot_loading import example_robot_data_dir

    urdf = example_robot_data_dir() / "robots/ur_description/urdf/ur10_robot.urdf"
    ur10 = Robot.from_urdf(urdf, "tool0")
    assert np.all(ur10.q_upper - ur10.q_lower > 2 * np.pi)
    rng = np.random.default_rng(3)
    Q0 = rng.uniform(-np.pi, np.pi, (200, ur10.n_arm))
    T0 = ur10.fk_batch(Q0)
    T1 = T0.copy()
    T1[:, 2, 3] += 0.05
    Q, ok = solve_ik_path(ur10, T0, T1, 5, Q0, 0.25)
    # random configurations include some near a singularity; without keeping the turn, 2 %
    # of these paths passed, with it 86 %
    assert ok.mean() > 0.7
    steps = np.abs(np.diff(np.concatenate([Q0[:, None], Q], axis=1), axis=1)).max(axis=2)
    assert np.all(steps[ok] <= 0.25)
    # every waypoint of a successful path is on the line, to the IK tolerance
    P = ur10.fk_batch(Q[ok].reshape(-1, ur10.n_arm))[:, :3, 3].reshape(-1, 5, 3)
    z = T0[ok, 2, 3][:, None] + 0.05 * np.linspace(0, 1, 5)[None]
    assert np.allclose(P[..., 2], z, atol=1e-3)
