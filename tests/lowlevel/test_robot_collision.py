import numpy as np
import pytest
import trimesh

from lowlevel.collision import CollisionScene, box_geometry, collide_pair, mesh_geometry
from lowlevel.errors import InputError
from lowlevel.kinematics import SMALL_BATCH_MAX
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.robots import load_robot
from lowlevel.tool import Tool, ToolPart
from lowlevel.transform import make_transform


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def obstacle_scene():
    scene = CollisionScene()
    scene.add_halfspace("table")
    box = trimesh.creation.box([0.1, 0.3, 0.3])
    scene.add_mesh("wall", box.vertices, box.faces, make_transform(None, [0.55, 0.35, 0.15]))
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    scene.add_mesh("ball", ball.vertices, ball.faces, make_transform(None, [0.5, -0.35, 0.3]))
    scene.add_box("post", [0.08, 0.08, 0.5], make_transform(None, [-0.3, 0.45, 0.25]))
    return scene


def brute_force_pairs(robot, checker, scene, q, width, attached=None):
    """Every pair the checker is meant to test, each with a direct fcl call (no broad phase)."""
    G = robot.geom_poses(q[None], width)[0]
    geoms = checker._geoms
    links = [g.link for g in robot.collision_geoms]
    static = set(robot.static_links)
    hits = set()
    for name in scene.names:
        body = scene.body(name)
        for k, lk in enumerate(links):
            if lk not in static and collide_pair(geoms[k], G[k], body.geometry, body.T_world_body):
                hits.add((lk, name))
    for a in range(len(links)):
        for b in range(a + 1, len(links)):
            la, lb = links[a], links[b]
            if la == lb or frozenset((la, lb)) in robot.disabled_pairs:
                continue
            if collide_pair(geoms[a], G[a], geoms[b], G[b]):
                hits.add(tuple(sorted((la, lb))))
    if attached is not None:
        T_obj = robot.fk(q) @ attached.T_tcp_object
        touch = set(robot.touch_links if attached.touch_links is None else attached.touch_links)
        for name in scene.names:
            body = scene.body(name)
            if name not in attached.allowed and collide_pair(
                attached.geometry, T_obj, body.geometry, body.T_world_body
            ):
                hits.add((attached.name, name))
        for k, lk in enumerate(links):
            if lk not in touch and collide_pair(attached.geometry, T_obj, geoms[k], G[k]):
                hits.add((attached.name, lk))
    return tuple(sorted(hits))


def test_home_is_free_and_table_contact_is_named(panda):
    scene = obstacle_scene()
    checker = RobotCollisionChecker(panda, scene)
    report = checker.check(panda.q_home, 0.04)
    assert not report.in_collision and report.pairs == ()
    assert checker.is_valid(panda.q_home, 0.04)
    q = panda.q_home.copy()
    q[1], q[3] = 1.6, -0.3  # shoulder forward, elbow stretched: the hand dives into the table
    assert panda.fk(q)[2, 3] < 0.0
    report = checker.check(q, 0.04)
    assert report.in_collision
    assert ("panda_hand", "table") in report.pairs
    assert not checker.is_valid(q, 0.04)


def test_broad_phase_agrees_with_brute_force(panda):
    scene = obstacle_scene()
    checker = RobotCollisionChecker(panda, scene)
    held = AttachedBody(
        "held", box_geometry([0.06, 0.06, 0.06]), make_transform(None, [0, 0, 0.03])
    )
    rng = np.random.default_rng(0)
    Q = rng.uniform(panda.q_lower, panda.q_upper, size=(60, 7))
    widths = rng.uniform(0.0, 0.08, size=60)
    batch = checker.is_valid_batch(Q, widths, held)
    kinds = set()
    for q, w, ok in zip(Q, widths, batch, strict=True):
        expected = brute_force_pairs(panda, checker, scene, q, w, held)
        report = checker.check(q, w, held)
        assert report.pairs == expected
        assert ok == (not expected) == checker.is_valid(q, w, held)
        kinds |= {b for _, b in expected}
    assert not batch.all() and batch.any()
    assert "table" in kinds


