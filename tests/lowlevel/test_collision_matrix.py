"""The derived self-collision matrix: its classification checked against independent
computations (the URDF's joint tree, fcl on the posed geometries, fresh samples), applying it
to a robot, and its agreement with the shipped SRDFs of the Panda and the UR5."""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET

import fcl
import numpy as np
import pytest
import trimesh

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.collision_matrix import (
    ADJACENT,
    ALWAYS,
    DEFAULT,
    NEVER,
    REASONS,
    compute_collision_matrix,
    geometry_pairs,
    sample_configurations,
)
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_loading import example_robot_data_dir, parse_srdf
from lowlevel.tool import Tool, ToolPart

ROBOTS = example_robot_data_dir() / "robots"
PANDA_URDF = ROBOTS / "panda_description" / "urdf" / "panda.urdf"
PANDA_SRDF = ROBOTS / "panda_description" / "srdf" / "panda.srdf"
UR5_URDF = ROBOTS / "ur_description" / "urdf" / "ur5_joint_limited_robot.urdf"
UR5_SRDF = ROBOTS / "ur_description" / "srdf" / "ur5_joint_limited_robot.srdf"

#: Fresh samples (another seed) of the soundness check.
FRESH_SAMPLES = 20_000


@pytest.fixture(scope="module")
def panda() -> Robot:
    # the shipped configuration's arguments (lowlevel.robots), without its SRDF
    return Robot.from_urdf(
        PANDA_URDF,
        "panda_hand_tcp",
        arm_joints=[f"panda_joint{i}" for i in range(1, 8)],
        srdf_path=None,
        name="panda",
    )


@pytest.fixture(scope="module")
def ur5() -> Robot:
    return Robot.from_urdf(UR5_URDF, "tool0", srdf_path=None, name="ur5")


@pytest.fixture(scope="module")
def matrices(panda, ur5):
    out = {}
    for name, robot in (("panda", panda), ("ur5", ur5)):
        t = time.perf_counter()
        m = compute_collision_matrix(robot)
        out[name] = (m, time.perf_counter() - t)
    return out


# --- independent computations -----------------------------------------------------------------
def _urdf_adjacent(urdf, links_with_geometry: set[str]) -> set[tuple[str, str]]:
    """Parent/child pairs among the links with geometry, from the URDF's joints (a link
    without geometry in between is passed through), and links joined by fixed joints only."""
    root = ET.parse(urdf).getroot()
    parent, fixed = {}, {}
    for j in root.findall("joint"):
        child_el, parent_el = j.find("child"), j.find("parent")
        assert child_el is not None and parent_el is not None
        child = child_el.get("link")
        parent[child] = parent_el.get("link")
        fixed[child] = j.get("type") == "fixed"
    out = set()

    def geometric_parent(link):
        p = parent.get(link)
        while p is not None and p not in links_with_geometry:
            p = parent.get(p)
        return p

    def rigid_root(link):  # the link above a chain of fixed joints (the same joint frame)
        while fixed.get(link, False):
            link = parent[link]
        return link

    for a in links_with_geometry:
        p = geometric_parent(a)
        if p is not None:
            out.add(tuple(sorted((a, p))))
    for a in links_with_geometry:
        for b in links_with_geometry:
            if a < b and rigid_root(a) == rigid_root(b):
                out.add((a, b))
    return out


def _fcl_shape(g):
    if g.kind == "mesh":
        return mesh_geometry(g.vertices, g.faces)
    if g.kind == "box":
        return fcl.Box(*(2.0 * np.asarray(g.params)))
    if g.kind == "sphere":
        return fcl.Sphere(g.params[0])
    if g.kind == "cylinder":
        return fcl.Cylinder(g.params[0], 2.0 * g.params[1])
    return fcl.Capsule(g.params[0], 2.0 * g.params[1])


def _links_collide(robot: Robot, q: np.ndarray, width: float) -> set[tuple[str, str]]:
    """Every colliding link pair at ``q``: fcl on every geometry pair, no broad phase."""
    poses = robot.geom_poses(q[None], width)[0]
    objs = []
    for g, T in zip(robot.collision_geoms, poses, strict=True):
        objs.append(
            (g.link, fcl.CollisionObject(_fcl_shape(g), fcl.Transform(T[:3, :3], T[:3, 3])))
        )
    out = set()
    for i, (la, oa) in enumerate(objs):
        for lb, ob in objs[i + 1 :]:
            if la != lb and fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()):
                out.add((la, lb) if la < lb else (lb, la))
    return out


