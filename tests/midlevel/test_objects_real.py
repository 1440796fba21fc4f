"""Meshes as users bring them: open, made of overlapping parts, flat, in the wrong unit, large.

Every mesh is made in the test; expected volumes, centres of mass, hits and insides come from
an independent computation (analytic solids, scipy's convex hull, the all-pairs numpy tests).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from lowlevel.errors import InputError
from midlevel import hand_collision, mesh_queries
from midlevel.contact_patches import sample_surface
from midlevel.grasps import plan_grasps
from midlevel.mesh_queries import first_ray_hits, points_inside
from midlevel.objects import MeshRepairWarning, MeshScaleError, ObjectModel, load_object
from midlevel.placements import stable_placements
from tamp.core.task_checks import SCENE_SCALE_HINT
from tamp.tools.cli import main
from tamp.tools.commands.common import CLI_SCALE_HINT
from tests.text import assert_contains_close, assert_text_close

SIZE = np.array([0.04, 0.03, 0.02])
#: STL files hold float32 vertices: volumes agree to about 1e-7.
REL = 1e-6


def _export(tmp_path, mesh: trimesh.Trimesh, name: str = "mesh.stl"):
    path = tmp_path / name
    mesh.export(path)
    return path


def _load_warned(path, **kw):
    """``load_object`` and the list of warnings it gave."""
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        obj = load_object(path, **kw)
    return obj, [w for w in record if issubclass(w.category, UserWarning)]


# --- open meshes -----------------------------------------------------------------------------
@pytest.mark.parametrize("removed", ["one triangle", "one side"])
def test_box_with_a_face_removed_is_closed_to_the_box(tmp_path, removed):
    box = trimesh.creation.box(SIZE)
    up = box.face_normals[:, 2] > 0.5  # the two triangles of the top side
    drop = np.nonzero(up)[0][:1] if removed == "one triangle" else np.nonzero(up)[0]
    keep = np.setdiff1d(np.arange(len(box.faces)), drop)
    path = _export(tmp_path, trimesh.Trimesh(box.vertices, box.faces[keep], process=False))
    obj, record = _load_warned(path)
    assert len(record) == 1 and record[0].category is MeshRepairWarning
    assert "open" in str(record[0].message) and "closed the holes" in str(record[0].message)
    assert obj.repair == "closed" and obj.mesh.is_watertight
    assert obj.volume == pytest.approx(float(np.prod(SIZE)), rel=REL)
    np.testing.assert_allclose(obj.center_of_mass, 0.0, atol=1e-8)  # the box is centred


def test_open_cylinder_gets_both_caps(tmp_path):
    """Two many-sided planar holes (trimesh's own filler closes triangles and quads only)."""
    r, h, n = 0.02, 0.05, 48
    cyl = trimesh.creation.cylinder(r, h, sections=n)
    side = np.abs(cyl.face_normals[:, 2]) < 0.5
    path = _export(tmp_path, trimesh.Trimesh(cyl.vertices, cyl.faces[side], process=False))
    obj, record = _load_warned(path)
    assert len(record) == 1 and "2 holes" in str(record[0].message)
    prism = 0.5 * n * r**2 * np.sin(2 * np.pi / n) * h  # the n-gon prism
    assert obj.volume == pytest.approx(prism, rel=REL)


def test_hole_too_large_to_close_plans_on_the_convex_hull(tmp_path):
    """A sphere with a quarter cut away: the hole's rim is two half circles at right angles,
    neither planar nor small."""
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    c = sphere.triangles_center
    keep = ~((c[:, 0] > 0) & (c[:, 2] > 0))
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False)
    open_mesh.remove_unreferenced_vertices()
    path = _export(tmp_path, open_mesh)
    obj, record = _load_warned(path)
    assert len(record) == 1 and record[0].category is MeshRepairWarning
    text = str(record[0].message)
    assert text.startswith(f"{path}: the mesh is open (")
    assert "too large or irregular to close; planning on its convex hull instead" in text
    assert "\n" not in text
    assert obj.repair == "hull" and obj.mesh.is_watertight and obj.mesh.is_convex
    hull = ConvexHull(np.asarray(open_mesh.vertices))
    assert obj.volume == pytest.approx(hull.volume, rel=REL)


