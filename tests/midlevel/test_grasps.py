"""Grasp planner: every returned grasp is checked against geometry computed here, not by the
planner (the seated contacts of ``test_grasps_seating``, friction cones, an fcl test of the
whole hand mesh)."""

from __future__ import annotations

import math

import fcl
import numpy as np
import pytest
import trimesh

from lowlevel.errors import InputError
from midlevel.grasps import GraspParams, GraspSet, plan_grasps
from midlevel.gripper import PAD_COMPLIANCE, get_gripper
from midlevel.objects import ObjectModel, load_object
from tamp.tools.outputs import grasps_json
from tests.midlevel.test_grasps_seating import seat_problems


# --------------------------------------------------------------------------------------------
# independent checks
# --------------------------------------------------------------------------------------------
def _point_triangle_distances(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """``(n, m)`` distances from every point to every triangle."""
    tri = mesh.triangles
    n, m = len(points), len(tri)
    closest = trimesh.triangles.closest_point(
        np.repeat(tri[None], n, axis=0).reshape(-1, 3, 3), np.repeat(points, m, axis=0)
    )
    return np.linalg.norm(closest - np.repeat(points, m, axis=0), axis=1).reshape(n, m)


def _fcl_mesh(vertices, faces):
    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int32))
    model.endModel()
    return model


def _inside_by_parity(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Points inside the closed mesh: an odd number of triangles crossed by a ray in a fixed
    oblique direction (Moller-Trumbore on every point x triangle)."""
    d = np.array([0.8, 0.5, 0.33]) / np.linalg.norm([0.8, 0.5, 0.33])
    tri = mesh.triangles
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("mi,mi->m", e1, p)
    tv = points[:, None] - v0[None]
    u = np.einsum("nmi,mi->nm", tv, p) / det
    q = np.cross(tv, e1[None])
    v = np.einsum("nmi,i->nm", q, d) / det
    t = np.einsum("nmi,mi->nm", q, e2) / det
    crossed = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return crossed.sum(axis=1) % 2 == 1


def _strict_pieces(gripper, compliance: float):
    """The hand minus its pad layers, built here with trimesh: ``(mesh in the TCP frame at
    zero width, finger_sign)`` per piece; each finger is cut at ``compliance`` behind its pad
    plane and only the back is kept (fingers are convex)."""
    out = []
    for part in gripper.parts:
        m = trimesh.Trimesh(part.vertices, part.faces, process=False)
        m.apply_transform(part.T_tcp_part_closed)
        s = part.finger_sign
        if s != 0 and compliance > 0:
            # the fingers are convex: the piece is the hull of the vertices behind the cut and
            # of the points where segments between any two vertices cross it
            v = np.asarray(m.vertices)
            h = s * v[:, 1] - compliance
            a, b = np.nonzero((h[:, None] < 0) & (h[None, :] > 0))
            t = h[a] / (h[a] - h[b])
            cut = v[a] + t[:, None] * (v[b] - v[a])
            m = trimesh.Trimesh(np.vstack([v[h >= 0], cut])).convex_hull
        out.append((m, s))
    return out


def _hand_hits(
    obj: ObjectModel, gripper, grasps: GraspSet, extra_width: float, compliance: float
) -> np.ndarray:
    """Whether the hand at ``width + extra_width``, minus the fingers' pad layers
    ``compliance`` (m) deep, touches the object (fcl on meshes) or lies inside it."""
    obj_co = fcl.CollisionObject(_fcl_mesh(obj.mesh.vertices, obj.mesh.faces), fcl.Transform())
    pieces = _strict_pieces(gripper, compliance)
    cos = [fcl.CollisionObject(_fcl_mesh(m.vertices, m.faces)) for m, _ in pieces]
    centres = np.array([m.vertices.mean(axis=0) for m, _ in pieces])
    signs = np.array([s for _, s in pieces], dtype=np.float64)
    widths = np.clip(grasps.widths + extra_width, 0.0, gripper.max_width)
    hits = np.zeros(len(grasps), dtype=bool)
    for i in range(len(grasps)):
        T = grasps.T_object_tcp[i]
        for k, co in enumerate(cos):
            t = T[:3, 3] + T[:3, :3] @ np.array([0.0, signs[k] * widths[i] / 2.0, 0.0])
            co.setTransform(fcl.Transform(T[:3, :3], t))
            if fcl.collide(co, obj_co, fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
                hits[i] = True
                break
        else:
            offs = (signs * widths[i] / 2.0)[:, None] * np.array([0.0, 1.0, 0.0])
            hits[i] = _inside_by_parity(obj.mesh, (centres + offs) @ T[:3, :3].T + T[:3, 3]).any()
    return hits


def reference_patch_normals(mesh: trimesh.Trimesh, points: np.ndarray, radius: float):
    """The patch normals of the planner's documentation, computed here on the mesh subdivided
    to 1 mm: the area-weighted mean normal of the faces whose centroid lies within ``radius``
    of the point, whose normal is within 55 degrees of the contact triangle's normal and whose
    centroid lies within 2 mm of that triangle's plane through the point."""
    from scipy.spatial import cKDTree

    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, 1e-3)
    fine = trimesh.Trimesh(v, f, process=False)
    normals, area = fine.face_normals, fine.area_faces
    near = cKDTree(fine.triangles_center).query_ball_point(points, radius)
    own = mesh.face_normals[np.argmin(_point_triangle_distances(points, mesh), axis=1)]
    out = np.empty_like(own)
    for i, idx in enumerate(near):
        keep = [
            j
            for j in idx
            if normals[j] @ own[i] >= math.cos(math.radians(55))
            and abs((fine.triangles_center[j] - points[i]) @ own[i]) <= 2e-3
        ]
        acc = area[keep] @ normals[keep]
        out[i] = acc / np.linalg.norm(acc)
    return out