def test_self_collision_and_srdf_disabled_pairs(panda):
    scene = CollisionScene()
    checker = RobotCollisionChecker(panda, scene)
    rng = np.random.default_rng(1)
    Q = rng.uniform(panda.q_lower, panda.q_upper, size=(400, 7))
    reports = [checker.check(q, 0.04) for q in Q]
    self_hits = [(q, r) for q, r in zip(Q, reports, strict=True) if r.in_collision]
    assert self_hits, "no folded configuration found among the samples"
    for q, r in self_hits[:5]:
        assert r.pairs == brute_force_pairs(panda, checker, scene, q, 0.04)
    reported = {frozenset(p) for _, r in self_hits for p in r.pairs}
    assert not reported & panda.disabled_pairs
    # adjacent links overlap geometrically at the home pose, yet are never reported
    G = panda.geom_poses(panda.q_home[None], 0.04)[0]
    links = [g.link for g in panda.collision_geoms]
    a, b = links.index("panda_link5"), links.index("panda_link6")
    assert frozenset(("panda_link5", "panda_link6")) in panda.disabled_pairs
    assert collide_pair(checker._geoms[a], G[a], checker._geoms[b], G[b])
    assert not checker.check(panda.q_home, 0.04).in_collision


def test_held_object_collisions(panda):
    scene = CollisionScene()
    scene.add_halfspace("table")
    checker = RobotCollisionChecker(panda, scene)
    T_tcp = panda.fk(panda.q_home)
    held = AttachedBody("held", box_geometry([0.06, 0.06, 0.06]), np.eye(4))
    # the box is wider than the jaw (4 cm): it overlaps the fingers, which are allowed
    assert not checker.check(panda.q_home, 0.04, held).in_collision
    strict = AttachedBody("held", held.geometry, np.eye(4), touch_links=())
    pairs = checker.check(panda.q_home, 0.04, strict).pairs
    assert ("held", "panda_leftfinger") in pairs and ("held", "panda_rightfinger") in pairs
    # an obstacle just below the held box (the hand points down): only (held, obstacle)
    scene.add_box("obstacle", [0.05, 0.05, 0.05], make_transform(None, T_tcp[:3, 3] - [0, 0, 0.05]))
    report = checker.check(panda.q_home, 0.04, held)
    assert report.pairs == (("held", "obstacle"),)
    assert checker.check(panda.q_home, 0.04).pairs == ()
    allowed = AttachedBody("held", held.geometry, np.eye(4), allowed=("obstacle",))
    assert checker.is_valid(panda.q_home, 0.04, allowed)
    # moving the obstacle away is picked up by the checker
    scene.set_pose("obstacle", make_transform(None, [2.0, 0.0, 0.5]))
    assert checker.is_valid(panda.q_home, 0.04, held)
    with pytest.raises(InputError):
        checker.check(
            panda.q_home, 0.04, AttachedBody("x", held.geometry, np.eye(4), touch_links=("nope",))
        )


def test_held_bodies_of_one_kind_at_many_poses_agree_with_fresh_checkers(panda):
    """One checker reuses the layout of a held body for bodies of the same kind (name,
    geometry, allowed links and bodies) at other poses on the TCP: each pose's report equals
    that of a checker that never saw another pose."""
    scene = obstacle_scene()
    reused = RobotCollisionChecker(panda, scene)
    shape = mesh_geometry(
        *(lambda m: (m.vertices, m.faces))(trimesh.creation.box([0.05, 0.1, 0.2]))
    )
    rng = np.random.default_rng(11)
    seen = set()
    for k in range(12):
        T = make_transform(None, rng.uniform(-0.1, 0.1, 3))
        T[:3, :3] = np.linalg.qr(rng.normal(size=(3, 3)))[0] * [1, 1, 1]
        if np.linalg.det(T[:3, :3]) < 0:
            T[:3, 0] *= -1
        held = AttachedBody("held", shape, T, touch_links=() if k % 3 == 0 else None)
        q = rng.uniform(panda.q_lower, panda.q_upper)
        fresh = RobotCollisionChecker(panda, scene)
        got = reused.check(q, 0.04, held)
        assert got == fresh.check(q, 0.04, held)
        assert reused.is_valid(q, 0.04, held) == (not got.in_collision)
        seen.add(got.in_collision)
    assert seen == {True, False}  # both outcomes occur


def test_allowed_pairs_and_table_box(panda):
    scene = CollisionScene()
    scene.add_box("table", [2.0, 2.0, 0.1], make_transform(None, [0.0, 0.0, -0.05]))
    q = panda.q_home.copy()
    q[1], q[3] = 1.6, -0.3
    checker = RobotCollisionChecker(panda, scene)
    assert ("panda_hand", "table") in checker.check(q, 0.04).pairs
    lenient = RobotCollisionChecker(panda, scene, allowed=[("panda_hand", "table")])
    assert ("panda_hand", "table") not in lenient.check(q, 0.04).pairs


