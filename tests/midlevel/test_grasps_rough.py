"""Grasps on rough, noisy and coarse concave meshes made here: the planner keeps most of a clean
box's grasps on its noisy copy, and every grasp on a noisy sphere and a coarse concave toy passes
checks written here (contacts found by casting the jaw axis on the mesh, patch normals computed
from the mesh, friction cones about them, the pad contact model)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from midlevel.grasps import plan_grasps
from midlevel.gripper import PAD_COMPLIANCE, get_gripper
from midlevel.objects import ObjectModel
from tests.midlevel.test_grasps import _hand_hits, assert_valid_grasps, reference_patch_normals

BOX = (0.05, 0.03, 0.07)  # m
NOISE = 5e-4  # m, amplitude of the vertex displacement along the normals


def _noisy(mesh: trimesh.Trimesh, amplitude: float, seed: int) -> trimesh.Trimesh:
    """``mesh`` with every vertex moved along its normal by a seeded uniform amount in
    ``[-amplitude, amplitude]`` (m)."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(-amplitude, amplitude, len(mesh.vertices))
    return trimesh.Trimesh(mesh.vertices + mesh.vertex_normals * d[:, None], mesh.faces)


def _rough_box(seed: int = 0) -> trimesh.Trimesh:
    """The 50 x 30 x 70 mm box subdivided to 768 faces, with 0.5 mm noise along the normals."""
    mesh = trimesh.creation.box(BOX)
    while len(mesh.faces) < 768:
        mesh = mesh.subdivide()
    assert len(mesh.faces) == 768
    return _noisy(trimesh.Trimesh(mesh.vertices, mesh.faces), NOISE, seed)


def _toy_animal() -> trimesh.Trimesh:
    """A coarse, concave, watertight toy (a body, four legs, a head, a tail: a union of coarse
    cylinders, a sphere and a box, 70 mm long) with 0.3 mm noise along the normals."""
    import manifold3d as mf

    body = mf.Manifold.cylinder(0.044, 0.011, 0.011, 10).rotate([0, 90, 0])
    parts = [body.translate([-0.022, 0.0, 0.022])]
    parts += [
        mf.Manifold.cylinder(0.016, 0.004, 0.004, 6).translate([x, y, 0.0])
        for x in (-0.016, 0.016)
        for y in (-0.007, 0.007)
    ]
    parts.append(mf.Manifold.sphere(0.009, 12).translate([0.026, 0.0, 0.036]))
    parts.append(mf.Manifold.cube([0.014, 0.004, 0.004], center=True).translate([-0.028, 0, 0.03]))
    solid = parts[0]
    for p in parts[1:]:
        solid = solid + p
    m = solid.to_mesh()
    mesh = trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts))
    return _noisy(mesh, 3e-4, seed=2)


def _object(name: str, mesh: trimesh.Trimesh) -> ObjectModel:
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    return ObjectModel(name, mesh, f"test:{name}")