def _point_surface_distances(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """``(p,)`` distance (m) from each point to the nearest of the mesh's triangles: the
    nearest point of each triangle's plane when it projects inside, else of its edges."""
    tri = np.asarray(mesh.triangles)[None]  # (1, m, 3, 3)
    P = np.asarray(points, dtype=float)[:, None]  # (p, 1, 3)
    a, b, c = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    foot = P - np.sum((P - a) * n, axis=-1, keepdims=True) * n
    inside = np.ones(foot.shape[:2], dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.sum(np.cross(v - u, foot - u) * n, axis=-1) >= 0
    best = np.where(inside, np.linalg.norm(P - foot, axis=-1), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        s = np.clip(np.sum((P - u) * (v - u), axis=-1) / np.sum((v - u) ** 2, axis=-1), 0, 1)
        best = np.minimum(best, np.linalg.norm(P - (u + s[..., None] * (v - u)), axis=-1))
    return best.min(axis=1)


@pytest.mark.slow
@pytest.mark.parametrize("gripper_name", ["panda", "robotiq85"])
def test_grasps_of_a_hull_substitute_touch_the_surface_itself(tmp_path, gripper_name):
    """The sphere with a quarter cut away, planned on its convex hull: grasps whose fingers
    would close on the hull's flat bridges over the cut-away quarter (nothing there to hold)
    are dropped; every contact kept lies within the pad compliance (1 mm) of the file's own
    surface."""
    import dataclasses

    from midlevel.gripper import PAD_COMPLIANCE, get_gripper

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    c = sphere.triangles_center
    keep = ~((c[:, 0] > 0) & (c[:, 2] > 0))
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=False)
    open_mesh.remove_unreferenced_vertices()
    obj, _ = _load_warned(_export(tmp_path, open_mesh))
    assert obj.surface is not None and len(obj.surface.faces) == len(open_mesh.faces)
    gripper = get_gripper(gripper_name)
    grasps = plan_grasps(obj, gripper)
    assert len(grasps) >= 20
    dist = _point_surface_distances(grasps.contacts.reshape(-1, 3), open_mesh)
    assert dist.max() <= PAD_COMPLIANCE + 1e-9
    # the hull alone has grasps on its bridges: the surface is what removed them
    hull_only = plan_grasps(dataclasses.replace(obj, surface=None), gripper)
    off = _point_surface_distances(hull_only.contacts.reshape(-1, 3), open_mesh) > PAD_COMPLIANCE
    assert off.any() and len(hull_only) > len(grasps)
    # the surface is part of the object's identity (cached results of the hull alone differ)
    assert obj.digest != dataclasses.replace(obj, surface=None).digest


def test_open_mesh_warns_once_on_the_command_line(tmp_path, capsys):
    box = trimesh.creation.box(SIZE)
    path = _export(tmp_path, trimesh.Trimesh(box.vertices, box.faces[:-1], process=False))
    assert main(["grasps", str(path), "--no-cache"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: {path}: the mesh is open (1 hole")


def test_flat_open_sheet_is_refused_as_having_no_volume(tmp_path):
    disk = trimesh.creation.cylinder(0.03, 0.01, sections=32)
    bottom = disk.face_normals[:, 2] < -0.5  # the bottom cap alone: an open flat disk
    path = _export(tmp_path, trimesh.Trimesh(disk.vertices, disk.faces[bottom], process=False))
    with pytest.raises(InputError) as info:
        load_object(path)
    msg = str(info.value)
    assert "has no volume" in msg and "one plane" in msg and "\n" not in msg


# --- overlapping parts -----------------------------------------------------------------------
def _box_between(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(hi - lo, trimesh.transformations.translation_matrix((lo + hi) / 2))


def test_overlapping_parts_count_their_overlap_once(tmp_path):
    a_lo, a_hi = np.array([0.0, 0.0, 0.0]), np.array([0.04, 0.02, 0.02])
    b_lo, b_hi = np.array([0.02, 0.01, 0.0]), np.array([0.06, 0.04, 0.03])
    both = trimesh.util.concatenate([_box_between(a_lo, a_hi), _box_between(b_lo, b_hi)])
    path = _export(tmp_path, both)
    obj, record = _load_warned(path)
    assert record == []
    # inclusion-exclusion over the two boxes and their intersection box
    i_lo, i_hi = np.maximum(a_lo, b_lo), np.minimum(a_hi, b_hi)
    vols = [np.prod(a_hi - a_lo), np.prod(b_hi - b_lo), np.prod(i_hi - i_lo)]
    centres = [(a_lo + a_hi) / 2, (b_lo + b_hi) / 2, (i_lo + i_hi) / 2]
    union = vols[0] + vols[1] - vols[2]
    com = (vols[0] * centres[0] + vols[1] * centres[1] - vols[2] * centres[2]) / union
    assert obj.repair == "union" and obj.mesh.body_count == 1
    assert obj.volume == pytest.approx(union, rel=REL)
    np.testing.assert_allclose(obj.center_of_mass, com, atol=1e-8)


def test_separate_parts_are_left_alone(tmp_path):
    a = _box_between([0, 0, 0], [0.02, 0.02, 0.02])
    b = _box_between([0.03, 0, 0], [0.05, 0.02, 0.02])
    obj, record = _load_warned(_export(tmp_path, trimesh.util.concatenate([a, b])))
    assert record == [] and obj.repair == "" and obj.mesh.body_count == 2
    assert obj.volume == pytest.approx(2 * 0.02**3, rel=REL)


# --- scale -----------------------------------------------------------------------------------
def test_mesh_shrunk_by_a_millimetre_scale_says_how_to_undo_it(tmp_path):
    path = _export(tmp_path, trimesh.creation.box([0.06, 0.04, 0.02]))
    with pytest.raises(MeshScaleError) as info:
        load_object(path, scale=0.001)
    err = info.value
    assert err.too_small and err.suggested == pytest.approx(1.0)
    assert_text_close(
        str(err),
        f"{path}: the mesh is 0.06 mm across (less than 5 mm), too small for a gripper; if the "
        "file is in metres (not scaled by 0.001), load it with scale=1",
    )
    assert str(err.with_hint(CLI_SCALE_HINT)).endswith("use --scale 1")
    assert str(err.with_hint(SCENE_SCALE_HINT)).endswith("set scale = 1 in the scene entry")


def test_tiny_unscaled_mesh_names_the_scale_to_give(tmp_path):
    path = _export(tmp_path, trimesh.creation.box([0.003, 0.002, 0.002]))
    with pytest.raises(MeshScaleError) as info:
        load_object(path)
    assert info.value.suggested is None
    assert str(info.value.with_hint(CLI_SCALE_HINT)).endswith(
        "3 mm across (less than 5 mm), too small for a gripper; if the file is not in metres, "
        "use --scale <metres per unit>"
    )


def test_large_mesh_hint_follows_the_scale_given(tmp_path):
    path = _export(tmp_path, trimesh.creation.box([60000.0, 40.0, 20.0]))  # micrometres
    with pytest.raises(MeshScaleError) as info:
        load_object(path, scale=0.001)
    assert not info.value.too_small
    msg = str(info.value.with_hint(CLI_SCALE_HINT))
    assert msg.endswith("if the file is in millimetres, use --scale 1e-06")
    assert_contains_close(msg, "the mesh is 60.0 m across (more than 2 m)")


def test_command_line_small_mesh_error(tmp_path, capsys):
    path = _export(tmp_path, trimesh.creation.box([0.06, 0.04, 0.02]))
    assert main(["grasps", str(path), "--scale", "0.001", "--no-cache"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error (input): ") and err.endswith("use --scale 1")


# --- large meshes: the BVH paths agree with the all-pairs tests ------------------------------
@pytest.fixture(scope="module")
def fine_sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=5, radius=0.03)  # 20480 faces


@pytest.mark.slow
def test_bvh_ray_hits_match_the_all_pairs_test(fine_sphere):
    V, F = np.asarray(fine_sphere.vertices), np.asarray(fine_sphere.faces, dtype=np.int64)
    P, face = sample_surface(V, F, 400, seed=3)
    d = -np.asarray(fine_sphere.face_normals)[face]
    d[::3] = Rotation.random(len(d[::3]), random_state=1).apply([0.0, 0.0, 1.0])  # any way
    assert len(P) * len(F) > mesh_queries.BVH_MIN_PAIRS  # the BVH path is taken
    t_bvh, f_bvh = first_ray_hits(P, d, V[F], t_min=1e-6, mesh=(V, F))
    t_ref, f_ref = first_ray_hits(P, d, V[F], t_min=1e-6)  # all pairs
    assert np.isfinite(t_ref).sum() > 300  # most rays hit (those pointing out miss)
    np.testing.assert_allclose(t_bvh, t_ref, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(f_bvh, f_ref)


def test_points_inside_match_the_sphere(fine_sphere):
    V, F = np.asarray(fine_sphere.vertices), np.asarray(fine_sphere.faces, dtype=np.int64)
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.032, 0.032, (600, 3))
    r = np.linalg.norm(pts, axis=1)
    pts = pts[(r < 0.0299 * np.cos(np.radians(2.0))) | (r > 0.0301)]  # clear of the facets
    # on symmetry axes too: the rays from these pass through the pole vertex
    pts = np.vstack([pts, [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0299], [0.0, 0.0, -0.0299]]])
    inside = points_inside(pts, V, F)
    np.testing.assert_array_equal(inside, np.linalg.norm(pts, axis=1) < 0.03)


def _concave_mesh() -> trimesh.Trimesh:
    """A U of three boxes (concave, closed), rotated off the axes."""
    parts = [
        trimesh.creation.box(
            [0.06, 0.02, 0.01], transform=trimesh.transformations.translation_matrix([0, 0, 0])
        ),
        trimesh.creation.box(
            [0.01, 0.02, 0.04],
            transform=trimesh.transformations.translation_matrix([-0.025, 0, 0.025]),
        ),
        trimesh.creation.box(
            [0.01, 0.02, 0.04],
            transform=trimesh.transformations.translation_matrix([0.025, 0, 0.025]),
        ),
    ]
    mesh = trimesh.boolean.union(parts, engine="manifold")
    mesh.apply_transform(trimesh.transformations.euler_matrix(0.3, 0.2, 0.1))
    return mesh


def test_z_ray_winding_agrees_with_solid_angles_and_flags_rays_through_vertices():
    mesh = _concave_mesh()
    V, F = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int64)
    tri = V[F]
    rng = np.random.default_rng(7)
    pts = rng.uniform(V.min(axis=0) - 0.005, V.max(axis=0) + 0.005, (3000, 3))
    # rays straight through vertices and through edge midpoints (the degenerate cases)
    below = rng.integers(0, len(V), 100)
    pts[:100, :2] = V[below, :2]
    pts[:100, 2] = V[below, 2] - rng.uniform(0.001, 0.03, 100)
    t, c = rng.integers(0, len(tri), 100), rng.integers(0, 3, 100)
    mid = 0.5 * (tri[t, c] + tri[t, (c + 1) % 3])
    pts[100:200, :2] = mid[:, :2]
    pts[100:200, 2] = mid[:, 2] - 0.01
    winding, unsure = mesh_queries._z_ray_winding(pts, tri)
    exact = mesh_queries._solid_angle_inside(pts, tri)
    assert unsure[:200].sum() >= 180  # nearly every such ray is flagged ...
    assert unsure[200:].sum() <= 3  # ... and almost no other
    assert set(np.unique(winding).tolist()) <= {0, 1}
    np.testing.assert_array_equal(winding[~unsure] == 1, exact[~unsure])
    assert 0.05 < exact.mean() < 0.6  # a fair share on both sides
    # the flagged ones are decided by solid angles: points_inside is exact for all
    np.testing.assert_array_equal(points_inside(pts, V, F), exact)


def test_screening_points_hold_the_mesh_in_every_frame(fine_sphere):
    V, F = np.asarray(fine_sphere.vertices), np.asarray(fine_sphere.faces, dtype=np.int64)
    points, margin = hand_collision.screening_points(V, F, n_poses=1000)
    assert len(points) < len(V) / 4 and 0 < margin < 1e-3
    for R in Rotation.random(50, random_state=2).as_matrix():
        full, few = V @ R.T, points @ R.T
        assert np.all(few.min(axis=0) - margin <= full.min(axis=0))
        assert np.all(few.max(axis=0) + margin >= full.max(axis=0))


def test_finely_tessellated_box_rests_on_its_six_sides():
    box = trimesh.creation.box(SIZE)
    for _ in range(6):  # 12 * 4**6 = 49152 triangles, thousands of coplanar ones per side
        box = box.subdivide()
    obj = ObjectModel("fine_box", box, "test")
    placements = stable_placements(obj)
    assert len(placements) == 6
    # margin: from the centre of the resting side (normal along axis i) to its nearest edge
    half = SIZE / 2
    sides = [min(half[j] for j in range(3) if j != i) for i in range(3) for _ in (0, 1)]
    np.testing.assert_allclose(sorted(p.margin for p in placements), sorted(sides), atol=1e-12)


def _greedy_facets(normals: np.ndarray, areas: np.ndarray, tol: float) -> np.ndarray:
    """The facet grouping as defined: largest unlabelled triangle first, all pairs tested."""
    labels = np.full(len(normals), -1)
    k = 0
    for seed in np.argsort(-areas, kind="stable"):
        if labels[seed] < 0:
            labels[(labels < 0) & (normals @ normals[seed] >= np.cos(tol))] = k
            k += 1
    return labels


@pytest.mark.parametrize("listed", [True, False])
@pytest.mark.parametrize("name", ["uv_sphere", "noisy_sphere", "fine_box", "cylinder"])
def test_facet_grouping_matches_the_definition(name, listed, monkeypatch):
    """The grouping is the definition's whether the close pairs are listed at once or the
    candidates of batches of triangles are queried (too many pairs to list)."""
    import midlevel.facet_grouping as facet_grouping
    from midlevel.facet_grouping import _facet_labels

    if not listed:
        monkeypatch.setattr(facet_grouping, "_LISTED_PAIRS", 0)

    rng = np.random.default_rng(4)
    if name == "uv_sphere":
        mesh = trimesh.creation.uv_sphere(0.03, count=[48, 48])
    elif name == "noisy_sphere":
        mesh = trimesh.creation.icosphere(3, 0.03)
        mesh.vertices *= 1 + 0.003 * rng.standard_normal(len(mesh.vertices))[:, None]
    elif name == "fine_box":
        mesh = trimesh.creation.box(SIZE).subdivide().subdivide()
    else:
        mesh = trimesh.creation.cylinder(0.02, 0.05, sections=90)
    hull = mesh.convex_hull
    normals, areas = np.asarray(hull.face_normals), np.asarray(hull.area_faces)
    for tol in (0.01, 0.05):
        labels, n = _facet_labels(normals, areas, tol)
        expected = _greedy_facets(normals, areas, tol)
        np.testing.assert_array_equal(labels, expected)
        assert n == expected.max() + 1