def _only_pairs(robot: Robot, pairs) -> Robot:
    """A copy of ``robot`` checking exactly ``pairs`` for self-collision."""
    keep = {tuple(sorted(p)) for p in pairs}
    other = robot.with_disabled_pairs(())
    other.disabled_pairs = frozenset(frozenset(p) for p in geometry_pairs(robot) if p not in keep)
    return other


def _colliding_in_samples(robot: Robot, pairs, n: int, seed: int, width: float) -> set:
    """The pairs of ``pairs`` colliding in some of ``n`` fresh samples."""
    pairs = list(pairs)
    if not pairs:
        return set()
    Q = sample_configurations(robot, n, np.random.default_rng(seed))
    found = set()
    for pair in pairs:  # one pair at a time: a configuration's verdict is about that pair
        checker = RobotCollisionChecker(_only_pairs(robot, [pair]), CollisionScene())
        if not checker.is_valid_batch(Q, width).all():
            found.add(pair)
    return found


# --- the classification ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_every_pair_is_classified_once(name, matrices, panda, ur5):
    robot = {"panda": panda, "ur5": ur5}[name]
    m, _ = matrices[name]
    disabled = [(a, b) for a, b, _ in m.disabled]
    assert sorted(disabled + list(m.checked)) == geometry_pairs(robot)
    assert len(set(disabled)) == len(disabled)
    assert {r for _, _, r in m.disabled} <= set(REASONS)
    counts = m.counts()
    assert sum(counts[r] for r in REASONS) == len(disabled)
    assert counts["checked"] == len(m.checked)
    assert m.samples == 10_000 and m.seed == 0 and m.width == robot.width_limits[1]


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_adjacent_pairs_are_those_of_the_urdf_tree(name, matrices):
    m, _ = matrices[name]
    urdf = {"panda": PANDA_URDF, "ur5": UR5_URDF}[name]
    assert set(m.pairs(ADJACENT)) == _urdf_adjacent(urdf, set(m.links))


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_default_pairs_are_those_colliding_at_the_default_configuration(name, matrices, panda, ur5):
    robot = {"panda": panda, "ur5": ur5}[name]
    m, _ = matrices[name]
    q0 = robot.clip(np.zeros(robot.n_arm))
    colliding = _links_collide(robot, q0, m.width) - set(m.pairs(ADJACENT))
    assert set(m.pairs(DEFAULT)) == colliding


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_checked_pairs_are_not_always_colliding(name, matrices, panda, ur5):
    """A checked pair collides in at most the "always" fraction of fresh samples (with
    sampling slack), and an "always" pair in more."""
    robot = {"panda": panda, "ur5": ur5}[name]
    m, _ = matrices[name]
    Q = sample_configurations(robot, 400, np.random.default_rng(7))
    for pair in list(m.checked) + list(m.pairs(ALWAYS)):
        checker = RobotCollisionChecker(_only_pairs(robot, [pair]), CollisionScene())
        frac = 1.0 - checker.is_valid_batch(Q, m.width).mean()
        if pair in m.checked:
            assert frac < 0.99, pair
        else:
            assert frac > 0.9, pair


def test_the_same_seed_gives_the_same_matrix(ur5):
    a = compute_collision_matrix(ur5, samples=500, seed=3)
    b = compute_collision_matrix(ur5, samples=500, seed=3)
    assert a == b
    assert a.seed == 3 and a.samples == 500


def test_bad_parameters_name_the_robot_file(ur5):
    with pytest.raises(InputError, match="ur5_joint_limited_robot.urdf"):
        compute_collision_matrix(ur5, samples=0)
    with pytest.raises(InputError, match="always_fraction"):
        compute_collision_matrix(ur5, samples=10, always_fraction=1.5)


def test_tool_parts_are_links():
    box = trimesh.creation.box((0.04, 0.04, 0.06))
    T = np.eye(4)
    T[2, 3] = 0.03
    tool = Tool(
        (ToolPart("tool_body", box.vertices, box.faces, T),), np.eye(4), flange_frame="tool0"
    )
    robot = Robot.from_urdf(UR5_URDF, "tool_tcp", srdf_path=None, tool=tool)
    m = compute_collision_matrix(robot, samples=300)
    assert "tool_body" in m.links
    # the part hangs on the flange of wrist_3_link: adjacent to it (and rigid with ee_link)
    assert m.reason("tool_body", "wrist_3_link") == ADJACENT
    assert m.reason("ee_link", "tool_body") == ADJACENT
    assert any("tool_body" in (a, b) for a, b in m.checked + m.pairs(NEVER))