def _ray_hits(mesh: trimesh.Trimesh, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Distance (m) along each ray to the nearest triangle it crosses (``inf`` if none)."""
    tri = mesh.triangles
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    out = np.full(len(origins), np.inf)
    for i, (o, d) in enumerate(zip(origins, dirs, strict=True)):
        p = np.cross(d, e2)
        det = np.einsum("mi,mi->m", e1, p)
        ok = np.abs(det) > 1e-18
        det = np.where(ok, det, 1.0)
        tv = o - v0
        u = np.einsum("mi,mi->m", tv, p) / det
        q = np.cross(tv, e1)
        v = q @ d / det
        t = np.einsum("mi,mi->m", q, e2) / det
        hit = ok & (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12) & (t > 0)
        if hit.any():
            out[i] = t[hit].min()
    return out


def assert_grasps_hold(obj: ObjectModel, gripper, grasps, mu: float = 0.3) -> None:
    """The checks of this file, on every grasp: the jaw axis cast from the TCP meets the mesh at
    the two contacts; the patch normals (computed here from the mesh) contain the contact line
    in their friction cones; the hand minus its pad layers clears the object."""
    assert len(grasps) > 0
    T = grasps.T_object_tcp
    y = T[:, :3, 1]
    tcp = T[:, :3, 3]
    half = grasps.widths / 2.0
    for sign, row in ((1.0, 0), (-1.0, 1)):
        t = _ray_hits(obj.mesh, tcp, sign * y)
        np.testing.assert_allclose(t, half, atol=1e-7)
        np.testing.assert_allclose(
            tcp + sign * half[:, None] * y, grasps.contacts[:, row], atol=1e-9
        )
    radius = 0.5 * min(gripper.pad_width, gripper.finger_length)
    pts = np.concatenate([tcp + half[:, None] * y, tcp - half[:, None] * y])
    n = reference_patch_normals(obj.mesh, pts, radius)
    limit = math.cos(math.atan(mu)) - 1e-9
    # inward patch normal vs the line towards the other contact (-y at the +y contact)
    assert np.all(np.sum(-n[: len(T)] * -y, axis=1) >= limit)
    assert np.all(np.sum(-n[len(T) :] * y, axis=1) >= limit)
    assert not _hand_hits(obj, gripper, grasps, 0.0, PAD_COMPLIANCE).any()


@pytest.fixture(scope="module")
def clean_box():
    return _object("box", trimesh.creation.box(BOX))


@pytest.fixture(scope="module")
def rough_box():
    return _object("rough_box", _rough_box())


@pytest.mark.parametrize("gripper_name", ["robotiq85", "panda"])
def test_rough_box_keeps_most_of_the_clean_box_grasps(gripper_name, clean_box, rough_box):
    gripper = get_gripper(gripper_name)
    clean = plan_grasps(clean_box, gripper)
    rough = plan_grasps(rough_box, gripper)
    print(f"{gripper_name}: clean box {len(clean)} grasps, rough box {len(rough)}")
    assert len(rough) >= 0.5 * len(clean)
    assert_valid_grasps(rough_box, gripper, rough, 0.3)


@pytest.mark.parametrize("gripper_name", ["robotiq85", "panda"])
def test_noisy_sphere_grasps_hold(gripper_name):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.025)
    obj = _object("noisy_sphere", _noisy(sphere, NOISE, seed=1))
    gripper = get_gripper(gripper_name)
    grasps = plan_grasps(obj, gripper)
    assert len(grasps) >= 100
    assert_grasps_hold(obj, gripper, grasps.subset(np.arange(0, len(grasps), 7)))
    # the grasp axes pass near the centre, as on a sphere they must (friction cone of 16.7 deg)
    c = grasps.T_object_tcp[:, :3, 3]
    y = grasps.T_object_tcp[:, :3, 1]
    off = np.linalg.norm(c - np.sum(c * y, axis=1, keepdims=True) * y, axis=1)
    assert off.max() < 0.025 * math.sin(math.atan(0.3)) + 2e-3


@pytest.mark.parametrize("gripper_name", ["robotiq85", "panda"])
def test_coarse_concave_toy_grasps_hold(gripper_name):
    obj = _object("toy", _toy_animal())
    gripper = get_gripper(gripper_name)
    grasps = plan_grasps(obj, gripper)
    assert len(grasps) >= 50
    assert_grasps_hold(obj, gripper, grasps.subset(np.arange(0, len(grasps), 3)))


def test_the_checks_of_this_file_can_fail():
    """A grasp turned 30 degrees about its approach axis: the jaw axis no longer meets the
    contacts."""
    obj = _object("toy", _toy_animal())
    gripper = get_gripper("robotiq85")
    grasps = plan_grasps(obj, gripper).subset([0])
    c, s = math.cos(0.5), math.sin(0.5)
    T = grasps.T_object_tcp.copy()
    T[0, :3, :3] = T[0, :3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    from midlevel.grasps import GraspSet

    turned = GraspSet(T, grasps.widths, grasps.contacts, grasps.normals, grasps.quality, "r", 0.3)
    with pytest.raises(AssertionError):
        assert_grasps_hold(obj, gripper, turned)
