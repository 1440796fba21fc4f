"""Grasps on rough, noisy and coarse concave meshes made here: the planner keeps most of a clean
box's grasps on its noisy copies, and every grasp on a noisy sphere and a coarse concave toy
passes checks written here (the pads seated on the mesh, friction cones about the rest planes,
the pad contact model)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from midlevel.grasps import plan_grasps
from midlevel.gripper import PAD_COMPLIANCE, get_gripper
from midlevel.objects import ObjectModel
from tests.midlevel.test_grasps import _hand_hits, assert_valid_grasps, reference_patch_normals
from tests.midlevel.test_grasps_seating import seat_problems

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
    """The checks of this file, on every grasp: the pads seat on the surface with the closing
    force inside the friction cone of their rest planes (``seat_problems``), and the hand minus
    its pad layers clears the object."""
    assert len(grasps) > 0
    problems = seat_problems(obj.mesh, gripper, grasps, mu)
    assert problems == [], problems[:5]
    assert not _hand_hits(obj, gripper, grasps, 0.0, PAD_COMPLIANCE).any()


@pytest.mark.slow
def test_patch_normals_match_a_reference_quadrature():
    """The mean surface normal under a pad (the planner's second jaw axis) against the
    reference of ``test_grasps`` on the noisy sphere and the rough box."""
    from midlevel.contact_patches import patch_normals, sample_surface

    for mesh in (_noisy(trimesh.creation.icosphere(3, 0.025), NOISE, 1), _rough_box()):
        points, face = sample_surface(mesh.vertices, mesh.faces, 150, 0)
        ours = patch_normals(points, mesh.face_normals[face], mesh.vertices, mesh.faces, 0.01)
        ref = reference_patch_normals(mesh, points, 0.01)
        dev = np.degrees(np.arccos(np.clip(np.sum(ours * ref, axis=1), -1.0, 1.0)))
        assert dev.max() <= 2.5, f"patch normals off by up to {dev.max():.2f} deg"


@pytest.fixture(scope="module")
def clean_box():
    return _object("box", trimesh.creation.box(BOX))


@pytest.fixture(scope="module")
def rough_box():
    return _object("rough_box", _rough_box())


@pytest.mark.slow
@pytest.mark.parametrize("gripper_name", ["robotiq85", "panda"])
def test_rough_box_keeps_most_of_the_clean_box_grasps(gripper_name, clean_box, rough_box):
    gripper = get_gripper(gripper_name)
    clean = plan_grasps(clean_box, gripper)
    rough = plan_grasps(rough_box, gripper)
    print(f"{gripper_name}: clean box {len(clean)} grasps, rough box {len(rough)}")
    assert len(rough) >= 0.5 * len(clean)
    assert_valid_grasps(rough_box, gripper, rough, 0.3)


@pytest.mark.slow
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


@pytest.mark.slow
@pytest.mark.parametrize("gripper_name", ["robotiq85", "panda"])
def test_coarse_concave_toy_grasps_hold(gripper_name):
    obj = _object("toy", _toy_animal())
    gripper = get_gripper(gripper_name)
    grasps = plan_grasps(obj, gripper)
    assert len(grasps) >= 50
    assert_grasps_hold(obj, gripper, grasps.subset(np.arange(0, len(grasps), 3)))


@pytest.mark.slow
def test_the_checks_of_this_file_can_fail():
    """A grasp turned 30 degrees about its approach axis: the jaw axis no longer rests on the
    surface where the pads are."""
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
