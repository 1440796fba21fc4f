import json
import math

import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.trajectory import Trajectory, densify, path_length, time_parameterize
from tamp.core.plan_io import trajectory_json


def random_path(seed, k=6, n=7):
    return np.random.default_rng(seed).uniform(-2.0, 2.0, size=(k, n))


def test_path_length_sums_segment_norms():
    path = random_path(0)
    expected = sum(math.dist(a, b) for a, b in zip(path[:-1], path[1:], strict=True))
    assert path_length(path) == pytest.approx(expected)
    assert path_length(path[:1]) == 0.0
    with pytest.raises(InputError, match=r"\(k, n\)"):
        path_length(np.zeros(3))


@pytest.mark.parametrize("res", [0.5, 0.05, 10.0])
def test_densify_bounds_the_step_and_keeps_the_waypoints(res):
    path = random_path(1)
    path[3] = path[2]  # a repeated waypoint
    out = densify(path, res)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.max() <= res * (1 + 1e-9)
    np.testing.assert_array_equal(out[0], path[0])
    np.testing.assert_array_equal(out[-1], path[-1])
    # every waypoint appears, in order; in between, points lie on the segment
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    parts = [max(1, math.ceil(d / res)) for d in lengths]
    assert len(out) == sum(parts) + 1
    idx = np.concatenate([[0], np.cumsum(parts)])
    np.testing.assert_allclose(out[idx], path, atol=1e-12)
    for i, (a, b) in enumerate(zip(path[:-1], path[1:], strict=True)):
        seg = out[idx[i] : idx[i + 1] + 1]
        t = np.linspace(0.0, 1.0, parts[i] + 1)[:, None]
        np.testing.assert_allclose(seg, a + t * (b - a), atol=1e-12)


def test_densify_rejects_bad_resolution():
    with pytest.raises(InputError, match="resolution"):
        densify(random_path(0), 0.0)


def test_linear_time_parameterisation_meets_the_velocity_limits_tightly():
    path = random_path(2)
    v_max = np.linspace(0.5, 2.0, 7)
    t = time_parameterize(path, v_max)
    assert t.shape == (len(path),) and t[0] == 0.0 and np.all(np.diff(t) > 0)
    vel = np.abs(np.diff(path, axis=0)) / np.diff(t)[:, None]
    assert np.all(vel <= v_max * (1 + 1e-9))
    np.testing.assert_allclose((vel / v_max).max(axis=1), 1.0)  # no slower than needed


def simulate_min_time(V, A, dt=1e-6):
    """Rest-to-rest unit move under |s'| <= V, |s''| <= A, stepped numerically.

    The time-optimal profile is symmetric, so: accelerate at A (capped at V) up to s = 1/2, then
    double the time. Returns (duration, peak speed).
    """
    s = v = t = 0.0
    while s < 0.5:
        v_next = min(v + A * dt, V)
        s += 0.5 * (v + v_next) * dt
        v = v_next
        t += dt
    return 2.0 * t, v


@pytest.mark.slow
def test_trapezoidal_parameterisation_meets_velocity_and_acceleration_limits():
    path = np.array([[0.0, 0.0, 0.0], [2.0, 0.5, -0.1], [2.0, 0.5, -0.1], [2.05, 0.4, 0.0]])
    v_max = np.array([1.0, 0.8, 2.0])
    a_max = np.array([2.0, 0.5, 4.0])
    t = time_parameterize(path, v_max, a_max)
    assert t[0] == 0.0 and np.all(np.diff(t) >= 0) and t[2] == t[1]  # repeated waypoint: 0 s
    regimes = []
    for i in (0, 2):
        D = np.abs(path[i + 1] - path[i])
        T = t[i + 1] - t[i]
        with np.errstate(divide="ignore"):
            V, A = np.min(v_max / D), np.min(a_max / D)
        t_sim, peak = simulate_min_time(V, A)
        assert T == pytest.approx(t_sim, abs=1e-4)
        assert np.all(D * peak <= v_max * (1 + 1e-6)) and np.all(D * A <= a_max * (1 + 1e-9))
        assert np.all(D / T <= v_max)  # linear interpolation between stamps is slower still
        regimes.append("trapezoid" if peak >= V * (1 - 1e-9) else "triangle")
    assert regimes == ["trapezoid", "triangle"]  # both profile shapes are exercised


def test_time_parameterize_rejects_bad_limits():
    with pytest.raises(InputError, match="v_max"):
        time_parameterize(random_path(0), np.zeros(7))
    with pytest.raises(InputError, match="a_max"):
        time_parameterize(random_path(0), 1.0, -np.ones(7))


