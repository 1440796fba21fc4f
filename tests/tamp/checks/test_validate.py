"""The independent plan validator: a hand-built valid Panda pick-and-place and corrupted copies.

The plans are built here from scratch: a damped least-squares IK written on pinocchio gives the
configurations, straight Cartesian lines (5 mm steps) join pregrasp, grasp and lift, and
straight joint-space segments join the rest.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pinocchio as pin
import pytest

from lowlevel.robot_loading import example_robot_data_dir
from lowlevel.transform import invert, make_transform, rotation_about_axis
from tamp.checks.validate import ValidationReport, load_plan_robot, validate_plan
from tamp.formats import PLAN_FORMAT
from tamp.tools.cli import main
from tests.text import assert_contains_close, assert_text_close


def _geometry(name: str) -> dict:
    """A plan ``geometry`` entry of a catalogue object (the plan carries its mesh)."""
    from midlevel.objects import load_object
    from tamp.core.plan_io import mesh_json

    obj = load_object(name)
    return mesh_json(obj.vertices, obj.faces)


def _panda_gripper() -> dict:
    """The plan's description of the Panda hand (in the URDF)."""
    from midlevel.gripper import get_gripper
    from tamp.core.plan_io import gripper_json

    return gripper_json(get_gripper("panda"), robot=None)


URDF = example_robot_data_dir() / "robots" / "panda_description" / "urdf" / "panda.urdf"
HOME = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])  # panda.srdf "default"
OPEN, WIDTH = 0.08, 0.02  # jaw widths (m): open, and the 20 mm bar of puzzle_l
KINDS = ("home", "pregrasp", "grasp", "lift", "lower", "place", "release", "home")
HOLDING = (False, False, True, True, True, True, False, False)
T_START = make_transform(None, [0.5, 0.0, 0.0])
T_GOAL = make_transform(rotation_about_axis([0, 0, 1], math.pi / 2), [0.45, 0.2, 0.0])


class Kinematics:
    """The test's own Panda kinematics and IK (pinocchio, damped least squares)."""

    def __init__(self) -> None:
        self.model = pin.buildModelFromUrdf(str(URDF))
        self.data = self.model.createData()
        self.tcp = self.model.getFrameId("panda_hand_tcp")
        self.lo = self.model.lowerPositionLimit[:7]
        self.hi = self.model.upperPositionLimit[:7]

    def full(self, q: np.ndarray) -> np.ndarray:
        x = np.zeros(self.model.nq)
        x[:7] = q
        x[7:] = OPEN / 2
        return x

    def frame(self, q: np.ndarray, name: str = "panda_hand_tcp") -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, self.full(q))
        return np.array(self.data.oMf[self.model.getFrameId(name)].homogeneous)

    def ik(self, T: np.ndarray, q0: np.ndarray) -> np.ndarray:
        target = pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())
        q = self.full(q0)
        for _ in range(500):
            pin.forwardKinematics(self.model, self.data, q)
            err = pin.log6(pin.updateFramePlacement(self.model, self.data, self.tcp).actInv(target))
            e = err.vector
            if np.linalg.norm(e) < 1e-10:
                break
            J = pin.computeFrameJacobian(self.model, self.data, q, self.tcp, pin.LOCAL)[:, :7]
            q[:7] = np.clip(
                q[:7] + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e), self.lo, self.hi
            )
        assert np.linalg.norm(e) < 1e-8, f"IK did not converge: {e}"
        return q[:7].copy()


def build_plan(
    kin: Kinematics, T_place: np.ndarray = T_GOAL, T_goal: np.ndarray | None = T_GOAL
) -> dict:
    """Pick puzzle_l at T_START with a top-down grasp across its 20 mm bar, put it at T_place."""
    R_down = kin.frame(HOME)[:3, :3]  # TCP z pointing down, jaw axis along world y
    T_object_tcp = make_transform(R_down, [0.01, -0.01, 0.012])
    up = make_transform(None, [0.0, 0.0, 0.05])
    T_grasp, T_put = T_START @ T_object_tcp, T_place @ T_object_tcp

    def line(Ta, Tb, q0, step=0.005):
        n = max(1, math.ceil(np.linalg.norm(Tb[:3, 3] - Ta[:3, 3]) / step))
        out = []
        for k in range(1, n + 1):
            T = Ta.copy()
            T[:3, 3] = Ta[:3, 3] + k / n * (Tb[:3, 3] - Ta[:3, 3])
            q0 = kin.ik(T, q0)
            out.append(q0)
        return out

    q_pre = kin.ik(up @ T_grasp, HOME)
    approach = line(up @ T_grasp, T_grasp, q_pre)
    retreat = line(T_grasp, up @ T_grasp, approach[-1])
    q_lower = kin.ik(up @ T_put, retreat[-1])
    down = line(up @ T_put, T_put, q_lower)
    release = line(T_put, up @ T_put, down[-1])
    # (kind, from key pose, to key pose, waypoints): the jaws close at the grasp (key pose
    # 2) and open at the place pose (5) in gripper segments of their own, the arm still
    pieces = [
        ("free", 0, 1, [q_pre]), ("cartesian", 1, 2, approach), ("gripper", 2, 2, [approach[-1]]),
        ("cartesian", 2, 3, retreat), ("free", 3, 4, [q_lower]), ("cartesian", 4, 5, down),
        ("gripper", 5, 5, [down[-1]]), ("cartesian", 5, 6, release), ("free", 6, 7, [HOME]),
    ]  # fmt: skip
    Q, kp_of, W, holding, segments = [HOME], [0], [OPEN], [False], []
    for kind, a, b, qs in pieces:
        start = len(Q) - 1
        for i, q in enumerate(qs):
            last = i == len(qs) - 1
            if kind == "gripper":  # closing ends at the key pose, opening leaves it
                key, held = (b, True) if b == 2 else (-1, False)
            elif last and not (kind == "cartesian" and b == 2):
                key, held = b, HOLDING[b]
            else:  # between key poses, or arrived at the grasp with the jaws still open
                key, held = -1, HOLDING[a] and HOLDING[b]
            Q.append(q)
            kp_of.append(key)
            holding.append(held)
            W.append(WIDTH if held else OPEN)
        segments.append({"from": a, "to": b, "kind": kind, "start": start, "end": len(Q) - 1})
    T_tcp_object = invert(T_object_tcp)
    keyposes = []
    for k, kind in enumerate(KINDS):
        q = Q[kp_of.index(k)]
        T_tcp = kin.frame(q)
        if kind in ("lift", "lower"):
            T_obj = T_tcp @ T_tcp_object
        else:
            T_obj = T_START if k <= 2 else T_place
        keyposes.append({
            "kind": kind, "q": [float(v) for v in q],
            "gripper_width": WIDTH if HOLDING[k] else OPEN,
            "object_pose": T_obj.tolist(), "tcp_pose": T_tcp.tolist(), "holding": HOLDING[k],
            "node": "start" if k <= 2 else "goal", "grasp": 0 if 0 < k < 7 else -1,
        })  # fmt: skip
    trajectory = {
        "q": np.array(Q).tolist(),
        "gripper_width": W,
        "holding": holding,
        "transfer": [0 if h else -1 for h in holding],
        "keypose": kp_of,
        "times": None,
        "segments": segments,
    }
    return {
        "format": PLAN_FORMAT,
        "robot": {
            "name": "panda",
            "urdf": "package://example-robot-data/robots/panda_description/urdf/panda.urdf",
            "tcp_frame": "panda_hand_tcp",
            "base_pose": np.eye(4).tolist(),
            "joint_names": [f"panda_joint{i}" for i in range(1, 8)],
            "home": HOME.tolist(),
            "gripper": _panda_gripper(),
            "config": "panda",
        },  # fmt: skip
        "world": {"table_z": 0.0, "friction": 0.3, "obstacles": []},
        "objects": {
            "puzzle_l": {
                "mesh": "puzzle_l",
                "start_pose": T_START.tolist(),
                "goal_pose": None if T_goal is None else T_goal.tolist(),
                "geometry": _geometry("puzzle_l"),
            }
        },
        "actions": [
            {
                "name": "move puzzle_l",
                "object": "puzzle_l",
                "regrasps": 0,
                "path": ["start", "goal"],
                "grasps": [{"grasp": T_object_tcp.tolist(), "width": WIDTH}],
                "keyposes": keyposes,
                "trajectory": trajectory,
            }
        ],  # fmt: skip
    }


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics()


