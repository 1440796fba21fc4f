"""Gripper models: finger placement against the TCP convention, stroke, the Panda hand."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from lowlevel.errors import InputError
from midlevel.gripper import APPROACH_AXIS, JAW_AXIS, Gripper, get_gripper, robotiq_2f85
from midlevel.panda_hand import PANDA_TCP_OFFSET, panda_description_dir, panda_hand


def _part_vertices(gripper: Gripper, width: float) -> dict[str, np.ndarray]:
    poses = gripper.part_poses(width)
    return {
        p.name: p.vertices @ T[:3, :3].T + T[:3, 3]
        for p, T in zip(gripper.parts, poses, strict=True)
    }


@pytest.mark.parametrize("name", ["robotiq85", "panda"])
def test_fingers_inner_faces_at_half_width(name):
    g = get_gripper(name)
    for width in (0.0, 0.02, 0.5 * g.max_width, g.max_width):
        v = _part_vertices(g, width)
        left, right = v["finger_left"], v["finger_right"]
        assert left[:, 1].min() == pytest.approx(width / 2, abs=2e-4)
        assert right[:, 1].max() == pytest.approx(-width / 2, abs=2e-4)
        # mirror images of each other about the x-z plane
        assert np.allclose(np.sort(left[:, 1]), np.sort(-right[:, 1]), atol=1e-9)
        # the pads straddle the TCP along the approach axis, and cover it in x
        for f in (left, right):
            assert f[:, 2].min() <= -g.finger_length / 2 + 1e-9
            assert f[:, 2].max() >= g.finger_length / 2 - 1e-9
            assert (
                f[:, 0].min() <= -g.pad_width / 2 + 1e-9 and f[:, 0].max() >= g.pad_width / 2 - 1e-9
            )


@pytest.mark.parametrize("name", ["robotiq85", "panda"])
def test_nothing_between_the_pads(name):
    """At any width, no part occupies the slab |y| < width/2 around the TCP."""
    g = get_gripper(name)
    width = 0.6 * g.max_width
    hand = g.mesh(width)
    pts = trimesh.sample.sample_surface(hand, 5000, seed=1)[0]
    near_tcp = (np.abs(pts[:, 0]) < 0.01) & (np.abs(pts[:, 2]) < 0.005)
    assert np.all(np.abs(pts[near_tcp, 1]) >= width / 2 - 2e-4)
    # the palm is behind the TCP (negative approach)
    assert hand.bounds[1] @ APPROACH_AXIS < 0.02


def test_part_poses_shapes_and_batching():
    g = robotiq_2f85()
    k = len(g.parts)
    assert g.part_poses(0.03).shape == (k, 4, 4)
    batch = g.part_poses(np.array([0.0, 0.03, 0.08]))
    assert batch.shape == (3, k, 4, 4)
    assert np.allclose(batch[1], g.part_poses(0.03))
    assert np.allclose(JAW_AXIS, [0, 1, 0]) and np.allclose(APPROACH_AXIS, [0, 0, 1])


def test_robotiq_stroke():
    g = get_gripper("robotiq85")
    assert g.name == "robotiq85" and g.max_width == pytest.approx(0.085)
    g.check_width(0.085)
    with pytest.raises(InputError, match="stroke"):
        g.check_width(0.09)


def test_panda_hand_geometry():
    g = get_gripper("panda")
    assert g.name == "panda"
    assert g.max_width == pytest.approx(0.08) and g.min_width == 0.0
    assert [p.name for p in g.parts] == ["palm", "finger_left", "finger_right"]
    assert [p.finger_sign for p in g.parts] == [0, 1, -1]
    v = _part_vertices(g, 0.08)
    # fingertips 8.8 mm past the TCP; the palm ends 37.4 mm behind it
    assert v["finger_left"][:, 2].max() == pytest.approx(0.0088, abs=3e-4)
    assert v["palm"][:, 2].max() == pytest.approx(0.066 - PANDA_TCP_OFFSET, abs=5e-4)
    assert v["palm"][:, 2].min() < -PANDA_TCP_OFFSET
    # the fingers at full stroke stay within the palm's span in y
    assert v["finger_left"][:, 1].max() < v["palm"][:, 1].max()
    # mount: TCP 103.4 mm along the flange z, hand turned by -45 degrees
    T = g.T_mount_tcp
    assert np.allclose(T[:3, 3], [0, 0, PANDA_TCP_OFFSET])
    assert np.allclose(T[:3, 0], [np.cos(-np.pi / 4), np.sin(-np.pi / 4), 0])
    # every part is a closed convex mesh
    for p in g.parts:
        m = trimesh.Trimesh(p.vertices, p.faces)
        assert m.is_watertight and m.is_convex and m.volume > 0


def test_panda_meshes_come_from_the_installed_package():
    root = panda_description_dir()
    assert (root / "meshes" / "collision" / "hand.stl").is_file()
    assert Path(sys.prefix).resolve() in root.resolve().parents or any(
        Path(p).resolve() in root.resolve().parents for p in sys.path if p
    )
    hand = trimesh.load(root / "meshes" / "collision" / "hand.stl", force="mesh")
    palm = panda_hand().parts[0]
    assert np.allclose(palm.vertices.min(axis=0), hand.vertices.min(axis=0), atol=1e-6)


def test_unknown_gripper():
    with pytest.raises(InputError, match="known grippers: panda, robotiq85"):
        get_gripper("barrett")


@pytest.mark.parametrize("name", ["panda", "robotiq85"])
def test_fixed_parts_grown_by_the_clearance_hold_every_point_that_near(name):
    """strict_parts(clearance=c): each fixed part holds every point within c of the original
    part (points pushed c out along the original's face normals, checked against the grown
    part's hull planes), and fits in the original's box grown by c * sqrt(3)."""
    from scipy.spatial import ConvexHull

    gripper = get_gripper(name)
    c = 5e-4
    grown = {p.name: p for p in gripper.strict_parts(1e-3, c)}
    rng = np.random.default_rng(0)
    for part in gripper.parts:
        if part.finger_sign != 0:
            continue
        g = grown[part.name]
        np.testing.assert_array_equal(g.T_tcp_part_closed, part.T_tcp_part_closed)
        hull = ConvexHull(part.vertices)
        eq = ConvexHull(g.vertices).equations
        # points on the original's faces, pushed out by c along each face's normal
        face = rng.integers(len(hull.simplices), size=500)
        a, b = rng.random((2, 500))
        flip = a + b > 1
        a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
        tri = part.vertices[hull.simplices[face]]
        pts = (
            tri[:, 0] + a[:, None] * (tri[:, 1] - tri[:, 0]) + b[:, None] * (tri[:, 2] - tri[:, 0])
        )
        pts += c * hull.equations[face, :3]
        assert np.all(pts @ eq[:, :3].T + eq[:, 3] <= 1e-12)
        lo, hi = part.vertices.min(axis=0), part.vertices.max(axis=0)
        assert np.all(g.vertices >= lo - c * np.sqrt(3) - 1e-12)
        assert np.all(g.vertices <= hi + c * np.sqrt(3) + 1e-12)
    # fingers are the pad-clipped backs whatever the clearance
    fingers = [p for p in gripper.strict_parts(1e-3, c) if p.finger_sign != 0]
    for f, ref in zip(
        fingers, [p for p in gripper.strict_parts(1e-3) if p.finger_sign != 0], strict=True
    ):
        np.testing.assert_array_equal(f.vertices, ref.vertices)
    with pytest.raises(InputError, match="hand clearance"):
        gripper.strict_parts(1e-3, -1e-4)
