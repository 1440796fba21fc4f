"""Every gripper part is in the planner's collision model, at the jaw width of the moment.

The UR5 scene's plan is replayed here with geometry built by hand: each Robotiq-85 finger box
posed from the TCP (forward kinematics) and the gripper's own ``part_poses(width)``, tested
against the table plane and the object's mesh with fcl, on a dense resampling of the
trajectory. Before the fingers were part of the robot's model, this plan drove them through
the table and into puzzle_l on the way from the release to the next pregrasp.
"""

from __future__ import annotations

import json
from pathlib import Path

import fcl
import numpy as np
import pytest
import trimesh

from lowlevel.robots import load_robot
from lowlevel.trajectory import densify
from midlevel.gripper import get_gripper
from midlevel.objects import load_object
from tamp.core.robot_setup import hand_tool
from tamp.tools.cli import main

# the slow tier: the module's UR5 plan, with motion, takes seconds
pytestmark = pytest.mark.slow

SCENE = Path(__file__).resolve().parents[3] / "examples" / "scenes" / "puzzle_flip_ur5.toml"
#: Penetration tolerated (m): the finger boxes are shrunk by this much on every side, so that
#: the contact of the pads with the object at the grasp is not counted.
TOL = 1e-3


@pytest.fixture(scope="module")
def ur5_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("ur5") / "plan.json"
    assert main(["reorient", str(SCENE), "--object", "puzzle_l", "--json", str(out)]) == 0
    return json.loads(out.read_text())


def _finger_states(plan):
    """Dense states (every 2 mrad) of the trajectory, with the jaw width, holding flag and the
    object's resting pose (the last key pose's) at each."""
    traj = plan["actions"][0]["trajectory"]
    keyposes = plan["actions"][0]["keyposes"]
    Q = np.array(traj["q"])
    W = np.array(traj["gripper_width"])
    H = np.array(traj["holding"])
    K = np.array(traj["keypose"])
    states = []
    last = 0
    for i in range(len(Q) - 1):
        if K[i] >= 0:
            last = int(K[i])
        T_obj = np.array(keyposes[last]["object_pose"])
        seg = densify(Q[i : i + 2], 0.002)
        frac = np.linspace(0.0, 1.0, len(seg))
        w = W[i] + frac * (W[i + 1] - W[i])
        held = H[i] and H[i + 1]
        for q, wk in zip(seg, w, strict=True):
            states.append((q, float(wk), bool(held), T_obj))
    return states


def test_ur5_plan_keeps_the_fingers_out_of_the_table_and_the_object(ur5_plan):
    gripper = get_gripper("robotiq85")
    robot = load_robot("ur5", tool=hand_tool(gripper))
    fingers = [k for k, p in enumerate(gripper.parts) if p.finger_sign != 0]
    obj = load_object("puzzle_l")
    bvh = fcl.BVHModel()
    bvh.beginModel(len(obj.vertices), len(obj.faces))
    bvh.addSubModel(obj.vertices, obj.faces)
    bvh.endModel()
    obj_fcl = fcl.CollisionObject(bvh)
    mesh = trimesh.Trimesh(obj.vertices, obj.faces)
    states = _finger_states(ur5_plan)
    T_tcp = robot.fk_batch(np.array([s[0] for s in states]))
    deepest_table = 0.0
    object_hits = []
    for (_, w, held, T_obj), T in zip(states, T_tcp, strict=True):
        poses = gripper.part_poses(w)
        for k in fingers:
            part = gripper.parts[k]
            ext = np.asarray(part.extents) - 2 * TOL
            Tf = T @ poses[k]
            corners = np.array(
                [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
            ) * (ext / 2)
            world = corners @ Tf[:3, :3].T + Tf[:3, 3]
            deepest_table = max(deepest_table, -float(world[:, 2].min()))
            if held:
                continue  # the fingers hold the object
            box = fcl.CollisionObject(fcl.Box(*ext))
            box.setTransform(fcl.Transform(Tf[:3, :3], Tf[:3, 3]))
            obj_fcl.setTransform(fcl.Transform(T_obj[:3, :3], T_obj[:3, 3]))
            local = (world - T_obj[:3, 3]) @ T_obj[:3, :3]
            if (
                fcl.collide(box, obj_fcl, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
                or mesh.contains(local).any()
            ):
                object_hits.append((part.name, w))
    assert deepest_table <= 0.0, f"a finger reaches {deepest_table * 1000:.1f} mm into the table"
    assert not object_hits, f"fingers in puzzle_l: {object_hits[:3]}"