@pytest.fixture(scope="module")
def plan(kin) -> dict:
    return build_plan(kin)


@pytest.fixture(scope="module")
def robot(plan):
    return load_plan_robot(plan["robot"])


def check(plan: dict, robot) -> ValidationReport:
    return validate_plan(plan, robot=robot)


def insert_waypoint(plan: dict, segment: int, q: np.ndarray) -> dict:
    """A copy of ``plan`` with ``q`` inserted before the last waypoint of trajectory segment
    ``segment`` (which must not hold the object)."""
    p = copy.deepcopy(plan)
    t = p["actions"][0]["trajectory"]
    i = t["segments"][segment]["end"]
    assert not t["holding"][i - 1] or not t["holding"][i]
    t["q"].insert(i, [float(v) for v in q])
    t["gripper_width"].insert(i, OPEN)
    t["holding"].insert(i, False)
    t["transfer"].insert(i, -1)
    t["keypose"].insert(i, -1)
    for sg in t["segments"]:
        sg["start"] += sg["start"] >= i
        sg["end"] += sg["end"] >= i
    return p


def set_grasp_width(plan: dict, width: float) -> dict:
    p = copy.deepcopy(plan)
    a = p["actions"][0]
    a["grasps"][0]["width"] = width
    for kp in a["keyposes"]:
        if kp["holding"]:
            kp["gripper_width"] = width
    t = a["trajectory"]
    t["gripper_width"] = [
        width if h else w for h, w in zip(t["holding"], t["gripper_width"], strict=True)
    ]
    return p


# --------------------------------------------------------------------------------------------
# the valid plan
# --------------------------------------------------------------------------------------------
def test_valid_pick_and_place_is_accepted(plan, robot):
    report = check(plan, robot)
    assert report.ok, report.summary()
    assert report.violations == ()
    assert report.motion_checked
    # every joint step between checked states is at most the resolution
    Q = np.array(plan["actions"][0]["trajectory"]["q"])
    steps = np.maximum(1, np.ceil(np.abs(np.diff(Q, axis=0)).max(axis=1) / 0.005))
    assert report.n_states_checked >= int(steps.sum()) + 1
    assert report.summary() == f"valid: {report.n_states_checked} states checked"


def test_key_poses_alone_are_a_coarse_path(plan, robot):
    p = copy.deepcopy(plan)
    del p["actions"][0]["trajectory"]
    report = check(p, robot)
    assert report.ok, report.summary()
    assert not report.motion_checked
    assert report.coarse_actions == (0,)
    assert "motion_checked=False" in report.summary()


def test_validator_builds_its_own_robot_when_none_is_given(plan):
    assert validate_plan(plan).ok


# --------------------------------------------------------------------------------------------
# corrupted plans
# --------------------------------------------------------------------------------------------
def test_waypoint_into_the_table_is_a_collision(plan, robot, kin):
    q = HOME.copy()
    q[1], q[3] = 1.2, -1.5  # lean forward and reach down: the hand goes below the table top
    assert kin.frame(q, "panda_hand")[2, 3] < 0.0
    report = check(insert_waypoint(plan, 8, q), robot)
    hits = [v for v in report.violations if v.kind == "collision"]
    assert hits and all(v.segment == "6->7 free" for v in hits)
    assert any(v.detail.startswith("panda_hand vs table") for v in hits)


def test_object_jumping_between_non_holding_key_poses(plan, robot):
    p = copy.deepcopy(plan)
    kp = p["actions"][0]["keyposes"][1]  # pregrasp
    kp["object_pose"][0][3] += 0.05
    report = check(p, robot)
    teleports = [v for v in report.violations if v.kind == "object-teleport"]
    assert {v.segment for v in teleports} == {"0->1 keyposes", "1->2 keyposes"}
    assert_contains_close(teleports[0].detail, "50.0 mm")


def test_final_object_pose_changed_is_a_teleport(plan, robot):
    p = copy.deepcopy(plan)
    p["actions"][0]["keyposes"][-1]["object_pose"][1][3] += 0.03
    report = check(p, robot)
    assert [v.segment for v in report.violations if v.kind == "object-teleport"] == [
        "6->7 keyposes"
    ]


def test_joint_beyond_its_limit(plan, robot):
    p = copy.deepcopy(plan)
    t = p["actions"][0]["trajectory"]
    i = t["segments"][3]["start"] + 3  # inside the cartesian retreat
    t["q"][i][3] = robot.q_upper[3] + 0.2  # panda_joint4 past its upper limit
    report = check(p, robot)
    limits = [v for v in report.violations if v.kind == "joint-limit"]
    assert len(limits) == 1
    assert limits[0].index == i and "panda_joint4" in limits[0].detail


def test_final_pose_off_the_goal(plan, robot):
    p = copy.deepcopy(plan)
    p["objects"]["puzzle_l"]["goal_pose"][0][3] += 0.02
    report = check(p, robot)
    assert report.kinds() == {"goal"}
    assert_contains_close(report.violations[0].detail, "20.0 mm")


