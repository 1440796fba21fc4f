"""The one forward kinematics (lowlevel.kinematics) against pinocchio, on both sides of its
small-batch cut-off, and the collision checker's single-state and batched paths against each
other."""

import numpy as np
import pinocchio as pin
import pytest
import trimesh

from lowlevel.collision import CollisionScene, box_geometry
from lowlevel.kinematics import SMALL_BATCH_MAX, TreeKinematics
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.robots import load_robot
from lowlevel.tool import Tool, ToolPart
from lowlevel.transform import make_transform, rpy_to_matrix

BASE = make_transform(rpy_to_matrix(0.1, -0.2, 0.7), [0.3, -0.1, 0.05])
SIZES = (1, 2, SMALL_BATCH_MAX, SMALL_BATCH_MAX + 1, 257)


def sliding_tool() -> Tool:
    palm = trimesh.creation.box([0.04, 0.12, 0.05])
    finger = trimesh.creation.box([0.02, 0.01, 0.06])
    return Tool(
        (
            ToolPart("palm", palm.vertices, palm.faces, make_transform(None, [0, 0, 0.025])),
            ToolPart("finger_l", finger.vertices, finger.faces, make_transform(None, [0, 0.005, 0.08]), 1),
            ToolPart("finger_r", finger.vertices, finger.faces, make_transform(None, [0, -0.005, 0.08]), -1),
        ),
        make_transform(None, [0, 0, 0.1]),
        width_limits=(0.0, 0.08),
    )  # fmt: skip


@pytest.fixture(scope="module", params=["panda", "ur5"])
def robot(request):
    return load_robot(request.param)


def random_states(robot, n, seed):
    rng = np.random.default_rng(seed)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(n, robot.n_arm))
    widths = rng.uniform(robot.width_limits[0], robot.width_limits[1], size=n)
    return Q, widths


def pinocchio_frames(robot, q, width, T_base):
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, robot.full_configuration(q, width))
    pin.updateFramePlacements(robot.model, data)
    return data, [T_base @ o.homogeneous for o in data.oMi]


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("moved", [False, True])
def test_frames_equal_pinocchio_forward_kinematics(robot, n, moved):
    T_base = BASE if moved else np.eye(4)
    Q, widths = random_states(robot, n, seed=n)
    Q_model = robot.model_configurations(Q, widths)
    F = robot.tree.frames(Q_model, T_base if moved else None)
    assert F.shape == (n, robot.model.njoints, 3, 4)
    for i in range(n):
        _, expected = pinocchio_frames(robot, Q[i], widths[i], T_base)
        for j, M in enumerate(expected):
            np.testing.assert_allclose(F[i, robot.tree.slot(j)], M[:3], rtol=0, atol=1e-12)