def test_trajectory_is_frozen_and_serialises():
    path = random_path(3, k=4, n=3)
    times = time_parameterize(path, 1.0)
    traj = Trajectory(path, [0.08, 0.08, 0.02, 0.02], np.array([False, False, True, True]), times)
    assert len(traj) == 4 and traj.n_joints == 3 and traj.duration == pytest.approx(times[-1])
    with pytest.raises(ValueError):
        traj.waypoints[0, 0] = 1.0
    data = json.loads(json.dumps(trajectory_json(traj)))
    again = Trajectory(
        data["waypoints"], data["gripper_width"], np.array(data["holding"]), data["times"]
    )
    np.testing.assert_array_equal(again.waypoints, traj.waypoints)
    np.testing.assert_array_equal(again.holding, traj.holding)
    np.testing.assert_array_equal(again.times, traj.times)
    const = Trajectory.from_path(path, 0.05, True)
    assert const.times is None and const.holding.all() and np.all(const.gripper_width == 0.05)
    with pytest.raises(InputError, match="times must have shape"):
        Trajectory(path, 0.0, np.zeros(4, bool), times[:3])
    with pytest.raises(InputError, match="non-decreasing"):
        Trajectory(path, 0.0, np.zeros(4, bool), times[::-1])
    with pytest.raises(InputError, match="bool"):
        Trajectory(path, 0.0, np.zeros(4), times)


def test_action_trajectory_checks_its_shapes_and_writes_plain_strings():
    from lowlevel.trajectory import ActionTrajectory, MotionSegment, SegmentKind

    base = Trajectory(np.zeros((3, 2)), np.full(3, 0.08), np.zeros(3, dtype=bool), [0, 1, 2])
    seg = MotionSegment(0, 1, "free", 0, 2, 0.1, method="straight")
    assert seg.kind is SegmentKind.FREE
    traj = ActionTrajectory(base, [-1, -1, -1], [0, -1, 1], [seg])
    assert len(traj) == 3 and traj.q.shape == (3, 2) and not traj.keypose.flags.writeable
    data = json.loads(json.dumps(trajectory_json(traj)))
    assert data["segments"] == [
        {"from": 0, "to": 1, "kind": "free", "start": 0, "end": 2, "planning_time_s": 0.1,
         "method": "straight"}
    ]  # fmt: skip
    with pytest.raises(InputError, match=r"keypose must have shape \(3,\)"):
        ActionTrajectory(base, [-1, -1, -1], [0, 1], [seg])
    with pytest.raises(InputError, match="ends at waypoint 5 of 3"):
        ActionTrajectory(base, [-1, -1, -1], [0, -1, 1], [MotionSegment(0, 1, "free", 0, 5)])
    with pytest.raises(ValueError):
        MotionSegment(0, 1, "teleport", 0, 1)


def test_time_parameterize_with_the_jaw_width_as_a_coordinate():
    from lowlevel.trajectory import time_parameterize

    q = np.array([[0.0, 0.0], [0.0, 0.0], [0.5, 0.0], [0.5, 0.0]])
    w = np.array([0.08, 0.02, 0.02, 0.08])
    v = np.array([1.0, 1.0])
    t = time_parameterize(q, v, widths=w, width_speed=0.4)
    np.testing.assert_allclose(np.diff(t), [0.06 / 0.4, 0.5, 0.06 / 0.4])
    # without the widths the jaw steps take no time
    np.testing.assert_allclose(np.diff(time_parameterize(q, v)), [0.0, 0.5, 0.0])
    # rest to rest with an acceleration limit equal to the speed limit: T = 2 sqrt(d / a)
    ta = time_parameterize(q, v, a_max=v, widths=w, width_speed=0.4)
    assert np.diff(ta)[0] == pytest.approx(2 * np.sqrt(0.06 / 0.4))
    with pytest.raises(InputError, match="width_speed"):
        time_parameterize(q, v, widths=w)
    with pytest.raises(InputError, match="widths"):
        time_parameterize(q, v, widths=w[:2], width_speed=0.4)


def test_runs_start_and_stop_smoothly_within_the_limits():
    """time_parameterize_runs: joint speeds (by finite differences of a fine resampling) stay
    within v_max and accelerations within a_max; the path is at rest at every rest; a
    repeated waypoint lasts its dwell."""
    from lowlevel.trajectory import time_parameterize_runs

    rng = np.random.default_rng(3)
    steps = rng.normal(scale=0.05, size=(40, 3)).cumsum(axis=0)
    line = np.linspace([0.0, 0.0, 0.0], [0.6, -0.4, 0.2], 30)
    Q = np.vstack([line, line[-1:], line[-1] + steps * 0.1])  # a repeated waypoint at 30
    v_max, a_max = np.array([1.0, 2.0, 1.5]), np.array([3.0, 3.0, 3.0])
    dwell = np.zeros(len(Q) - 1)
    dwell[29] = 0.25
    t = time_parameterize_runs(Q, v_max, a_max, rests=[29, 30], dwell=dwell)
    assert t[0] == 0.0 and np.all(np.diff(t) >= 0.0)
    assert t[30] - t[29] == pytest.approx(0.25)
    # the first run (a straight line): per-interval speeds, and their changes between
    # neighbouring intervals over the time between the intervals' midpoints
    dt = np.diff(t[:30])
    v = np.diff(Q[:30], axis=0) / dt[:, None]
    assert np.all(np.abs(v) <= v_max * (1 + 1e-9))
    acc = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    assert np.all(np.abs(acc) <= a_max * (1 + 1e-6))
    # it starts and ends at rest: the first and last intervals are the slowest
    speed = np.linalg.norm(v, axis=1)
    assert speed[0] < 0.5 * speed.max() and speed[-1] < 0.5 * speed.max()
    # the constant-velocity timing of the same path is shorter: the ramps cost time
    base = time_parameterize(Q[:30], v_max)
    assert t[29] > base[-1]