def assert_valid_grasps(obj: ObjectModel, gripper, grasps: GraspSet, mu: float) -> None:
    n = len(grasps)
    assert n > 0
    T = grasps.T_object_tcp
    R = T[:, :3, :3]
    # rigid frames
    assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-9)
    assert np.allclose(T[:, 3], [0, 0, 0, 1])
    c = grasps.contacts
    nrm = grasps.normals
    w = grasps.widths
    # width = contact distance, inside the stroke
    assert np.allclose(np.linalg.norm(c[:, 0] - c[:, 1], axis=1), w, atol=1e-9)
    assert np.all(w >= gripper.min_width - 1e-12)
    assert np.all(w <= gripper.max_width + 1e-12)
    # contacts on the TCP y axis, symmetric: c0 at y=+w/2 (the +y finger), c1 at y=-w/2
    local = np.einsum("nji,nkj->nki", R, c - T[:, None, :3, 3])
    expected = np.zeros_like(local)
    expected[:, 0, 1] = w / 2
    expected[:, 1, 1] = -w / 2
    assert np.allclose(local, expected, atol=1e-9)
    # the pads rest on the surface (the independent check of the seated contacts)
    sub = np.unique(np.linspace(0, n - 1, min(n, 80)).astype(int))
    problems = seat_problems(obj.mesh, gripper, grasps.subset(sub), mu)
    assert problems == [], problems[:5]
    # the seat records: resting points on both pads, spread and tilt within the pad and cone
    radius = 0.5 * min(gripper.pad_width, gripper.finger_length)
    assert np.all(grasps.seat_count >= 1)
    assert np.all((grasps.seat_spread >= 0) & (grasps.seat_spread <= radius))
    assert np.all(grasps.seat_tilt <= math.atan(mu) + 1e-9)
    assert np.all((grasps.robustness > 0) & (grasps.robustness <= 1))
    # friction cones: angle(inward normal, line towards the other contact) <= atan(mu)
    line = (c[:, 1] - c[:, 0]) / w[:, None]
    cos0 = np.sum(-nrm[:, 0] * line, axis=1)
    cos1 = np.sum(-nrm[:, 1] * -line, axis=1)
    limit = math.cos(math.atan(mu)) - 1e-9
    assert np.all(cos0 >= limit) and np.all(cos1 >= limit)
    # quality in [0, 1], sorted best first
    assert np.all((grasps.quality >= 0) & (grasps.quality <= 1))
    assert np.all(np.diff(grasps.quality) <= 1e-15)
    # the pad contact model: closed at the grasp width, the hand minus the 1 mm pad layers
    # does not touch the object
    assert not _hand_hits(obj, gripper, grasps, 0.0, PAD_COMPLIANCE).any()