def test_ur5_tool_parts_collide():
    palm = trimesh.creation.box([0.04, 0.12, 0.05])
    finger = trimesh.creation.box([0.02, 0.01, 0.06])
    tool = Tool(
        (
            ToolPart("palm", palm.vertices, palm.faces, make_transform(None, [0, 0, 0.025])),
            ToolPart(
                "finger_l", finger.vertices, finger.faces, make_transform(None, [0, 0.045, 0.08])
            ),
            ToolPart(
                "finger_r", finger.vertices, finger.faces, make_transform(None, [0, -0.045, 0.08])
            ),
        ),
        make_transform(None, [0, 0, 0.1]),
    )
    ur5 = load_robot("ur5", T_world_base=make_transform(None, [0, 0, 0.02]), tool=tool)
    scene = CollisionScene()
    scene.add_halfspace("table")
    checker = RobotCollisionChecker(ur5, scene)
    assert checker.check(ur5.q_home).pairs == ()
    tcp_z = ur5.fk(ur5.q_home)[2, 3]
    scene.add_box(
        "block", [0.3, 0.3, 0.1], make_transform(None, ur5.fk(ur5.q_home)[:3, 3] - [0, 0, 0.03])
    )
    pairs = checker.check(ur5.q_home).pairs
    assert ("finger_l", "block") in pairs and ("finger_r", "block") in pairs
    assert tcp_z > 0.1
    # a held object between the tool's fingers is allowed to touch them
    block = trimesh.creation.box([0.03, 0.1, 0.04])
    held = AttachedBody("held", mesh_geometry(block.vertices, block.faces), np.eye(4))
    scene.remove("block")
    assert checker.check(ur5.q_home, attached=held).pairs == ()
    strict = AttachedBody("held", held.geometry, np.eye(4), touch_links=("palm",))
    assert checker.check(ur5.q_home, attached=strict).pairs == (
        ("held", "finger_l"),
        ("held", "finger_r"),
    )
    with pytest.raises(InputError):
        checker.is_valid_batch(np.zeros((2, 5)))


def test_every_batch_size_and_a_moved_base_agree_with_brute_force():
    """Small batches (pinocchio kinematics), large ones (numpy kinematics, oriented-box pruning),
    a base away from the origin, a tilted half-space: all give the brute-force verdicts."""
    robot = load_robot("panda", T_world_base=make_transform(None, [0.1, -0.05, 0.02]))
    scene = obstacle_scene()
    scene.add_halfspace("slope", normal=(0.3, 0.0, 1.0), offset=-0.35)
    checker = RobotCollisionChecker(robot, scene)
    held = AttachedBody(
        "held", box_geometry([0.05, 0.08, 0.04]), make_transform(None, [0.0, 0.01, 0.03])
    )
    rng = np.random.default_rng(7)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(90, 7))
    Q[:30] = robot.q_home + rng.normal(0.0, 0.4, size=(30, 7))  # mostly free, near home
    Q = np.clip(Q, robot.q_lower, robot.q_upper)
    width = 0.05
    expected = np.array([not brute_force_pairs(robot, checker, scene, q, width, held) for q in Q])
    assert expected.any() and not expected.all()
    for size in (1, 3, SMALL_BATCH_MAX, SMALL_BATCH_MAX + 1, 90):
        got = np.concatenate(
            [checker.is_valid_batch(Q[i : i + size], width, held) for i in range(0, len(Q), size)]
        )
        np.testing.assert_array_equal(got, expected, err_msg=f"batches of {size}")
    for q, ok in zip(Q[:20], expected[:20], strict=True):
        assert checker.is_valid(q, width, held) == ok
        assert checker.check(q, width, held).pairs == brute_force_pairs(
            robot, checker, scene, q, width, held
        )


def test_stop_at_first_reports_the_rows_before_the_first_collision():
    robot = load_robot("panda")
    scene = obstacle_scene()
    checker = RobotCollisionChecker(robot, scene)
    rng = np.random.default_rng(3)
    Q = rng.uniform(robot.q_lower, robot.q_upper, size=(40, 7))
    full = checker.is_valid_batch(Q, 0.04)
    first = int(np.flatnonzero(~full)[0])
    assert 0 < first < len(Q) - 1  # the seed gives a valid prefix and a collision inside
    quick = checker.is_valid_batch(Q, 0.04, stop_at_first=True)
    np.testing.assert_array_equal(quick[:first], full[:first])
    assert not quick[first:].any()
    free = Q[full]
    assert checker.is_valid_batch(free, 0.04, stop_at_first=True).all()


