"""The validator's pad contact model on a plan built here (the Panda pick-and-place of
``test_validate``): the object may reach 1 mm deep into the fingers through their pads, not
more, and the depth is computed exactly."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from midlevel.gripper import PAD_COMPLIANCE as PLANNER_PAD_COMPLIANCE
from midlevel.objects import load_object
from tamp.checks.validate import PAD_COMPLIANCE, load_plan_robot
from tamp.checks.validate.grasp import finger_penetration, grasp_contact_problem, hand_overlaps
from tests.midlevel.test_grasps_rough import _ray_hits
from tests.tamp.checks.test_validate import WIDTH, Kinematics, build_plan, check, set_grasp_width
from tests.text import assert_contains_close


@pytest.fixture(scope="module")
def plan():
    return build_plan(Kinematics())


@pytest.fixture(scope="module")
def robot(plan):
    return load_plan_robot(plan["robot"])


def _bar_extent(plan) -> tuple[float, float]:
    """How far puzzle_l's surface lies from the grasp's TCP along +y and -y of the TCP (m), by
    casting lines parallel to the jaw axis through the pad rectangle on the mesh (the bar's
    faces are flat across the pads)."""
    obj = load_object("puzzle_l")
    mesh = trimesh.Trimesh(obj.vertices, obj.faces)
    T = np.array(plan["actions"][0]["grasps"][0]["grasp"])
    xz = np.array(
        [[x, 0.0, z] for x in np.linspace(-8e-3, 8e-3, 5) for z in np.linspace(-8e-3, 8e-3, 5)]
    )
    origins = xz @ T[:3, :3].T + T[:3, 3]
    out = []
    for sign in (1.0, -1.0):
        hits = _ray_hits(mesh, origins, np.tile(sign * T[:3, 1], (len(origins), 1)))
        hits = hits[np.isfinite(hits)]  # (the pad overhangs the bar's top by 0.8 mm)
        assert len(hits) >= 20 and np.ptp(hits) < 1e-8  # flat under the pad
        out.append(float(hits[0]))
    return out[0], out[1]


def test_planner_and_validator_share_the_compliance():
    assert PAD_COMPLIANCE == PLANNER_PAD_COMPLIANCE == 1e-3


@pytest.mark.parametrize(("sink", "ok"), [(0.0, True), (8e-4, True), (1.3e-3, False)])
def test_pads_may_sink_up_to_the_compliance(plan, robot, sink, ok):
    plus, minus = _bar_extent(plan)
    assert plus + minus == pytest.approx(WIDTH, abs=1e-8)
    assert plus == pytest.approx(minus, abs=1e-8)  # the grasp is centred on the bar
    width = WIDTH - 2.0 * sink  # each pad sinks `sink` into the bar
    p = set_grasp_width(plan, width)
    obj = p["objects"]["puzzle_l"]["geometry"]
    V, F = np.array(obj["vertices"]), np.array(obj["faces"])
    T = np.array(p["actions"][0]["grasps"][0]["grasp"])
    gripper = robot.gripper
    depth = finger_penetration(V, F, T @ gripper.T_tcp_jaw(), gripper, width)
    assert depth == pytest.approx(sink, abs=1e-8)
    problem = grasp_contact_problem(V, F, T, gripper, width, "puzzle_l")
    report = check(p, robot)
    if ok:
        assert problem == ""
        assert report.ok, report.summary()
    else:
        assert_contains_close(problem, "penetrate puzzle_l by 1.30 mm")
        assert report.kinds() == {"grasp-width"}
        assert_contains_close(report.violations[0].detail, "1.30 mm")


@pytest.mark.parametrize(("push", "parts"), [(0.025, []), (0.032, ["palm"])])
def test_the_palm_must_not_overlap_the_object(plan, robot, push, parts):
    """The hand pushed ``push`` (m) further along its approach axis: the palm's underside,
    37.4 mm behind the TCP, clears the 20 mm bar at 25 mm and sinks 3 mm into it at 32 mm."""
    obj = plan["objects"]["puzzle_l"]["geometry"]
    V, F = np.array(obj["vertices"]), np.array(obj["faces"])
    T = np.array(plan["actions"][0]["grasps"][0]["grasp"])
    T[:3, 3] += push * T[:3, 2]
    gripper = robot.gripper
    assert hand_overlaps(V, F, T @ gripper.T_tcp_jaw(), gripper, WIDTH) == parts