@pytest.fixture(scope="module")
def robotiq():
    return get_gripper("robotiq85")


@pytest.fixture(scope="module")
def panda():
    return get_gripper("panda")


@pytest.mark.parametrize(
    "name",
    ["puzzle_l", pytest.param("interlock_middle", marks=pytest.mark.slow), "capacitor",
     pytest.param("wrench", marks=pytest.mark.slow)],
)  # fmt: skip
def test_every_grasp_is_antipodal_and_collision_free(name, robotiq):
    obj = load_object(name)
    grasps = plan_grasps(obj, robotiq)
    assert grasps.gripper == "robotiq85" and grasps.mu == pytest.approx(0.3)
    assert_valid_grasps(obj, robotiq, grasps, 0.3)


@pytest.mark.parametrize("name", ["puzzle_z", pytest.param("drill", marks=pytest.mark.slow)])
def test_panda_grasps_are_valid(name, panda):
    obj = load_object(name)
    grasps = plan_grasps(obj, panda)
    assert grasps.gripper == "panda"
    assert_valid_grasps(obj, panda, grasps, 0.3)


def test_the_collision_check_of_the_test_can_fail(robotiq):
    """Closing the fingers 4 mm past the contacts (2 mm into each side, deeper than the pad
    layers) must register as collisions, and so must the whole hand without pad layers
    closed a nanometre inside the grasp width (the pads then touch the contacted faces)."""
    obj = load_object("puzzle_t")
    grasps = plan_grasps(obj, robotiq)
    assert _hand_hits(obj, robotiq, grasps, -0.004, PAD_COMPLIANCE).all()
    assert _hand_hits(obj, robotiq, grasps.subset(range(50)), -1e-9, 0.0).all()


@pytest.mark.parametrize("name", ["puzzle_l", "puzzle_t", "puzzle_z"])
def test_puzzle_blocks_get_several_hundred_grasps(name, robotiq, panda):
    obj = load_object(name)
    assert len(plan_grasps(obj, robotiq)) >= 300
    assert len(plan_grasps(obj, panda)) >= 300


def test_collisions_are_rejected(robotiq):
    """An L block: grasps whose hand would sit inside the notch are dropped, and some pairs
    lose every rotation while others keep all of them."""
    obj = load_object("puzzle_l")
    params = GraspParams(dedup_position_tol=0.0)
    grasps = plan_grasps(obj, robotiq, params)
    n_pairs_rot = len(np.unique(np.round(grasps.contacts.reshape(len(grasps), -1), 9), axis=0))
    assert len(grasps) < n_pairs_rot * params.n_rotations


def test_deterministic_for_a_seed(robotiq):
    obj = load_object("puzzle_z")
    a = plan_grasps(obj, robotiq, GraspParams(seed=3))
    b = plan_grasps(load_object("puzzle_z"), robotiq, GraspParams(seed=3))
    assert len(a) == len(b)
    for attr in ("T_object_tcp", "widths", "contacts", "normals", "quality"):
        assert np.array_equal(getattr(a, attr), getattr(b, attr))


def test_other_seed_differs_and_is_valid(robotiq):
    obj = load_object("puzzle_z")
    a = plan_grasps(obj, robotiq, GraspParams(seed=0))
    b = plan_grasps(obj, robotiq, GraspParams(seed=1))
    assert not (len(a) == len(b) and np.array_equal(a.contacts, b.contacts))
    assert_valid_grasps(obj, robotiq, b, 0.3)


