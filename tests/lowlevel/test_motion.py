import math
import time

import numpy as np
import pytest

from lowlevel.errors import InputError, LowLevelError
from lowlevel.motion import (
    JointPath,
    MotionFailure,
    MotionParams,
    plan_joint_motion,
    shortcut_path,
)
from lowlevel.motion_validity import coarse_to_fine

RES = 0.02  # the planner resolution used throughout (the MotionParams default)


class BoxWorld:
    """A point in joint space among open axis-aligned boxes ``(m, 2, n)`` (lower, upper)."""

    def __init__(self, boxes):
        self.boxes = np.asarray(boxes, dtype=float)

    def __call__(self, q):
        inside = np.all((q > self.boxes[:, 0]) & (q < self.boxes[:, 1]), axis=1)
        return not bool(inside.any())

    def depth(self, q):
        """How far ``q`` is inside the deepest box (0 when valid): an independent measure."""
        d = np.minimum(q - self.boxes[:, 0], self.boxes[:, 1] - q).min(axis=1)
        return float(max(0.0, d.max()))


class ShellWorld:
    """Invalid between radii ``r_in`` and ``r_out`` around ``centre``: the inside is unreachable."""

    def __init__(self, centre, r_in, r_out, delay_s=0.0):
        self.centre = np.asarray(centre, dtype=float)
        self.r_in, self.r_out, self.delay_s = r_in, r_out, delay_s

    def __call__(self, q):
        if self.delay_s:
            time.sleep(self.delay_s)
        r = np.linalg.norm(q - self.centre)
        return not (self.r_in < r < self.r_out)


def wall_boxes(n, margin=0.0):
    """A slab around q0 = 0 that blocks the straight line between q0 = -1 and q0 = +1 for q1 < 1."""
    lo = np.full(n, -10.0)
    hi = np.full(n, 10.0)
    lo[0], hi[0] = -0.15, 0.15
    hi[1] = 1.0
    box = np.stack([lo - margin, hi + margin])
    return box[None]


def make_wall_world(n, margin=0.0):
    return BoxWorld(wall_boxes(n, margin))