# --- applying it ------------------------------------------------------------------------------
def test_with_disabled_pairs_makes_new_checkers_skip_them(panda, matrices):
    m, _ = matrices["panda"]
    q0 = panda.clip(np.zeros(panda.n_arm))
    default = m.pairs(DEFAULT)
    assert default, "the Panda's convex hulls touch at the default configuration"
    before = RobotCollisionChecker(panda, CollisionScene())
    assert set(default) <= set(before.check(q0, m.width).pairs)
    derived = panda.with_disabled_pairs(m.disabled_pairs)
    assert derived is not panda and m.disabled_pairs <= derived.disabled_pairs
    assert panda.disabled_pairs < derived.disabled_pairs  # the original is unchanged
    after = RobotCollisionChecker(derived, CollisionScene())
    assert not set(default) & set(after.check(q0, m.width).pairs)
    assert set(default) <= set(before.check(q0, m.width).pairs)  # the old checker still checks
    np.testing.assert_array_equal(derived.fk(q0), panda.fk(q0))


def test_with_disabled_pairs_refuses_unknown_links(panda):
    with pytest.raises(InputError, match=r"panda\.urdf.*no_such_link"):
        panda.with_disabled_pairs([("panda_link1", "no_such_link")])
    with pytest.raises(InputError, match="two distinct links"):
        panda.with_disabled_pairs([("panda_link1", "panda_link1")])


# --- agreement with the shipped SRDFs ---------------------------------------------------------
def agreement(robot: Robot, m, srdf, fresh_samples: int = FRESH_SAMPLES) -> dict:
    """The agreement figures of matrix ``m`` with the SRDF's disabled pairs:

    * ``structural``: the fraction of our adjacent/always pairs the SRDF disables too;
    * ``srdf_covered``: the fraction of the SRDF's disabled pairs we disable too;
    * ``same``: the fraction of all pairs of links with geometry classified alike;
    * ``unsound``: our "never" pairs that collide in fresh samples (another seed), and
      ``ours_not_srdf``: the pairs we disable that the SRDF checks, with our reason.
    """
    srdf_disabled, _ = parse_srdf(srdf)
    pairs = geometry_pairs(robot)
    ours = {(a, b) for a, b, _ in m.disabled}
    theirs = {p for p in pairs if frozenset(p) in srdf_disabled}
    structural = [p for p in m.pairs(ADJACENT) + m.pairs(ALWAYS)]
    never = m.pairs(NEVER)
    unsound = _colliding_in_samples(robot, never, fresh_samples, 12345, m.width)
    return {
        "pairs": len(pairs),
        "structural": sum(p in theirs for p in structural) / max(1, len(structural)),
        "srdf_covered": len(theirs & ours) / max(1, len(theirs)),
        "same": sum((p in ours) == (p in theirs) for p in pairs) / len(pairs),
        "unsound": sorted(unsound),
        "ours_not_srdf": sorted((p, m.reason(*p)) for p in ours - theirs),
        "srdf_not_ours": sorted(theirs - ours),
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_agreement_with_the_shipped_srdf(name, matrices, panda, ur5, capsys):
    robot = {"panda": panda, "ur5": ur5}[name]
    srdf = {"panda": PANDA_SRDF, "ur5": UR5_SRDF}[name]
    m, seconds = matrices[name]
    a = agreement(robot, m, srdf)
    with capsys.disabled():
        print(
            f"\n{name}: {m.samples} samples in {seconds:.2f} s; counts {m.counts()}; "
            f"{a['pairs']} pairs, classified alike {a['same']:.3f}; adjacent/always also in the "
            f"SRDF {a['structural']:.3f}; SRDF pairs we disable {a['srdf_covered']:.3f}; "
            f"never pairs colliding in {FRESH_SAMPLES} fresh samples: {a['unsound']}; "
            f"we disable, SRDF checks: {a['ours_not_srdf']}; "
            f"SRDF disables, we check: {a['srdf_not_ours']}"
        )
    # (i) the structural pairs (adjacent, always) are disabled by the SRDF too
    assert a["structural"] == 1.0
    # (iii) soundness: no pair we call "never" collides in fresh samples
    assert a["unsound"] == []
    # the pairs we disable and the SRDF checks are in collision at the default configuration
    # (the convex hulls are fatter than the meshes MoveIt saw), never "never" pairs
    assert all(reason == DEFAULT for _, reason in a["ours_not_srdf"])
    # (ii) most pairs are classified alike (the SRDFs keep a few more pairs disabled)
    assert a["same"] >= 0.85