def test_a_plan_without_actions_reaches_no_goal(plan, robot):
    """An empty action list leaves every object at its start: each object with a goal pose
    away from its start is a goal violation, measured against the goal independently."""
    p = copy.deepcopy(plan)
    p["actions"] = []
    report = check(p, robot)
    assert not report.ok and report.kinds() == {"goal"}, report.summary()
    (v,) = report.violations
    o = p["objects"]["puzzle_l"]
    e_p = np.linalg.norm(np.subtract(o["start_pose"], o["goal_pose"])[:3, 3])
    assert_contains_close(v.detail, f"puzzle_l ends {1000 * e_p:.1f} mm")
    assert v.detail.endswith("(no action moves it: it stays at its start)")
    # an object the plan does not mean to move has no goal in it: nothing to reach
    p["objects"]["puzzle_l"]["goal_pose"] = None
    assert check(p, robot).ok


def test_cli_fails_a_plan_without_actions(plan, tmp_path, capsys):
    p = copy.deepcopy(plan)
    p["actions"] = []
    path = tmp_path / "empty.json"
    path.write_text(json.dumps(p))
    assert main(["validate", str(path)]) == 1
    out = capsys.readouterr().out
    assert out.startswith("invalid: 1 violation(s)")
    assert "| goal | puzzle_l ends " in out


def test_self_collision(plan, robot, kin):
    q = HOME.copy()
    q[3], q[5] = -2.916, 0.852  # fold the hand back onto the robot's column
    tcp = kin.frame(q)[:3, 3]
    assert np.hypot(tcp[0], tcp[1]) < 0.05 and 0.2 < tcp[2] < 0.5  # the fingertips in the column
    report = check(insert_waypoint(plan, 8, q), robot)
    selfs = [v for v in report.violations if v.kind == "self-collision"]
    assert selfs and all(v.segment == "6->7 free" for v in selfs)
    assert any("finger" in v.detail for v in selfs)
    assert "collision" not in report.kinds()  # nothing reaches the table


def test_held_object_through_an_obstacle_box(plan, robot, kin, tmp_path):
    import trimesh

    box = tmp_path / "box.stl"
    cube = trimesh.creation.box(extents=[0.015, 0.015, 0.015])
    cube.export(box)
    a = plan["actions"][0]
    q_lift = np.array(a["keyposes"][3]["q"])
    q_lower = np.array(a["keyposes"][4]["q"])
    T_object_tcp = np.array(a["grasps"][0]["grasp"])
    # where the held object is halfway along the lift -> lower segment; the box overlaps its
    # far end (object x < -0.01), away from the fingers at x = 0.01
    T_obj = kin.frame((q_lift + q_lower) / 2) @ invert(T_object_tcp)
    p = copy.deepcopy(plan)
    pose = T_obj @ make_transform(None, [-0.02, 0.01, 0.01])
    p["world"]["obstacles"] = [
        {
            "name": "box",
            "mesh": str(box),
            "pose": pose.tolist(),
            "geometry": {"vertices": cube.vertices.tolist(), "faces": cube.faces.tolist()},
        }
    ]
    report = check(p, robot)
    hits = [v for v in report.violations if v.kind == "object-collision"]
    assert hits and all(v.segment == "3->4 free" for v in hits)
    assert hits[0].detail.startswith("puzzle_l vs box")
    assert "collision" not in report.kinds()  # the robot itself stays clear of the box


@pytest.mark.parametrize(("width", "words"), [(0.03, "do not touch"), (0.015, "penetrate")])
def test_wrong_grasp_width(plan, robot, width, words):
    report = check(set_grasp_width(plan, width), robot)
    assert report.kinds() == {"grasp-width"}
    assert words in report.violations[0].detail
    assert report.violations[0].segment == "keypose 2 (grasp)"


def test_width_inconsistent_with_the_grasp(plan, robot):
    p = copy.deepcopy(plan)
    p["actions"][0]["keyposes"][3]["gripper_width"] = 0.03  # lift key pose
    report = check(p, robot)
    assert [v.segment for v in report.violations] == ["keypose 3 (lift)"]
    assert report.kinds() == {"grasp-width"}


def test_object_released_in_the_air_is_unstable(kin, robot):
    T_air = make_transform(T_GOAL[:3, :3], [0.45, 0.2, 0.03])
    report = check(build_plan(kin, T_place=T_air, T_goal=None), robot)
    assert report.kinds() == {"unstable-release"}
    assert_contains_close(report.violations[0].detail, "30.0 mm above the table")
    # the same place pose is no better when it is the declared goal: goals are releases too
    report = check(build_plan(kin, T_place=T_air, T_goal=T_air), robot)
    assert report.kinds() == {"unstable-release"}
    assert report.violations[0].segment == "keypose 5 (place)"


def test_object_placed_into_the_table(kin, robot):
    T_sunk = make_transform(T_GOAL[:3, :3], [0.45, 0.2, -0.0015])  # fingertips still clear
    report = check(build_plan(kin, T_place=T_sunk, T_goal=T_sunk), robot)
    assert report.kinds() == {"object-collision"}
    assert report.violations[0].detail.startswith("puzzle_l vs table (released")


def test_start_pose_mismatch(plan, robot):
    p = copy.deepcopy(plan)
    p["actions"][0]["keyposes"][0]["object_pose"][0][3] += 0.01
    p["actions"][0]["keyposes"][1]["object_pose"][0][3] += 0.01
    p["actions"][0]["keyposes"][2]["object_pose"][0][3] += 0.01
    report = check(p, robot)
    assert "start" in report.kinds()


def test_tcp_pose_off_fk_is_a_keypose_violation(plan, robot):
    p = copy.deepcopy(plan)
    p["actions"][0]["keyposes"][4]["tcp_pose"][2][3] += 0.004  # lower key pose
    report = check(p, robot)
    kp = [v for v in report.violations if v.kind == "keypose"]
    assert [v.segment for v in kp] == ["keypose 4 (lower)", "keypose 4 (lower)"]
    assert "from FK(q)" in kp[0].detail


def test_missing_field_is_a_format_violation(plan, robot):
    p = copy.deepcopy(plan)
    del p["actions"][0]["keyposes"][2]["q"]
    report = check(p, robot)
    assert report.kinds() == {"format"}
    assert report.violations[0].detail == "actions[0].keyposes[2].q: missing required key"
    old = check({"format": "reorient-plan/1"}, robot)
    assert old.kinds() == {"format"}
    assert "plan format 'reorient-plan/1' is no longer read" in old.violations[0].detail