def test_no_near_duplicates(robotiq):
    obj = load_object("puzzle_l")
    params = GraspParams()
    g = plan_grasps(obj, robotiq, params)
    p = g.T_object_tcp[:, :3, 3]
    R = g.T_object_tcp[:, :3, :3]
    close = np.linalg.norm(p[:, None] - p[None], axis=-1) < params.dedup_position_tol
    tr = np.einsum("aji,bji->ab", R, R)
    ang = np.arccos(np.clip((tr - 1) / 2, -1, 1))
    dup = close & (ang < params.dedup_angle_tol)
    np.fill_diagonal(dup, False)
    assert not dup.any()
    # without dedup there are more grasps
    assert len(plan_grasps(obj, robotiq, GraspParams(dedup_position_tol=0.0))) > len(g)


def _write(mesh: trimesh.Trimesh, path) -> ObjectModel:
    mesh.export(path)
    return load_object(path)


def test_cube_grasps_only_on_its_three_face_pairs(tmp_path, robotiq):
    side = 0.03
    cube = _write(trimesh.creation.box([side] * 3), tmp_path / "cube.stl")
    g = plan_grasps(cube, robotiq)
    assert_valid_grasps(cube, robotiq, g, 0.3)
    y = g.T_object_tcp[:, :3, 1]
    axis = np.argmax(np.abs(y), axis=1)
    assert np.allclose(np.abs(y[np.arange(len(y)), axis]), 1.0, atol=1e-6)
    assert set(axis.tolist()) == {0, 1, 2}
    assert np.allclose(g.widths, side, atol=1e-6)
    # every contact on one of the two faces of its pair
    for i in range(3):
        sel = axis == i
        assert np.allclose(np.abs(g.contacts[sel][:, :, i]), side / 2, atol=1e-6)


def _wedge() -> trimesh.Trimesh:
    """A prism whose two sides lean 3.8 degrees inwards: 7.6 degrees between their normals."""
    b, t, h, d = 0.040, 0.036, 0.030, 0.030
    section = np.array([[-b / 2, 0], [b / 2, 0], [t / 2, h], [-t / 2, h]])
    v = np.array([[x, y, z] for y in (-d / 2, d / 2) for x, z in section])
    hull = trimesh.Trimesh(v).convex_hull
    return hull


@pytest.mark.slow
def test_smaller_mu_gives_fewer_grasps(tmp_path, robotiq):
    obj = _write(_wedge(), tmp_path / "wedge.stl")
    counts = []
    for mu in (0.05, 0.2, 0.3, 0.4, 0.8):
        g = plan_grasps(obj, robotiq, GraspParams(mu=mu))
        assert_valid_grasps(obj, robotiq, g, mu)
        counts.append(len(g))
        slanted = np.abs(g.normals[:, :, 0]) > 0.03  # contacts on the leaning sides
        # the jaw axis midway between the sides' normals: each pad rests 3.8 deg tilted (its
        # 1 mm compliance seats it over 15 mm from the rim, past the axis 10 mm in)
        lean = math.degrees(math.atan(0.002 / 0.030))
        assert slanted.any() == (math.degrees(math.atan(mu)) >= lean)
    assert counts == sorted(counts)
    assert counts[0] < counts[-1]


def test_quality_prefers_grasps_near_the_centre_of_mass(robotiq):
    """Without the seating and robustness terms (all flat faces, and the pose noise off) the
    quality follows the lever arm of gravity about the grasp axis."""
    obj = load_object("interlock_top")
    g = plan_grasps(obj, robotiq, GraspParams(seat_weight=0.0, robust_samples=0))
    c = g.T_object_tcp[:, :3, 3]
    y = g.T_object_tcp[:, :3, 1]
    rel = obj.center_of_mass - c
    lever = np.linalg.norm(rel - np.sum(rel * y, axis=1, keepdims=True) * y, axis=1)
    assert np.corrcoef(lever, g.quality)[0, 1] < -0.9