def _sliding_tool() -> Tool:
    """A palm and two 10 mm thick fingers that slide along the flange's y axis with the width
    (each finger's inner face at y = ±width/2), stroke 0..0.08 m."""
    palm = trimesh.creation.box([0.04, 0.12, 0.05])
    finger = trimesh.creation.box([0.02, 0.01, 0.06])
    return Tool(
        (
            ToolPart("palm", palm.vertices, palm.faces, make_transform(None, [0, 0, 0.025])),
            ToolPart(
                "finger_l", finger.vertices, finger.faces, make_transform(None, [0, 0.005, 0.08]), 1
            ),
            ToolPart(
                "finger_r",
                finger.vertices,
                finger.faces,
                make_transform(None, [0, -0.005, 0.08]),
                -1,
            ),
        ),
        make_transform(None, [0, 0, 0.1]),
        width_limits=(0.0, 0.08),
    )


@pytest.mark.parametrize("n", [1, SMALL_BATCH_MAX + 1])  # pinocchio and numpy kinematics
def test_sliding_tool_fingers_sit_at_the_width_and_collide_there(n):
    tool = _sliding_tool()
    ur5 = load_robot("ur5", T_world_base=make_transform(None, [0, 0, 0.02]), tool=tool)
    assert ur5.width_limits == (0.0, 0.08)
    q = ur5.q_home
    T_flange = ur5.fk(q) @ np.linalg.inv(tool.T_flange_tcp)
    for w in (0.0, 0.03, 0.08, 0.2):  # 0.2 is clipped to the 0.08 stroke
        half = min(w, 0.08) / 2
        poses = ur5.link_poses(q, w)
        for name, sign in (("finger_l", 1), ("finger_r", -1)):
            expected = T_flange @ make_transform(None, [0, sign * (0.005 + half), 0.08])
            np.testing.assert_allclose(poses[name], expected, atol=1e-12)
        G = ur5.geom_poses(np.repeat(q[None], n, 0), w)
        k = [g.link for g in ur5.collision_geoms].index("finger_l")
        expected = T_flange @ make_transform(None, [0, 0.005 + half, 0.08])
        np.testing.assert_allclose(
            G[:, k, :3, 3], np.repeat(expected[None, :3, 3], n, 0), atol=1e-9
        )
    # a thin post (4 mm, 30 cm long along the flange's x) on the jaw line 43 mm from the TCP:
    # free with the jaws closed or at 50 mm (left finger 5..15 / 30..40 mm from the axis), hit
    # at 80 mm (40..50 mm) and at a width beyond the stroke (clipped to 80 mm)
    scene = CollisionScene()
    scene.add_halfspace("table")
    post_xyz = T_flange @ np.array([0.0, 0.043, 0.08, 1.0])
    along = np.abs(T_flange[:3, 0] * 0.3) + np.abs(T_flange[:3, 1] * 0.004)
    scene.add_box(
        "post", along + np.abs(T_flange[:3, 2] * 0.004), make_transform(None, post_xyz[:3])
    )
    checker = RobotCollisionChecker(ur5, scene)
    Q = np.repeat(q[None], n, 0)
    for w, hits in ((0.0, False), (0.05, False), (0.08, True), (0.3, True)):
        ok = checker.is_valid_batch(Q, w)
        assert ok.tolist() == [not hits] * n, w
        pairs = checker.check(q, w).pairs
        assert (("finger_l", "post") in pairs) == hits
    # independent check with trimesh/fcl: the finger box posed by hand at 80 mm
    import fcl

    box = fcl.CollisionObject(fcl.Box(0.02, 0.01, 0.06))
    T = T_flange @ make_transform(None, [0, 0.045, 0.08])
    box.setTransform(fcl.Transform(T[:3, :3], T[:3, 3]))
    post = fcl.CollisionObject(fcl.Box(*(along + np.abs(T_flange[:3, 2] * 0.004))))
    post.setTransform(fcl.Transform(np.eye(3), post_xyz[:3]))
    assert fcl.collide(box, post, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def test_tool_part_rejects_bad_jaw_sign_and_axis():
    v = trimesh.creation.box([0.01, 0.01, 0.01])
    with pytest.raises(InputError, match="jaw_sign"):
        ToolPart("f", v.vertices, v.faces, np.eye(4), 2)
    with pytest.raises(InputError, match="jaw_axis"):
        Tool((), np.eye(4), jaw_axis=[0, 0, 0])
    with pytest.raises(InputError, match="width_limits"):
        Tool((), np.eye(4), width_limits=(0.05, 0.01))