def test_ur5_model_matches_the_planners_kinematics():
    from lowlevel.robots import load_robot
    from midlevel.gripper import get_gripper
    from tamp.core.plan_io import gripper_json
    from tamp.core.robot_setup import hand_tool

    planner_robot = load_robot("ur5", tool=hand_tool(get_gripper("robotiq85")))
    spec = {
        "name": "ur5",
        "urdf": "package://example-robot-data/robots/ur_description/urdf/ur5_joint_limited_robot.urdf",
        "tcp_frame": "tool_tcp", "base_pose": np.eye(4).tolist(),
        "joint_names": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                        "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"],
        "gripper": gripper_json(get_gripper("robotiq85"), planner_robot), "config": "ur5",
    }  # fmt: skip
    model = load_plan_robot(spec)
    q = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.4])
    data = model.model.createData()
    pin.framesForwardKinematics(
        model.model, data, model.full_configurations(q[None], np.zeros(1))[0]
    )
    T = np.array(data.oMf[model.tcp_frame_id].homogeneous)
    np.testing.assert_allclose(T, planner_robot.fk(q), atol=1e-9)
    hand = {n for n, h in zip(model.geom_links, model.geom_hand, strict=True) if h}
    assert hand == {"body", "knuckle", "finger_left", "finger_right"}  # every part, no wrist


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------
def test_cli_valid_plan(plan, tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    out_json = tmp_path / "report.json"
    assert main(["validate", str(path), "--json", str(out_json)]) == 0
    assert capsys.readouterr().out.startswith("valid: ")
    data = json.loads(out_json.read_text())
    assert data["ok"] is True and data["violations"] == [] and data["n_states_checked"] > 0


def test_cli_corrupted_plan(plan, tmp_path, capsys):
    p = copy.deepcopy(plan)
    p["objects"]["puzzle_l"]["goal_pose"][0][3] += 0.02
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(p))
    assert main(["validate", str(path), "--resolution", "0.01"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("invalid: 1 violation(s)")
    assert_contains_close(out, "plan | end | 1 | goal | puzzle_l ends 20.0 mm")


def test_cli_missing_file(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error (input): plan file not found") and "\n" not in err


def test_cli_not_a_plan(tmp_path, capsys):
    path = tmp_path / "x.json"
    path.write_text(json.dumps({"hello": 1}))
    assert main(["validate", str(path)]) == 2
    assert "not a plan file" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# format, versions, references, resolution bound, goals of unmoved objects
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("resolution", [0.0, -1.0, math.nan, math.inf])
def test_resolution_must_be_positive_and_finite(plan, robot, resolution):
    from lowlevel.errors import InputError

    with pytest.raises(InputError, match="resolution must be a positive finite number"):
        validate_plan(plan, resolution=resolution, robot=robot)


def test_tiny_resolution_is_bounded_before_allocating(plan, robot):
    from lowlevel.errors import InputError
    from tamp.checks.validate import MAX_REPLAY_STATES

    with pytest.raises(InputError) as info:
        validate_plan(plan, resolution=1e-9, robot=robot)
    message = str(info.value)
    assert message.startswith("resolution 1e-09 rad gives ")
    n = int(message.split(" gives ")[1].split(" ")[0].replace(",", ""))
    assert n > MAX_REPLAY_STATES and f"maximum of {MAX_REPLAY_STATES:,}" in message


def test_cli_tiny_or_bad_resolution_is_one_input_error(plan, tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    assert main(["validate", str(path), "--resolution", "1e-9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error (input): --resolution 1e-09 rad gives ") and err.count("\n") == 1
    assert "above the maximum of 2,000,000" in err
    assert main(["validate", str(path), "--resolution", "inf"]) == 2
    assert "positive finite" in capsys.readouterr().err


@pytest.mark.parametrize(
    "version, words",
    [
        ("reorient-plan/1", "plan format 'reorient-plan/1' is no longer read (this version reads "
         "'reorient-plan/6')"),
        ("reorient-plan/9", "not a plan file of a known version: format 'reorient-plan/9'"),
    ],
)  # fmt: skip
def test_cli_other_plan_versions_are_input_errors(plan, tmp_path, capsys, version, words):
    p = copy.deepcopy(plan)
    p["format"] = version
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(p))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error (input): {path}: {words}") and err.count("\n") == 1


def _corrupt(plan, edit):
    p = copy.deepcopy(plan)
    edit(p)
    return p


@pytest.mark.parametrize(
    "edit, detail",
    [
        (
            lambda p: p["actions"][0]["keyposes"][1].update(knd="grasp"),
            "actions[0].keyposes[1].knd: unknown key (did you mean 'kind'?)",
        ),
        (
            lambda p: p["actions"][0]["trajectory"]["segments"][0].update(kind="jump"),
            "actions[0].trajectory.segments[0].kind: expected one of 'cartesian', 'free' or "
            "'gripper', got 'jump'",
        ),
        (
            lambda p: p["actions"][0]["grasps"][0]["grasp"][0].__setitem__(0, float("nan")),
            "actions[0].grasps[0].grasp[0][0]: expected a finite number, got nan",
        ),
        (
            lambda p: p["actions"][0]["keyposes"][0]["q"].pop(),
            "actions[0].keyposes[0].q: expected 7 joint values (the robot's arm), got 6",
        ),
        (
            lambda p: p["actions"][0]["trajectory"]["holding"].pop(),
            "actions[0].trajectory: holding: expected",
        ),
    ],
)
def test_malformed_actions_are_format_violations_naming_the_path(plan, robot, edit, detail):
    report = check(_corrupt(plan, edit), robot)
    assert report.kinds() == {"format"}, report.summary()
    assert report.violations[0].detail.startswith(detail), report.violations[0].detail


@pytest.mark.parametrize(
    "edit, detail",
    [
        (
            lambda p: p["objects"]["puzzle_l"].update(start=p["objects"]["puzzle_l"]["start_pose"]),
            "objects.puzzle_l.start: unknown key (did you mean 'start_pose'?)",
        ),
        (
            lambda p: p["objects"]["puzzle_l"]["start_pose"][0].__setitem__(1, 0.5),
            "objects.puzzle_l.start_pose: not a rigid transform: rotation part has scale or skew",
        ),
        (
            lambda p: p["robot"].update(home="ready"),
            "robot.home: expected an array, got 'ready'",
        ),
        (lambda p: p["world"].update(obstacles={}), "world.obstacles: expected an array"),
    ],
)
def test_malformed_plan_header_is_one_format_violation(plan, robot, edit, detail):
    report = check(_corrupt(plan, edit), robot)
    assert report.kinds() == {"format"} and len(report.violations) == 1
    assert report.violations[0].detail.startswith(detail), report.violations[0].detail


def test_an_object_no_action_moves_must_still_reach_its_goal(plan, robot):
    """An object with a goal pose must end there whatever the actions: one that no action
    moves, 670.8 mm from its goal (computed here), is a goal violation; without a goal it
    stays at its start, an obstacle, and the plan is valid."""
    T_other = make_transform(None, [0.0, -0.6, 0.0])
    T_goal = make_transform(None, [0.6, -0.3, 0.0])
    p = copy.deepcopy(plan)
    p["objects"]["puzzle_t"] = {
        "mesh": "puzzle_t",
        "start_pose": T_other.tolist(),
        "goal_pose": T_goal.tolist(),
        "geometry": _geometry("puzzle_t"),
    }
    report = check(p, robot)
    (v,) = report.violations
    assert v.kind == "goal" and v.detail.startswith("puzzle_t ends ")
    distance = np.linalg.norm(T_goal[:3, 3] - T_other[:3, 3])
    assert_contains_close(v.detail, f"puzzle_t ends {1000 * distance:.1f} mm / 0.000 rad")
    p["objects"]["puzzle_t"]["goal_pose"] = None
    report = check(p, robot)
    assert report.ok, report.summary()
    # the moved object still has to reach its goal
    p["objects"]["puzzle_l"]["goal_pose"][0][3] += 0.02
    report = check(p, robot)
    assert [(v.kind, v.detail.split(" ")[0]) for v in report.violations] == [("goal", "puzzle_l")]


def test_the_geometry_in_the_file_is_replayed_not_the_mesh_reference(plan, robot, tmp_path, capsys):
    p = copy.deepcopy(plan)
    p["objects"]["puzzle_l"]["mesh"] = "missing/l.stl"  # a reference the validator never reads
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(p))
    assert main(["validate", str(path), "--resolution", "0.02"]) == 0, capsys.readouterr()
    # the same plan with the object 10 % larger in the file: the jaw width no longer fits it
    geometry = p["objects"]["puzzle_l"]["geometry"]
    geometry["vertices"] = (np.array(geometry["vertices"]) * 1.1).tolist()
    report = check(p, robot)
    assert "grasp-width" in report.kinds() and "penetrate" in report.violations[0].detail


def test_write_plan_stores_file_references_relative_to_the_plan(plan, tmp_path):
    from tamp.core.plan_io import read_plan, write_plan

    mesh = tmp_path / "meshes" / "l.stl"
    p = copy.deepcopy(plan)
    p["objects"]["puzzle_l"]["mesh"] = str(mesh)
    out = write_plan(tmp_path / "out" / "plan.json", p)
    data = read_plan(out)
    assert data["objects"]["puzzle_l"]["mesh"] == "../meshes/l.stl"
    assert data["robot"]["urdf"].startswith("package://example-robot-data/")
    assert p["objects"]["puzzle_l"]["mesh"] == str(mesh)  # the caller's plan is unchanged
    bad = _corrupt(plan, lambda q: q["actions"][0].update(trajectorie={}))
    from lowlevel.errors import InputError

    with pytest.raises(
        InputError, match=r"actions\[0\].trajectorie: unknown key \(did you mean 'trajectory'\?\)"
    ):
        write_plan(tmp_path / "bad.json", bad)


# --------------------------------------------------------------------------------------------
# what is not executable: non-finite values, times, speeds, order, inconsistent structure
# --------------------------------------------------------------------------------------------
def timed(plan: dict, kin: Kinematics, fraction: float = 0.5) -> dict:
    """A copy of ``plan`` whose times run every interval at ``fraction`` of the limits read
    here from the URDF: joint velocity limits, and twice the finger joints' limit for the jaw
    width (both fingers move)."""
    p = copy.deepcopy(plan)
    t = p["actions"][0]["trajectory"]
    Q, W = np.array(t["q"]), np.array(t["gripper_width"])
    v_arm = kin.model.velocityLimit[:7]
    v_width = (
        2.0
        * kin.model.velocityLimit[
            kin.model.joints[kin.model.getJointId("panda_finger_joint1")].idx_v
        ]
    )
    dt = (
        np.maximum(np.max(np.abs(np.diff(Q, axis=0)) / v_arm, axis=1), np.abs(np.diff(W)) / v_width)
        / fraction
    )
    t["times"] = np.concatenate([[0.0], np.cumsum(np.maximum(dt, 1e-3))]).tolist()
    return p


def test_timed_plan_within_the_limits_is_accepted(plan, robot, kin):
    report = check(timed(plan, kin), robot)
    assert report.ok, report.summary()


def test_times_that_do_not_increase(plan, robot, kin):
    p = timed(plan, kin)
    t = p["actions"][0]["trajectory"]
    t["times"] = t["times"][::-1]  # in reverse
    report = check(p, robot)
    assert report.kinds() == {"times"}
    assert len(report.violations) == 1
    assert report.violations[0].detail.startswith("times do not increase: waypoint 0 at ")
    t["times"] = timed(plan, kin)["actions"][0]["trajectory"]["times"]
    t["times"][5] = t["times"][4]  # one repeated time stamp
    report = check(p, robot)
    assert [(v.kind, v.index) for v in report.violations] == [("times", 4)]


def test_arm_joint_faster_than_its_urdf_limit(plan, robot, kin):
    p = timed(plan, kin)
    t = p["actions"][0]["trajectory"]
    Q, T = np.array(t["q"]), np.array(t["times"])
    i = 30  # an interval of the cartesian lowering; squeeze it to a quarter of its time
    T[i + 1 :] -= 0.75 * (T[i + 1] - T[i])
    t["times"] = T.tolist()
    speed = np.abs(Q[i + 1] - Q[i]) / (T[i + 1] - T[i])
    limit = kin.model.velocityLimit[:7]
    fast = np.flatnonzero(speed > limit)  # computed here from the URDF
    assert len(fast) >= 1
    report = check(p, robot)
    assert report.kinds() == {"arm-speed"}
    assert {v.index for v in report.violations} == {i}
    expected = [
        f"panda_joint{j + 1} moves at {speed[j]:.3f} rad/s between waypoints {i} and "
        f"{i + 1}, above its URDF limit of {limit[j]:.3f} rad/s"
        for j in fast
    ]
    details = sorted(v.detail for v in report.violations)
    assert len(details) == len(expected)
    for detail, want in zip(details, sorted(expected), strict=True):
        assert_text_close(detail, want)


def test_fingers_faster_than_the_urdf_jaw_limit(plan, robot, kin):
    p = timed(plan, kin)
    t = p["actions"][0]["trajectory"]
    W, T = np.array(t["gripper_width"]), np.array(t["times"])
    i = int(np.flatnonzero(np.diff(W))[0])  # the hand closes on the object
    T[i + 1 :] -= 0.9 * (T[i + 1] - T[i])  # ten times faster: 2.5 x the 0.4 m/s limit
    t["times"] = T.tolist()
    report = check(p, robot)
    assert report.kinds() == {"finger-speed"}
    speed = abs(W[i + 1] - W[i]) / (T[i + 1] - T[i])
    assert speed > 0.4
    assert_contains_close(
        report.violations[0].detail,
        f"the jaw width changes at {speed:.3f} m/s between waypoints {i} and {i + 1}",
    )
    assert report.violations[0].detail.startswith("the jaw width changes at ")
    assert_contains_close(
        report.violations[0].detail,
        "above the limit of 0.400 m/s (2 x the URDF limit of panda_finger_joint1",
    )


def test_huge_width_in_the_json_text_is_rejected(plan, tmp_path, capsys):
    text = json.dumps(plan).replace('"gripper_width": 0.02', '"gripper_width": 1e400', 1)
    assert "1e400" in text
    path = tmp_path / "plan.json"
    path.write_text(text)
    assert main(["validate", str(path)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "invalid: 1 violation(s), 0 states checked"
    assert out[1].endswith("format | actions[0].keyposes[2].gripper_width: expected a finite number, got inf")  # fmt: skip


def test_times_of_the_wrong_length(plan, robot):
    p = copy.deepcopy(plan)
    p["actions"][0]["trajectory"]["times"] = [0.0, 1.0, 2.0, 3.0, 4.0]
    report = check(p, robot)
    n = len(p["actions"][0]["trajectory"]["q"])
    assert [v.kind for v in report.violations] == ["format"]
    assert report.violations[0].detail == (
        f"actions[0].trajectory: times: expected {n} values (one per waypoint), got 5"
    )


def _segments(plan: dict) -> list[dict]:
    return plan["actions"][0]["trajectory"]["segments"]


@pytest.mark.parametrize(
    "edit, detail",
    [
        (
            lambda p: _segments(p)[3].update(start=_segments(p)[3]["start"] + 1),
            lambda p: (
                f"actions[0].trajectory.segments[3]: starts at waypoint "
                f"{_segments(p)[3]['start'] + 1}, but the previous segment ends at "
                f"{_segments(p)[2]['end']}"
            ),
        ),
        (
            lambda p: _segments(p)[3].update({"from": 3, "to": 4}),
            lambda p: (
                f"actions[0].trajectory.segments[3]: joins key poses 3->4, but its "
                f"waypoints {_segments(p)[3]['start']} and {_segments(p)[3]['end']} stand for "
                "key poses 2 and 3"
            ),
        ),
        (
            lambda p: _segments(p)[2].update({"from": 3, "to": 3}),
            lambda p: (  # the approach now ends at a waypoint of key pose 3
                f"actions[0].trajectory.segments[1]: joins key poses 1->2, but its waypoints "
                f"{_segments(p)[1]['start']} and {_segments(p)[1]['end']} stand for key poses "
                "1 and 3"
            ),
        ),
        (
            lambda p: _segments(p)[2].update(kind="cartesian"),
            lambda p: (  # the approach ends at the jaws' waypoint, which stands for nothing now
                f"actions[0].trajectory.segments[1]: joins key poses 1->2, but its waypoints "
                f"{_segments(p)[1]['start']} and {_segments(p)[1]['end']} stand for key poses "
                "1 and none"
            ),
        ),
        (
            lambda p: _segments(p).pop(),
            lambda p: (
                f"actions[0].trajectory.segments: end at waypoint "
                f"{_segments(p)[-2]['end']}, the trajectory at {_segments(p)[-1]['end']}"
            ),
        ),
        (
            lambda p: p["robot"]["gripper"].update(jaw_axis=[0.0, 2.0, 0.0]),
            lambda p: "robot.gripper.jaw_axis: expected a unit vector, got length 2",
        ),
    ],
)
def test_inconsistent_structure_is_a_format_violation(plan, robot, edit, detail):
    report = check(_corrupt(plan, edit), robot)
    assert [v.kind for v in report.violations] == ["format"], report.summary()
    assert report.violations[0].detail == detail(plan)


def _renamed(plan: dict, name: str) -> dict:
    p = copy.deepcopy(plan)
    p["actions"][0]["name"] = name
    return p


def test_symbolic_plan_in_the_order_of_the_actions(plan, robot):
    p = _renamed(plan, "(move puzzle_l)")
    p["symbolic_plan"] = ["(satisfy puzzle_l puzzle_t c0 c1)", "(move puzzle_l)"]
    assert check(p, robot).ok  # bookkeeping steps are not actions
    p["symbolic_plan"] = ["(move puzzle_t)"]
    report = check(p, robot)
    assert report.kinds() == {"order"}
    assert report.violations[0].detail == (
        "geometric step 1 of symbolic_plan is (move puzzle_t) but action 0 of the plan is "
        "(move puzzle_l)"
    )
    p["symbolic_plan"] = ["(move puzzle_l)", "(move puzzle_t)"]
    assert check(p, robot).violations[0].detail == (
        "symbolic_plan has 2 geometric step(s) but the plan has 1 action(s)"
    )


def test_symbolic_plan_in_another_order_than_the_trajectories(plan, robot):
    """Two actions (the second puts puzzle_l back where it started) listed the other way
    round in symbolic_plan."""
    there = _renamed(build_plan(Kinematics()), "(move puzzle_l there)")
    back = build_plan(Kinematics(), T_place=T_START)  # the same motion, ending at the start
    p = copy.deepcopy(there)
    a = copy.deepcopy(back["actions"][0])
    a["name"] = "(move puzzle_l back)"
    p["actions"].append(a)
    p["symbolic_plan"] = ["(move puzzle_l back)", "(move puzzle_l there)"]
    report = check(p, robot)
    order = [v for v in report.violations if v.kind == "order"]
    assert [v.detail for v in order] == [
        "geometric step 1 of symbolic_plan is (move puzzle_l back) but action 0 of the plan is "
        "(move puzzle_l there)"
    ]


# --------------------------------------------------------------------------------------------
# a gripper mounted on the flange: every part as the file describes it
# --------------------------------------------------------------------------------------------
UR5_URDF = "package://example-robot-data/robots/ur_description/urdf/ur5_joint_limited_robot.urdf"
UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
              "wrist_2_joint", "wrist_3_joint"]  # fmt: skip
UR5_HOME = np.array([0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])


def _robotiq_block() -> dict:
    """The plan's description of the catalogue Robotiq-85 mounted on the UR5's tool0."""
    from types import SimpleNamespace

    from midlevel.gripper import get_gripper
    from tamp.core.plan_io import gripper_json

    g = get_gripper("robotiq85")
    tool = SimpleNamespace(flange_frame="tool0", T_flange_tcp=np.asarray(g.T_mount_tcp))
    return gripper_json(g, SimpleNamespace(tool=tool))


def _ur5_tcp_plan(tcp_heights: tuple[float, float]) -> tuple[dict, np.ndarray]:
    """A one-action UR5 plan: the hand, pointing down with its jaws 50 mm open, descends to
    the TCP heights given (m) above x = 0.45, y = 0.1; and the test's own FK of tool0 (4, 4)
    at the end."""
    from tamp.formats import resolve_reference

    gripper = _robotiq_block()
    model = pin.buildModelFromUrdf(str(resolve_reference(UR5_URDF, None)))
    data = model.createData()
    tool0 = model.getFrameId("tool0")
    T_flange_tcp = np.array(gripper["T_flange_tcp"])
    down = np.diag([1.0, -1.0, -1.0])

    def ik(p, q):
        T = make_transform(down, p) @ np.linalg.inv(T_flange_tcp)  # the tool0 target
        target = pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())
        for _ in range(500):
            pin.forwardKinematics(model, data, q)
            e = pin.log6(pin.updateFramePlacement(model, data, tool0).actInv(target)).vector
            if np.linalg.norm(e) < 1e-11:
                break
            J = pin.computeFrameJacobian(model, data, q, tool0, pin.LOCAL)
            q = q + J.T @ np.linalg.solve(J @ J.T + 1e-8 * np.eye(6), e)
        assert np.linalg.norm(e) < 1e-9
        return q

    qs = []
    q = UR5_HOME.copy()
    for h in tcp_heights:
        q = ik([0.45, 0.1, h], q)
        qs.append(q)
    tcps = []
    for q in qs:
        pin.framesForwardKinematics(model, data, q)
        tcps.append(np.array(data.oMf[tool0].homogeneous) @ T_flange_tcp)
    T_obj = make_transform(None, [0.0, -0.5, 0.0])
    keyposes = [
        {"kind": "home", "q": q.tolist(), "gripper_width": 0.05, "object_pose": T_obj.tolist(),
         "tcp_pose": T.tolist(), "holding": False}
        for q, T in zip(qs, tcps, strict=True)
    ]  # fmt: skip
    plan = {
        "format": PLAN_FORMAT,
        "robot": {"name": "ur5", "urdf": UR5_URDF, "tcp_frame": "tool_tcp",
                  "base_pose": np.eye(4).tolist(), "joint_names": UR5_JOINTS,
                  "gripper": gripper, "config": None},
        "world": {"table_z": 0.0, "friction": 0.3, "obstacles": []},
        "objects": {"puzzle_l": {"mesh": "puzzle_l", "start_pose": T_obj.tolist(),
                                 "geometry": _geometry("puzzle_l")}},
        "actions": [{
            "name": "descend", "object": "puzzle_l", "regrasps": 0, "grasps": [],
            "keyposes": keyposes,
            "trajectory": {"q": [q.tolist() for q in qs], "gripper_width": [0.05, 0.05],
                           "holding": [False, False], "transfer": [-1, -1], "keypose": [0, 1],
                           "times": None,
                           "segments": [{"from": 0, "to": 1, "kind": "free", "start": 0,
                                         "end": 1}]},
        }],
    }  # fmt: skip
    return plan, tcps[-1]


def test_gripper_parts_of_the_file_are_replayed_not_the_catalogues():
    """The file's finger_left is 10 mm longer than the catalogue's: the hand that stops with
    the catalogue fingertips 5 mm above the table drives the file's finger 5 mm into it."""
    plan, T_tcp = _ur5_tcp_plan((0.08, 0.015))
    # the catalogue fingers' lowest point, computed here from the parts at 50 mm
    parts = plan["robot"]["gripper"]["parts"]
    lowest = {}
    for part in parts:
        T = np.array(part["T_tcp_part_closed"])
        T[1, 3] += part["finger_sign"] * 0.05 / 2
        V = np.array(part["geometry"]["vertices"]) @ (T_tcp @ T)[:3, :3].T + (T_tcp @ T)[:3, 3]
        lowest[part["name"]] = V[:, 2].min()
    assert min(lowest, key=lowest.get) in ("finger_left", "finger_right")
    np.testing.assert_allclose(lowest["finger_left"], 0.005, atol=1e-6)
    report = validate_plan(plan)
    assert report.ok, report.summary()

    longer = copy.deepcopy(plan)
    finger = next(p for p in longer["robot"]["gripper"]["parts"] if p["name"] == "finger_left")
    V = np.array(finger["geometry"]["vertices"])
    V[V[:, 2] > 0, 2] += 0.010  # the tip end (+z of the part, the approach direction)
    finger["geometry"]["vertices"] = V.tolist()
    report = validate_plan(longer)
    assert report.kinds() == {"collision"}, report.summary()
    assert [v.detail.split(" (")[0] for v in report.violations] == ["finger_left vs table"]


# --------------------------------------------------------------------------------------------
# every release statically stable, goals included
# --------------------------------------------------------------------------------------------
def _resting(R: np.ndarray, xy, z0: float = 0.0) -> np.ndarray:
    """puzzle_l turned by ``R`` with its lowest point at height ``z0`` (m) above ``xy``."""
    V = np.array(_geometry("puzzle_l")["vertices"])
    return make_transform(R, [xy[0], xy[1], z0 - float((V @ R.T)[:, 2].min())])


def test_release_on_an_edge_is_unstable(kin, robot):
    tilt = rotation_about_axis([1, 0, 0], math.radians(-30.0))  # across the jaw axis
    T_edge = _resting(tilt @ T_GOAL[:3, :3], (0.45, 0.2))
    V = np.array(_geometry("puzzle_l")["vertices"]) @ T_edge[:3, :3].T + T_edge[:3, 3]
    low = V[V[:, 2] < 5e-4, :2]
    assert len(low) >= 2  # the contacts lie on one line:
    assert np.linalg.svd(low - low.mean(axis=0), compute_uv=False)[-1] < 1e-9
    report = check(build_plan(kin, T_place=T_edge, T_goal=T_edge), robot)
    assert report.kinds() == {"unstable-release"}, report.summary()
    assert report.violations[0].detail == (
        "puzzle_l: rests on an edge or a point of table (its contacts span no area)"
    )


def _plinth(T_world: np.ndarray, extents=(0.1, 0.1, 0.03)) -> dict:
    """A box object (no action moves it) at ``T_world`` (its centre)."""
    import trimesh

    box = trimesh.creation.box(extents=extents)
    return {
        "mesh": "plinth",
        "start_pose": T_world.tolist(),
        "geometry": {"vertices": box.vertices.tolist(), "faces": box.faces.tolist()},
    }


def _com_x_of_puzzle_l() -> float:
    """The x of puzzle_l's centre of mass (trimesh's, uniform density), object frame, m."""
    import trimesh

    g = _geometry("puzzle_l")
    mesh = trimesh.Trimesh(np.array(g["vertices"]), np.array(g["faces"]), process=False)
    return float(mesh.center_mass[0])


@pytest.mark.parametrize(
    "edge, problem",
    [
        (None, ""),  # the plinth under the whole object
        (-0.003, ""),  # its edge 3 mm from the centre of mass, on the near side
        (-0.001, "only 1.0 mm inside"),
        (0.005, "5.0 mm outside"),
    ],
)
def test_release_on_another_object(kin, robot, edge, problem):
    """puzzle_l put on a 100 mm wide, 30 mm high plinth (an object no action moves) whose
    edge runs under the object at ``edge`` (m, object x) from the centre of mass: the support
    polygon is the part of the object's underside over the plinth, bounded by that edge."""
    T_top = make_transform(T_GOAL[:3, :3], [0.45, 0.2, 0.03])
    p = build_plan(kin, T_place=T_top, T_goal=T_top)
    centre = 0.0 if edge is None else _com_x_of_puzzle_l() + edge + 0.05
    p["objects"]["plinth"] = _plinth(T_top @ make_transform(None, [centre, 0.0, -0.015]))
    report = check(p, robot)
    if not problem:
        assert report.ok, report.summary()
        return
    assert report.kinds() == {"unstable-release"}, report.summary()
    assert report.violations[0].segment == "keypose 5 (place)"
    assert_text_close(
        report.violations[0].detail,
        f"puzzle_l: centre of mass {problem} its support polygon on plinth (must be at least "
        "2.0 mm inside)",
    )


@pytest.mark.parametrize("stated", [None, 0.2])
def test_finger_speed_of_a_gripper_not_in_the_urdf(stated):
    """Opening from 50 to 80 mm in 0.2 s is 0.15 m/s of width: above the default limit
    (0.1 m/s), within a limit of 0.2 m/s that the file states."""
    from tamp.checks.validate import DEFAULT_WIDTH_SPEED

    plan, _ = _ur5_tcp_plan((0.08, 0.08))  # the arm still: a jaw motion of its own
    a = plan["actions"][0]
    a["trajectory"].update(gripper_width=[0.05, 0.08], times=[0.0, 0.2])
    a["trajectory"]["segments"] = [{"from": 1, "to": 1, "kind": "gripper", "start": 0, "end": 1}]
    a["keyposes"][1]["gripper_width"] = 0.08
    if stated is not None:
        plan["robot"]["gripper"]["max_width_speed"] = stated
    report = validate_plan(plan)
    if stated is not None:
        assert report.ok, report.summary()
        return
    assert DEFAULT_WIDTH_SPEED == 0.1
    assert report.kinds() == {"finger-speed"}, report.summary()
    assert_text_close(
        report.violations[0].detail,
        "the jaw width changes at 0.150 m/s between waypoints 0 and 1 (50.0 -> 80.0 mm in "
        "200.0 ms), above the limit of 0.100 m/s (the default for a gripper not in the URDF)",
    )


@pytest.mark.parametrize("name", ["puzzle_l", "puzzle_t", "puzzle_z", "drill", "interlock_middle"])
def test_centre_of_mass_matches_trimesh(name):
    import trimesh

    from tamp.checks.validate.geometry import center_of_mass

    g = _geometry(name)
    V, F = np.array(g["vertices"]), np.array(g["faces"])
    mesh = trimesh.Trimesh(V, F, process=False)
    com, volume = center_of_mass(V, F)
    np.testing.assert_allclose(com, mesh.center_mass, atol=1e-9)
    np.testing.assert_allclose(volume, mesh.volume, rtol=1e-9)
    com_flipped, _ = center_of_mass(V, F[:, ::-1])  # inward winding: the same solid
    np.testing.assert_allclose(com_flipped, com, atol=1e-12)


@pytest.mark.parametrize(("offset", "problem"), [(0.0, ""), (0.004, "only 1.0 mm inside")])
def test_release_on_a_pillar_under_the_object(kin, robot, offset, problem):
    """puzzle_l put on a 10 x 10 mm pillar that touches its underside away from every vertex of
    the object: the pillar's top corners are the contacts. Centred under the centre of mass
    (trimesh's) the margin is 5 mm; moved 4 mm along x it is 1 mm."""
    import trimesh

    g = _geometry("puzzle_l")
    com = trimesh.Trimesh(np.array(g["vertices"]), np.array(g["faces"]), process=False).center_mass
    T_top = make_transform(T_GOAL[:3, :3], [0.45, 0.2, 0.03])
    p = build_plan(kin, T_place=T_top, T_goal=T_top)
    at = make_transform(None, [com[0] + offset, com[1], -0.015])
    p["objects"]["pillar"] = _plinth(T_top @ at, extents=(0.01, 0.01, 0.03))
    report = check(p, robot)
    if not problem:
        assert report.ok, report.summary()
        return
    assert len(report.violations) == 1, report.summary()
    assert_text_close(
        report.violations[0].detail,
        f"puzzle_l: centre of mass {problem} its support polygon on pillar (must be at least "
        "2.0 mm inside)",
    )


def test_jaws_move_only_with_the_arm_still(plan, robot):
    """The jaws move in gripper segments of their own: a jaw motion while the arm moves (the
    closing folded into the approach), or an arm that moves during a gripper segment, is a
    format violation naming the segment."""
    p = copy.deepcopy(plan)
    t = p["actions"][0]["trajectory"]
    approach, grip = t["segments"][1], t["segments"][2]
    assert grip["kind"] == "gripper" and grip["from"] == grip["to"] == 2
    i = approach["end"]
    t["gripper_width"][i - 1] = t["gripper_width"][i] - 0.01  # narrower on the way in
    report = check(p, robot)
    assert report.kinds() == {"format"}
    assert_contains_close(
        report.violations[0].detail,
        "segments[1]: the jaw width changes by 10.00 mm during a cartesian motion",
    )
    p = copy.deepcopy(plan)
    t = p["actions"][0]["trajectory"]
    t["q"][t["segments"][2]["end"]][0] += 0.01
    report = check(p, robot)
    assert report.kinds() == {"format"}
    assert_contains_close(
        report.violations[0].detail, "segments[2]: the arm moves 0.01 rad during a jaw motion"
    )


@pytest.mark.parametrize(("stated", "ok"), [(None, False), (0.0005, True), (0.0015, False)])
def test_release_check_enforces_the_margin_the_plan_states(kin, robot, stated, ok):
    """puzzle_l released with its centre of mass 1 mm inside the plinth's edge: refused at the
    default 2 mm, accepted when the plan states the planner's minimum of 0.5 mm for it, and
    refused when it states 1.5 mm (the message names the stated margin)."""
    T_top = make_transform(T_GOAL[:3, :3], [0.45, 0.2, 0.03])
    p = build_plan(kin, T_place=T_top, T_goal=T_top)
    centre = _com_x_of_puzzle_l() - 0.001 + 0.05
    p["objects"]["plinth"] = _plinth(T_top @ make_transform(None, [centre, 0.0, -0.015]))
    if stated is not None:
        p["objects"]["puzzle_l"]["stability_margin"] = stated
    report = check(p, robot)
    if ok:
        assert report.ok, report.summary()
        return
    assert report.kinds() == {"unstable-release"}, report.summary()
    need = 2.0 if stated is None else 1000 * stated
    assert_text_close(
        report.violations[0].detail,
        f"puzzle_l: centre of mass only 1.0 mm inside its support polygon on plinth (must be "
        f"at least {need:.1f} mm inside)",
    )