def test_object_too_wide_gives_no_grasp(tmp_path, robotiq):
    big = _write(trimesh.creation.box([0.2, 0.2, 0.2]), tmp_path / "big.stl")
    assert len(plan_grasps(big, robotiq)) == 0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"mu": 0.0},
        {"mu": -0.1},
        {"mu": float("nan")},
        {"sample_spacing": 0.0},
        {"n_rotations": 0},
        {"dedup_angle_tol": -1.0},
        {"com_weight": 2.0},
        {"pad_compliance": -1e-3},
        {"patch_radius": -0.01},
        {"patch_radius": float("inf")},
    ],
)
def test_bad_parameters(kwargs):
    with pytest.raises(InputError, match=next(iter(kwargs))):
        GraspParams(**kwargs)


def test_grasp_set_json_round_trip(robotiq):
    g = plan_grasps(load_object("capacitor"), robotiq)
    doc = grasps_json(g)
    assert len(doc) == len(g)
    assert np.allclose(np.array(doc[0]["pose_in_object"]), g.T_object_tcp[0])
    assert np.allclose(np.array(doc[-1]["contacts"]), g.contacts[-1])


def test_points_inside_matches_an_analytic_box():
    import trimesh

    from midlevel.mesh_queries import points_inside

    box = trimesh.creation.box([0.2, 0.1, 0.05])
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.15, 0.15, size=(2000, 3))
    expected = np.all(np.abs(pts) < [0.1, 0.05, 0.025], axis=1)
    np.testing.assert_array_equal(points_inside(pts, box.vertices, box.faces), expected)


def test_hand_wholly_inside_the_object_counts_as_collision():
    import trimesh

    from midlevel.hand_collision import hand_collides

    big = trimesh.creation.box([0.5, 0.5, 0.5])  # swallows the whole hand: no surface crossed
    gripper = get_gripper("robotiq85")
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, 3] = [2.0, 0.0, 0.0]  # far away: free
    hits = hand_collides(T, np.array([0.04, 0.04]), big.vertices, big.faces, gripper)
    assert hits.tolist() == [True, False]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["interlock_middle", "drill"])
def test_palm_keeps_its_clearance_from_the_object(name, panda):
    """The fixed parts of the hand stay HAND_CLEARANCE from the object at every grasp (fcl's
    distance between the palm as given and the object, computed here), so that a grasp reached
    within the arm's IK tolerance does not press the palm on the object."""
    from midlevel.gripper import HAND_CLEARANCE

    obj = load_object(name)
    grasps = plan_grasps(obj, panda)
    mesh = fcl.BVHModel()
    mesh.beginModel(len(obj.vertices), len(obj.faces))
    mesh.addSubModel(obj.vertices, obj.faces)
    mesh.endModel()
    target = fcl.CollisionObject(mesh, fcl.Transform())
    fixed = [(k, p) for k, p in enumerate(panda.parts) if p.finger_sign == 0]
    closest = np.inf
    for T, w in zip(grasps.T_object_tcp, grasps.widths, strict=True):
        poses = panda.part_poses(float(w))
        for k, part in fixed:
            geo = fcl.BVHModel()
            geo.beginModel(len(part.vertices), len(part.faces))
            geo.addSubModel(part.vertices, part.faces)
            geo.endModel()
            P = T @ poses[k]
            probe = fcl.CollisionObject(geo, fcl.Transform(P[:3, :3], P[:3, 3]))
            d = fcl.distance(probe, target, fcl.DistanceRequest(), fcl.DistanceResult())
            closest = min(closest, d)
    assert closest >= HAND_CLEARANCE - 1e-6
    # without the clearance the planner accepts grasps closer than it (the test can fail)
    loose = plan_grasps(obj, panda, GraspParams(hand_clearance=0.0))
    assert len(loose) > len(grasps)