def dense(path, res):
    """Independent subdivision: each segment split into ceil(len / res) equal steps."""
    pts = [path[0]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        k = max(1, math.ceil(np.linalg.norm(b - a) / res))
        pts += [a + (b - a) * i / k for i in range(1, k + 1)]
    return np.array(pts)


def endpoints(n):
    qs, qg = np.zeros(n), np.zeros(n)
    qs[0], qg[0] = -1.0, 1.0
    return qs, qg


BOUNDS7 = (np.full(7, -np.pi), np.full(7, np.pi))


def test_free_space_motion_is_the_straight_line():
    world = make_wall_world(7)
    qs = np.array([-1.0, 1.5, 0.3, -0.2, 0.0, 0.5, 1.0])
    qg = np.array([1.0, 1.6, -0.3, 0.2, 0.4, -0.5, 0.0])
    res = plan_joint_motion(world, qs, qg, *BOUNDS7, label="free")
    assert isinstance(res, JointPath) and res.method == "straight" and res.label == "free"
    np.testing.assert_array_equal(res.waypoints, np.stack([qs, qg]))
    length = np.linalg.norm(qg - qs)
    assert res.length_before_simplify == pytest.approx(length)
    assert res.length_after_simplify == pytest.approx(length)
    # both endpoints plus every interior point of a ceil(length / RES)-step subdivision
    assert res.n_validity_checks == 2 + math.ceil(length / RES) - 1
    assert all(world(q) for q in dense(res.waypoints, RES / 5))


@pytest.mark.parametrize("n", [2, 7])
def test_motion_around_a_wall(n):
    world = make_wall_world(n)
    lower, upper = np.full(n, -2.0), np.full(n, 2.0)
    qs, qg = endpoints(n)
    assert not all(world(q) for q in dense(np.stack([qs, qg]), RES))  # the straight line is blocked
    res = plan_joint_motion(world, qs, qg, lower, upper, MotionParams(seed=1), label="around")
    assert isinstance(res, JointPath), res
    assert res.method == "rrtconnect+simplify"
    np.testing.assert_array_equal(res.waypoints[0], qs)
    np.testing.assert_array_equal(res.waypoints[-1], qg)
    assert np.all(res.waypoints >= lower) and np.all(res.waypoints <= upper)
    fine = dense(res.waypoints, RES / 10)
    # valid wherever the planner checked (RES), and between those points at most RES / 2 deep
    assert all(world(q) for q in dense(res.waypoints, RES))
    assert max(world.depth(q) for q in fine) <= RES / 2
    # it goes around: some point passes the wall's end (q1 >= 1) while crossing q0 = 0
    crossing = fine[np.abs(fine[:, 0]) < 0.15]
    assert len(crossing) > 0 and np.all(crossing[:, 1] >= 1.0 - RES / 2)
    length = np.sum(np.linalg.norm(np.diff(res.waypoints, axis=0), axis=1))
    assert res.length_after_simplify == pytest.approx(length)
    assert res.length_after_simplify <= res.length_before_simplify + 1e-12
    assert res.n_validity_checks > len(dense(res.waypoints, RES))


def test_a_margin_of_half_the_resolution_keeps_the_true_obstacle_clear():
    n = 7
    truth = make_wall_world(n)
    padded = make_wall_world(n, margin=RES / 2)
    qs, qg = endpoints(n)
    for seed in range(3):
        res = plan_joint_motion(padded, qs, qg, *BOUNDS7, MotionParams(seed=seed))
        assert isinstance(res, JointPath)
        assert all(truth(q) for q in dense(res.waypoints, RES / 20))


def test_same_seed_gives_identical_waypoints():
    n = 7
    world = make_wall_world(n)
    qs, qg = endpoints(n)
    a = plan_joint_motion(world, qs, qg, *BOUNDS7, MotionParams(seed=5))
    other = plan_joint_motion(world, qs, qg, *BOUNDS7, MotionParams(seed=6))
    b = plan_joint_motion(world, qs, qg, *BOUNDS7, MotionParams(seed=5))
    assert isinstance(a, JointPath) and isinstance(b, JointPath) and isinstance(other, JointPath)
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert a.n_validity_checks == b.n_validity_checks
    assert a.length_before_simplify == b.length_before_simplify
    assert a.waypoints.shape != other.waypoints.shape or not np.array_equal(
        a.waypoints, other.waypoints
    )


def test_without_simplification_the_raw_path_is_returned():
    n = 2
    world = make_wall_world(n)
    qs, qg = endpoints(n)
    params = MotionParams(seed=2, simplify=False)
    res = plan_joint_motion(world, qs, qg, np.full(n, -2.0), np.full(n, 2.0), params)
    assert isinstance(res, JointPath) and res.method == "rrtconnect"
    assert res.length_before_simplify == res.length_after_simplify
    assert all(world(q) for q in dense(res.waypoints, RES))


def test_an_enclosed_goal_fails_within_the_time_limit():
    goal = np.array([0.5, 0.5])
    world = ShellWorld(goal, 0.1, 0.2)
    params = MotionParams(time_limit=0.3)
    t = time.perf_counter()
    res = plan_joint_motion(
        world, [-0.5, -0.5], goal, [-1, -1], [1, 1], params, label="place->retreat"
    )
    elapsed = time.perf_counter() - t
    assert isinstance(res, MotionFailure)
    assert res.segment == "place->retreat" and "place->retreat" in str(res)
    assert "time_limit" in res.reason
    assert 0.3 <= res.time_s <= elapsed < 0.3 + 0.15
    assert res.n_validity_checks > 0


def test_a_slow_validity_function_cannot_overrun_the_budget():
    goal = np.array([0.5, 0.5])
    world = ShellWorld(goal, 0.1, 0.2, delay_s=0.002)
    t = time.perf_counter()
    res = plan_joint_motion(world, [-0.5, -0.5], goal, [-1, -1], [1, 1], MotionParams(0.2))
    assert isinstance(res, MotionFailure)
    assert time.perf_counter() - t < 0.2 + 0.1


def test_invalid_endpoints_raise_naming_the_endpoint():
    world = make_wall_world(2)
    lo, hi = [-2, -2], [2, 2]
    with pytest.raises(LowLevelError, match=r"seg1: q_start is invalid"):
        plan_joint_motion(world, [0.0, 0.0], [1.0, 0.0], lo, hi, label="seg1")
    with pytest.raises(LowLevelError, match=r"q_goal is invalid"):
        plan_joint_motion(world, [1.0, 0.0], [0.0, 0.0], lo, hi)
    with pytest.raises(InputError, match=r"q_goal is outside the joint bounds: joint 1"):
        plan_joint_motion(world, [1.0, 0.0], [1.0, 2.5], lo, hi)
    with pytest.raises(InputError, match=r"q_start must have shape \(2,\)"):
        plan_joint_motion(world, [1.0, 0.0, 0.0], [1.0, 1.0], lo, hi)
    with pytest.raises(InputError, match=r"non-finite"):
        plan_joint_motion(world, [1.0, np.nan], [1.0, 1.0], lo, hi)
    with pytest.raises(InputError, match=r"joint 0 has lower bound"):
        plan_joint_motion(world, [1.0, 0.0], [1.0, 1.0], [3, -2], hi)
    with pytest.raises(InputError, match=r"MotionParams.time_limit"):
        MotionParams(time_limit=0.0)
    with pytest.raises(InputError, match=r"MotionParams.seed"):
        MotionParams(seed=-1)


def test_endpoints_a_hair_outside_the_bounds_are_clipped():
    world = make_wall_world(2)
    res = plan_joint_motion(world, [1.0, 2.0 + 1e-12], [1.0, -2.0], [-2, -2], [2, 2])
    assert isinstance(res, JointPath)
    np.testing.assert_array_equal(res.waypoints, [[1.0, 2.0], [1.0, -2.0]])


def _raises_off_the_line(q):
    if abs(q[1]) > 0.05:
        raise RuntimeError("model not loaded")
    return abs(q[0]) > 0.15


def test_an_exception_in_is_valid_becomes_a_low_level_error():
    with pytest.raises(LowLevelError, match=r"is_valid raised RuntimeError: model not loaded"):
        plan_joint_motion(_raises_off_the_line, [-1.0, 0.0], [1.0, 0.0], [-2, -2], [2, 2])


def test_a_simplified_path_failing_the_dense_recheck_falls_back_to_the_raw_path(monkeypatch):
    import lowlevel.motion as motion

    world = make_wall_world(2)
    qs, qg = endpoints(2)
    raw = np.array([qs, [-1.0, 1.5], [1.0, 1.5], qg])
    through_wall = np.array([qs, [0.0, 0.5], qg])  # what a broken simplifier might return
    monkeypatch.setattr(motion, "_rrtconnect", lambda *args: (raw, through_wall, "EXACT"))
    res = plan_joint_motion(world, qs, qg, [-2, -2], [2, 2])
    assert isinstance(res, JointPath) and res.method == "rrtconnect"
    np.testing.assert_array_equal(res.waypoints, raw)
    assert res.length_after_simplify == res.length_before_simplify
    bad_raw = np.array([qs, [0.0, 0.9], qg])
    monkeypatch.setattr(motion, "_rrtconnect", lambda *args: (bad_raw, None, "EXACT"))
    res = plan_joint_motion(world, qs, qg, [-2, -2], [2, 2], label="broken")
    assert isinstance(res, MotionFailure) and "dense validity recheck" in res.reason


# --------------------------------------------------------------------------------------------
# batched validity, the simplifier


class BatchBoxWorld(BoxWorld):
    """BoxWorld with a vectorised ``batch`` method that records the stacks it is given."""

    def __init__(self, boxes, stop_at_first=False):
        super().__init__(boxes)
        self.stop_at_first = stop_at_first
        self.stacks = []

    def batch(self, Q):
        Q = np.asarray(Q)
        self.stacks.append(Q.shape)
        inside = np.all((Q[:, None] > self.boxes[:, 0]) & (Q[:, None] < self.boxes[:, 1]), axis=2)
        ok = ~inside.any(axis=1)
        if self.stop_at_first and not ok.all():
            ok[int(np.flatnonzero(~ok)[0]) :] = False
        return ok


@pytest.mark.parametrize("stop_at_first", [False, True])
def test_a_batched_checker_gives_the_same_motion(stop_at_first):
    n = 7
    boxes = wall_boxes(n)
    qs, qg = endpoints(n)
    for seed in (1, 4):
        params = MotionParams(seed=seed)
        single = plan_joint_motion(BoxWorld(boxes), qs, qg, *BOUNDS7, params)
        world = BatchBoxWorld(boxes, stop_at_first)
        batched = plan_joint_motion(world, qs, qg, *BOUNDS7, params, is_valid_batch=world.batch)
        assert isinstance(single, JointPath) and isinstance(batched, JointPath)
        assert batched.method == single.method == "rrtconnect+simplify"
        np.testing.assert_array_equal(batched.waypoints, single.waypoints)
        assert batched.length_before_simplify == single.length_before_simplify
        # the batched run checked whole stacks of states (edges, shortcuts, the recheck) ...
        assert len(world.stacks) > 0 and max(k for k, _ in world.stacks) > 10
        assert all(m == n for _, m in world.stacks)
        # ... at least the dense recheck of the result, in one call
        assert (len(dense(batched.waypoints, RES)), n) in world.stacks
        assert all(world(q) for q in dense(batched.waypoints, RES))


def test_the_straight_line_is_one_batched_stage_sequence():
    world = BatchBoxWorld(wall_boxes(7))
    qs = np.array([-1.0, 1.5, 0.3, -0.2, 0.0, 0.5, 1.0])
    qg = np.array([1.0, 1.6, -0.3, 0.2, 0.4, -0.5, 0.0])
    res = plan_joint_motion(world, qs, qg, *BOUNDS7, is_valid_batch=world.batch)
    assert isinstance(res, JointPath) and res.method == "straight"
    m = math.ceil(np.linalg.norm(qg - qs) / RES)
    # interior states only (the endpoints are checked with is_valid), in stages
    assert sum(k for k, _ in world.stacks) == m - 1
    assert res.n_validity_checks == 2 + m - 1
    assert len(world.stacks) <= len(motion_module().STAGES) + 1


def motion_module():
    import lowlevel.motion_validity as motion

    return motion


def test_batched_checker_errors_name_the_segment():
    qs, qg = endpoints(2)
    world = make_wall_world(2)

    def wrong_shape(Q):
        return np.ones((len(Q), 1), dtype=bool)

    def broken(Q):
        raise ValueError("batch model missing")

    with pytest.raises(LowLevelError, match=r"seg: is_valid_batch must return \(\d+,\) flags"):
        plan_joint_motion(world, qs, qg, [-2, -2], [2, 2], label="seg", is_valid_batch=wrong_shape)
    with pytest.raises(LowLevelError, match=r"seg: is_valid_batch raised ValueError: batch model"):
        plan_joint_motion(world, qs, qg, [-2, -2], [2, 2], label="seg", is_valid_batch=broken)
    with pytest.raises(InputError, match=r"is_valid_batch must be callable"):
        plan_joint_motion(world, qs, qg, [-2, -2], [2, 2], is_valid_batch=3)


def test_the_simplifier_budget_is_only_a_cap():
    """A fixed number of shortcut attempts: a larger simplify_time changes nothing."""
    n = 7
    world = make_wall_world(n)
    qs, qg = endpoints(n)
    a = plan_joint_motion(world, qs, qg, *BOUNDS7, MotionParams(seed=2, simplify_time=0.5))
    b = plan_joint_motion(world, qs, qg, *BOUNDS7, MotionParams(seed=2, simplify_time=50.0))
    np.testing.assert_array_equal(a.waypoints, b.waypoints)
    assert a.n_validity_checks == b.n_validity_checks
    raw = plan_joint_motion(world, qs, qg, *BOUNDS7, MotionParams(seed=2, simplify=False))
    assert raw.length_after_simplify == a.length_before_simplify
    assert a.length_after_simplify < a.length_before_simplify


def test_shortcut_path_shortens_a_detour_and_stays_valid():
    world = make_wall_world(2)
    # a zigzag detour around the wall's end (q1 >= 1 at q0 = 0), every piece valid
    detour = np.array(
        [[-1.0, 0.0], [-1.2, 0.8], [-0.6, 1.6], [-0.2, 1.1], [0.3, 1.9], [0.9, 1.2], [1.0, 0.0]]
    )
    assert all(world(q) for q in dense(detour, RES))
    length = np.sum(np.linalg.norm(np.diff(detour, axis=0), axis=1))
    out = shortcut_path(world, detour, RES, attempts=30, seed=0)
    again = shortcut_path(world, detour, RES, attempts=30, seed=0, is_valid_batch=batch_of(world))
    np.testing.assert_array_equal(out, again)  # same seed, same path, batched or not
    np.testing.assert_array_equal(out[0], detour[0])
    np.testing.assert_array_equal(out[-1], detour[-1])
    assert all(world(q) for q in dense(out, RES))
    short = np.sum(np.linalg.norm(np.diff(out, axis=0), axis=1))
    assert short < 0.85 * length
    # no shorter than going over the wall's end: |(-1,0)->(0,1)| + |(0,1)->(1,0)|
    assert short >= 2 * np.sqrt(2) - RES
    # vertex reduction alone: in free space a polyline collapses to its two ends
    free = np.array([[-1.0, -1.0], [-0.5, -1.5], [-0.3, -1.2], [-0.2, -1.9]])
    np.testing.assert_array_equal(shortcut_path(world, free, RES, attempts=0), free[[0, -1]])
    with pytest.raises(InputError, match=r"path: waypoints must have shape"):
        shortcut_path(world, detour[:1], RES)
    with pytest.raises(InputError, match=r"attempts must be an integer"):
        shortcut_path(world, detour, RES, attempts=-1)


def batch_of(world):
    return lambda Q: np.array([world(q) for q in Q])


def test_coarse_to_fine_visits_every_interior_index_spread_out():
    for m in range(1, 130):
        order = coarse_to_fine(m)
        assert sorted(order.tolist()) == list(range(1, m))
        if m >= 8:  # the first three states split the piece into quarters (rounded)
            cuts = np.sort(np.concatenate(([0, m], order[:3])))
            assert np.max(np.diff(cuts)) <= math.ceil(m / 4) + 1