def test_both_evaluations_agree_to_rounding(robot):
    Q, widths = random_states(robot, 3 * SMALL_BATCH_MAX, seed=11)
    Q_model = robot.model_configurations(Q, widths)
    big = robot.tree.frames(Q_model, BASE)  # numpy
    small = np.concatenate(
        [robot.tree.frames(Q_model[i : i + 2], BASE) for i in range(0, len(Q), 2)]
    )  # pinocchio
    np.testing.assert_allclose(big, small, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", SIZES)
def test_geometry_tcp_and_link_poses_equal_pinocchio(robot, n):
    gm = pin.buildGeomFromUrdf(
        robot.model, str(robot.urdf_path), pin.COLLISION, package_dirs=[str(robot_package())]
    )
    gd = pin.GeometryData(gm)
    moved = load_robot(robot.name, T_world_base=BASE)
    Q, widths = random_states(moved, n, seed=100 + n)
    G, T_tcp = moved.geom_and_tcp_poses(Q, widths)
    tcp = moved.model.getFrameId(moved.tcp_frame)
    for i in range(0, n, max(1, n // 7)):  # a spread of rows
        data, _ = pinocchio_frames(moved, Q[i], widths[i], BASE)
        pin.updateGeometryPlacements(moved.model, data, gm, gd)
        for k in range(len(gm.geometryObjects)):
            np.testing.assert_allclose(G[i, k], BASE @ gd.oMg[k].homogeneous, atol=1e-12)
        np.testing.assert_allclose(T_tcp[i], BASE @ data.oMf[tcp].homogeneous, atol=1e-12)
        np.testing.assert_allclose(moved.fk(Q[i]), T_tcp[i], atol=1e-12)
        links = moved.link_poses(Q[i], widths[i])
        for f_id, f in enumerate(moved.model.frames):
            if f.name in links and f.type == pin.FrameType.BODY:
                np.testing.assert_allclose(
                    links[f.name], BASE @ data.oMf[f_id].homogeneous, atol=1e-12
                )


def robot_package():
    from lowlevel.robot_loading import example_robot_data_dir

    return example_robot_data_dir().parent


def test_sliding_tool_parts_follow_the_width_on_both_paths():
    ur5 = load_robot("ur5", T_world_base=BASE, tool=sliding_tool())
    Q, widths = random_states(ur5, SMALL_BATCH_MAX + 1, seed=3)
    G_big, _ = ur5.geom_and_tcp_poses(Q, widths)
    names = [g.link for g in ur5.collision_geoms]
    for i in range(len(Q)):
        G_one, _ = ur5.geom_and_tcp_poses(Q[i][None], widths[i])
        links = ur5.link_poses(Q[i], widths[i])
        np.testing.assert_allclose(G_one[0], G_big[i], atol=1e-12)
        for part in ("palm", "finger_l", "finger_r"):
            np.testing.assert_allclose(G_big[i, names.index(part)], links[part], atol=1e-12)


def test_subset_of_joints_is_the_chain_of_ik(robot):
    """IK's chain kinematics (batch axis last) is the same evaluation on fewer joints."""
    Q, _ = random_states(robot, 50, seed=4)
    chain = robot.chain
    assert isinstance(chain, TreeKinematics) and chain.joint_ids == robot._chain_ids
    T_tcp = robot.fk_batch(Q)
    _, T_geom_tcp = robot.geom_and_tcp_poses(Q, 0.0)
    np.testing.assert_allclose(T_tcp, T_geom_tcp, atol=1e-12)
    F_chain = chain.frames(robot.model_configurations(Q, 0.0))
    F_tree = robot.tree.frames(robot.model_configurations(Q, 0.0))
    for j in chain.joint_ids:
        np.testing.assert_allclose(
            F_chain[:, chain.slot(j)], F_tree[:, robot.tree.slot(j)], atol=1e-12
        )


def bench_like_scene(tilted: bool) -> CollisionScene:
    scene = CollisionScene()
    scene.add_halfspace("table")
    if tilted:
        scene.add_halfspace("slope", normal=(0.3, 0.0, 1.0), offset=-0.35)
    box = trimesh.creation.box([0.1, 0.3, 0.3])
    scene.add_mesh("wall", box.vertices, box.faces, make_transform(None, [0.55, 0.35, 0.15]))
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    scene.add_mesh("ball", ball.vertices, ball.faces, make_transform(None, [0.5, -0.35, 0.3]))
    scene.add_box("post", [0.08, 0.08, 0.5], make_transform(None, [-0.3, 0.45, 0.25]))
    return scene


@pytest.mark.parametrize(
    "name, tilted", [("panda", False), ("panda", True), ("ur5", False), ("ur5-tool", True)]
)
def test_single_checks_agree_with_batched_checks(name, tilted):
    if name == "ur5-tool":
        robot = load_robot(
            "ur5", T_world_base=make_transform(None, [0, 0, 0.02]), tool=sliding_tool()
        )
    else:
        robot = load_robot(name)
    checker = RobotCollisionChecker(robot, bench_like_scene(tilted))
    held = AttachedBody(
        "held", box_geometry([0.06, 0.06, 0.06]), make_transform(None, [0, 0, 0.03])
    )
    Q, widths = random_states(robot, 3000, seed=21)
    batch = checker.is_valid_batch(Q, widths, held)
    assert 0.05 < batch.mean() < 0.95  # both verdicts are exercised
    single = np.array([checker.is_valid(q, w, held) for q, w in zip(Q, widths, strict=True)])
    np.testing.assert_array_equal(single, batch)
    # batches on both sides of the kinematics cut-off, and the first-collision stop
    for size in (SMALL_BATCH_MAX, SMALL_BATCH_MAX + 1):
        chunks = [
            checker.is_valid_batch(Q[i : i + size], widths[i : i + size], held)
            for i in range(0, 300, size)
        ]
        np.testing.assert_array_equal(np.concatenate(chunks), batch[: len(np.concatenate(chunks))])
    quick = checker.is_valid_batch(Q[:200], widths[:200], held, stop_at_first=True)
    first = int(np.argmin(batch[:200]))
    assert quick[:first].all() and not quick[first:].any()
    for i in range(0, 3000, 50):
        assert checker.check(Q[i], widths[i], held).in_collision == (not batch[i])


def test_scene_revision_counts_edits_and_the_checker_follows():
    scene = CollisionScene()
    r0 = scene.revision
    scene.add_halfspace("table")
    scene.add_box("block", [0.1, 0.1, 0.1], make_transform(None, [2.0, 0.0, 0.5]))
    assert scene.revision == r0 + 2
    scene.remove("nothing")
    assert scene.revision == r0 + 2
    panda = load_robot("panda")
    checker = RobotCollisionChecker(panda, scene)
    assert checker.is_valid(panda.q_home, 0.04)
    T_tcp = panda.fk(panda.q_home)
    scene.set_pose("block", make_transform(None, T_tcp[:3, 3]))
    assert scene.revision == r0 + 3
    assert not checker.is_valid(panda.q_home, 0.04)
    scene.add_box("block", [0.01, 0.01, 0.01], make_transform(None, [2.0, 0.0, 0.5]))  # replaced
    assert checker.is_valid(panda.q_home, 0.04)
    scene.remove("block")
    assert scene.revision == r0 + 5
    checker.scene = bench_like_scene(False)  # another scene object
    q = panda.q_home.copy()
    q[1], q[3] = 1.6, -0.3  # the hand dives into the table
    assert not checker.is_valid(q, 0.04)
