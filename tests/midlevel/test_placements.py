import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from lowlevel.collision import CollisionScene, box_geometry, mesh_geometry
from lowlevel.errors import InputError, MidLevelError
from lowlevel.transform import (
    invert,
    is_rigid,
    look_rotation,
    make_transform,
    rotation_about_axis,
    transform_points,
)
from midlevel.grasps import GraspSet
from midlevel.gripper import robotiq_2f85
from midlevel.objects import ObjectModel, load_object
from midlevel.placements import (
    TABLE,
    Placement,
    PlacementParams,
    associate_grasps,
    associate_grasps_report,
    object_radius,
    plan_placements,
    stable_placements,
)
from midlevel.resting_poses import placement_at

BOX = (0.05, 0.04, 0.03)


# --- fixtures --------------------------------------------------------------------------------
def box_object(extents=BOX, name="box") -> ObjectModel:
    return ObjectModel(name, trimesh.creation.box(extents), "test")


def box_grasps(extents, gripper, n_angles=8, offsets=(-0.3, 0.0, 0.3), depths=(-0.01, 0.0, 0.01)):
    """Antipodal grasps on an axis-aligned box centred at the origin: the jaws close along each
    box axis narrower than the stroke, the approach turns about that axis, the TCP slides over
    the face and along the approach."""
    ext = np.asarray(extents, dtype=np.float64)
    T, W, C, N = [], [], [], []
    for i in range(3):
        if ext[i] > gripper.max_width:
            continue
        jaw = np.eye(3)[i]
        a_axis, b_axis = (np.eye(3)[k] for k in range(3) if k != i)
        for angle in np.linspace(0.0, 2 * np.pi, n_angles, endpoint=False):
            approach = np.cos(angle) * a_axis + np.sin(angle) * b_axis
            lateral = np.cross(approach, jaw)
            R = look_rotation(approach, jaw)
            for s in offsets:
                for depth in depths:
                    p = lateral * s * (np.abs(lateral) @ ext) + approach * depth
                    T.append(make_transform(R, p))
                    W.append(ext[i])
                    C.append([p + jaw * ext[i] / 2, p - jaw * ext[i] / 2])
                    N.append([jaw, -jaw])
    n = len(W)
    return GraspSet(
        np.array(T), np.array(W), np.array(C), np.array(N), np.ones(n), gripper.name, 0.3
    )


def random_polytope(seed=3, n=40) -> ObjectModel:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 3)) * np.array([0.05, 0.03, 0.02])
    return ObjectModel("polytope", trimesh.convex.convex_hull(pts), "test")


def part_geometry(part):
    return box_geometry(part.extents) if part.is_box else mesh_geometry(part.vertices, part.faces)


def reference_hits(placements, grasps, gripper, scene, width_mode):
    """Per-grasp, per-part fcl tests through CollisionScene.colliding (no broad phase, no
    batching). Returns {name: (P, n) bool}; width_mode is "grasp" or "open"."""
    geoms = [part_geometry(p) for p in gripper.parts]
    out = {name: np.zeros((len(placements), len(grasps)), dtype=bool) for name in scene.names}
    for p, placement in enumerate(placements):
        for g in range(len(grasps)):
            w = grasps.widths[g] if width_mode == "grasp" else gripper.max_width
            T_wt = placement.T_world_object @ grasps.T_object_tcp[g]
            for geom, T_tp in zip(geoms, gripper.part_poses(w), strict=True):
                for name in scene.colliding(geom, T_wt @ T_tp):
                    out[name][p, g] = True
    return out


def reference_below_table(placements, grasps, gripper, width_mode, tol=1e-6):
    """Per grasp: the lowest vertex of the whole hand mesh (trimesh) in the world."""
    out = np.zeros((len(placements), len(grasps)), dtype=bool)
    hands = {}
    for p, placement in enumerate(placements):
        for g in range(len(grasps)):
            w = float(grasps.widths[g] if width_mode == "grasp" else gripper.max_width)
            hand = hands.setdefault(w, gripper.mesh(w))
            T = placement.T_world_object @ grasps.T_object_tcp[g]
            out[p, g] = transform_points(T, hand.vertices)[:, 2].min() < -tol
    return out


def accessible_mask(placements, n):
    mask = np.zeros((len(placements), n), dtype=bool)
    for p, placement in enumerate(placements):
        mask[p, list(placement.grasp_ids)] = True
    return mask


@pytest.fixture(scope="module")
def gripper():
    return robotiq_2f85()


# --- stable placements -----------------------------------------------------------------------
def test_box_has_exactly_six_placements_with_half_width_margins():
    obj = box_object()
    placements = stable_placements(obj)
    assert len(placements) == 6
    normals = np.array([p.facet_normal for p in placements])
    expected = np.vstack([np.eye(3), -np.eye(3)])
    for e in expected:
        assert np.sum(np.all(np.abs(normals - e) < 1e-12, axis=1)) == 1
    ext = np.array(BOX)
    for p in placements:
        axis = int(np.argmax(np.abs(p.facet_normal)))
        in_plane = np.delete(ext, axis)
        assert p.margin == pytest.approx(in_plane.min() / 2, abs=1e-12)
    probs = np.array([p.drop_probability for p in placements])
    assert probs.sum() == pytest.approx(1.0)
    # the largest faces (normal along z, 50 x 40 mm) are the likeliest
    assert np.argmax(np.abs(placements[0].facet_normal)) == 2
    assert np.all(np.diff(probs) <= 1e-12)


def test_cube_faces_are_equally_likely():
    placements = stable_placements(box_object((0.04, 0.04, 0.04)))
    assert len(placements) == 6
    np.testing.assert_allclose([p.drop_probability for p in placements], 1 / 6, atol=1e-12)


def _support_margin(placement, obj, tol=0.0):
    """Independent check: the hull vertices within ``tol`` of z = 0 form the support polygon;
    return the signed distance from the projected centre of mass (0, 0) to its boundary."""
    hull_v = transform_points(placement.T_world_object, obj.mesh.convex_hull.vertices)
    on_table = hull_v[np.abs(hull_v[:, 2]) < tol + 1e-9][:, :2]
    assert len(on_table) >= 3
    eq = ConvexHull(on_table).equations  # n·x + b <= 0 inside, |n| = 1
    return float(-np.max(eq[:, 2]))  # at x = (0, 0)


@pytest.mark.parametrize("name", ["box", "polytope", "puzzle_l", "puzzle_z", "interlock_middle"])
def test_com_projects_inside_the_support_facet(name):
    obj = {"box": box_object, "polytope": random_polytope}.get(name, lambda: load_object(name))()
    params = PlacementParams()
    placements = stable_placements(obj, params)
    assert placements
    radius = object_radius(obj.mesh.convex_hull.vertices, obj.center_of_mass)
    for p in placements:
        margin = _support_margin(p, obj, params.support_tol_for(radius))
        assert margin >= params.min_margin_for(radius) - 1e-12
        assert margin == pytest.approx(p.margin, abs=1e-9)


def test_polytope_stable_set_matches_an_independent_count():
    """All hull facets of a random polytope are triangles: count those holding the COM."""
    obj = random_polytope()
    params = PlacementParams(coplanar_tol=1e-6, support_tol=0.0, min_margin=0.002)
    hull = obj.mesh.convex_hull
    com = obj.center_of_mass
    expected = 0
    for face, n in zip(hull.faces, hull.face_normals, strict=True):
        tri = hull.vertices[face]
        q = com - ((com - tri[0]) @ n) * n  # projection on the facet plane
        dists = []
        for k in range(3):
            a, b = tri[k], tri[(k + 1) % 3]
            inward = np.cross(n, b - a)
            inward /= np.linalg.norm(inward)
            dists.append((q - a) @ inward)
        expected += min(dists) >= params.min_margin
    assert 0 < expected < len(hull.faces)
    assert len(stable_placements(obj, params)) == expected


@pytest.mark.parametrize("name", ["box", "polytope", "puzzle_l", "capacitor", "wrench", "drill"])
def test_placements_rest_on_the_table_with_com_above_the_origin(name):
    obj = {"box": box_object, "polytope": random_polytope}.get(name, lambda: load_object(name))()
    for p in stable_placements(obj):
        T = p.T_world_object
        assert bool(is_rigid(T, atol=1e-12))
        z = transform_points(T, obj.mesh.vertices)[:, 2]
        assert abs(z.min()) < 1e-9
        assert z.min() > -1e-9
        com_w = transform_points(T, obj.center_of_mass[None])[0]
        np.testing.assert_allclose(com_w[:2], 0.0, atol=1e-12)
        assert com_w[2] > 0
        # the support facet normal points down in the world
        np.testing.assert_allclose(T[:3, :3] @ p.facet_normal, [0, 0, -1], atol=1e-12)


def test_placements_are_deterministic_and_yaw_follows_the_object_x_axis():
    obj = load_object("puzzle_t")
    a, b = stable_placements(obj), stable_placements(obj)
    assert len(a) == len(b)
    for pa, pb in zip(a, b, strict=True):
        np.testing.assert_array_equal(pa.T_world_object, pb.T_world_object)
    for p in a:
        R = p.T_world_object[:3, :3]
        axis = np.eye(3)[0] if abs(p.facet_normal[0]) < 0.9 else np.eye(3)[1]
        projected = (R @ axis)[:2]
        assert projected[0] > 0 and abs(projected[1]) < 1e-12


def test_no_stable_facet_and_bad_params_raise():
    with pytest.raises(MidLevelError, match="no stable placement"):
        stable_placements(box_object(), PlacementParams(min_margin=0.1))
    with pytest.raises(InputError, match="min_margin"):
        PlacementParams(min_margin=-1.0)
    flat = ObjectModel("flat", trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]), "t")
    with pytest.raises(InputError, match="flat"):
        stable_placements(flat)


# --- grasp association -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def box_case(gripper):
    obj = box_object()
    placements = stable_placements(obj)
    grasps = box_grasps(BOX, gripper)
    assert 200 <= len(grasps) <= 400
    return obj, placements, grasps


def obstacle_scene():
    scene = CollisionScene()
    T_block = make_transform(rotation_about_axis((0, 0, 1), 0.4), [0.075, 0.01, 0.02])
    scene.add_box("block1", [0.04, 0.06, 0.04], T_block)
    ball = trimesh.creation.icosphere(2, 0.03)
    scene.add_mesh("ball", ball.vertices, ball.faces, make_transform(None, [-0.03, -0.07, 0.05]))
    scene.add_halfspace("wall", normal=(0.0, 1.0, 0.0), offset=-0.075)  # solid for y <= -0.075
    return scene


@pytest.mark.parametrize("check_open", [False, True])
def test_obstacle_removed_grasps_are_exactly_the_colliding_ones(gripper, box_case, check_open):
    _, placements, grasps = box_case
    scene = obstacle_scene()
    ref = reference_hits(placements, grasps, gripper, scene, "grasp")
    if check_open:
        ref_open = reference_hits(placements, grasps, gripper, scene, "open")
        ref = {k: ref[k] | ref_open[k] for k in ref}
    for name in scene.names:  # each obstacle alone: the removed set is exactly its collisions
        alone = scene.copy(exclude=[n for n in scene.names if n != name])
        out = associate_grasps(
            placements, grasps, gripper, alone, table=False, check_open=check_open
        )
        blocked = ~accessible_mask(out, len(grasps))
        assert 0 < blocked.sum() < blocked.size, name
        np.testing.assert_array_equal(blocked, ref[name], err_msg=name)
    out, reports = associate_grasps_report(
        placements, grasps, gripper, scene, table=False, check_open=check_open
    )
    union = np.any(np.stack(list(ref.values())), axis=0)
    np.testing.assert_array_equal(~accessible_mask(out, len(grasps)), union)
    for p, report in enumerate(reports):
        for name in scene.names:
            assert report.removed_by.get(name, 0) == int(ref[name][p].sum())
        assert report.n_accessible == len(out[p].grasp_ids) == int((~union[p]).sum())


def test_open_width_check_removes_grasps_blocked_only_when_open(gripper, box_case):
    _, placements, grasps = box_case
    scene = obstacle_scene()
    closed = reference_hits(placements, grasps, gripper, scene, "grasp")
    opened = reference_hits(placements, grasps, gripper, scene, "open")
    _, reports = associate_grasps_report(placements, grasps, gripper, scene, table=False)
    for name in scene.names:
        only_open = opened[name] & ~closed[name]
        counted = [r.removed_open_only.get(name, 0) for r in reports]
        np.testing.assert_array_equal(counted, only_open.sum(axis=1))
    assert sum(sum(r.removed_open_only.values()) for r in reports) > 0


def test_whole_hand_mesh_agrees_with_the_box_obstacle_result(gripper, box_case):
    """A second, coarser reference: the gripper's merged mesh as one BVH against the block."""
    _, placements, grasps = box_case
    scene = obstacle_scene().copy(exclude=["ball", "wall"])
    out = associate_grasps(placements, grasps, gripper, scene, table=False, check_open=False)
    blocked = ~accessible_mask(out, len(grasps))
    hands = {}
    for p, placement in enumerate(placements):
        for g in range(len(grasps)):
            w = float(grasps.widths[g])
            if w not in hands:
                hand = gripper.mesh(w)
                hands[w] = mesh_geometry(hand.vertices, hand.faces)
            T = placement.T_world_object @ grasps.T_object_tcp[g]
            hit = scene.in_collision(hands[w], T)
            assert hit == blocked[p, g]


@pytest.mark.slow
@pytest.mark.parametrize("check_open", [False, True])
def test_table_removed_grasps_are_exactly_those_below_z0(gripper, box_case, check_open):
    _, placements, grasps = box_case
    ref = reference_below_table(placements, grasps, gripper, "grasp")
    if check_open:
        ref |= reference_below_table(placements, grasps, gripper, "open")
    out, reports = associate_grasps_report(placements, grasps, gripper, check_open=check_open)
    blocked = ~accessible_mask(out, len(grasps))
    assert 0 < blocked.sum() < blocked.size
    np.testing.assert_array_equal(blocked, ref)
    for p, report in enumerate(reports):
        assert report.removed_by.get(TABLE, 0) == int(ref[p].sum())
        assert report.summary().startswith(f"{report.n_accessible}/{len(grasps)} grasps")
    untested = associate_grasps(placements, grasps, gripper, table=False, check_open=check_open)
    assert all(len(p.grasp_ids) == len(grasps) for p in untested)


@pytest.mark.slow
def test_table_first_attribution(gripper, box_case):
    _, placements, grasps = box_case
    scene = obstacle_scene().copy(exclude=["wall"])
    table = reference_below_table(placements, grasps, gripper, "grasp")
    table |= reference_below_table(placements, grasps, gripper, "open")
    hits = reference_hits(placements, grasps, gripper, scene, "grasp")
    hits_open = reference_hits(placements, grasps, gripper, scene, "open")
    out, reports = associate_grasps_report(placements, grasps, gripper, scene)
    expected_blocked = table.copy()
    for p, report in enumerate(reports):
        assert report.removed_by.get(TABLE, 0) == int(table[p].sum())
        for name in scene.names:
            mine = (hits[name][p] | hits_open[name][p]) & ~table[p]
            assert report.removed_by.get(name, 0) == int(mine.sum())
            expected_blocked[p] |= mine
    np.testing.assert_array_equal(~accessible_mask(out, len(grasps)), expected_blocked)


def test_plan_placements_with_the_grasp_planner(gripper):
    from midlevel.grasps import GraspParams, plan_grasps

    obj = load_object("puzzle_l")
    grasps = plan_grasps(obj, gripper, GraspParams(n_rotations=4))
    placements = plan_placements(obj, grasps, gripper)
    assert len(placements) == len(stable_placements(obj))
    assert any(len(p.grasp_ids) for p in placements)
    for p in placements:
        ids = np.array(p.grasp_ids, dtype=np.int64)
        assert np.all(np.diff(ids) > 0) and (len(ids) == 0 or ids[-1] < len(grasps))
        assert len(ids) < len(grasps)  # something is always under the table
    # a wall next to the object only ever removes grasps
    scene = CollisionScene()
    scene.add_box("block1", [0.05, 0.2, 0.1], make_transform(None, [0.06, 0.0, 0.05]))
    walled = plan_placements(obj, grasps, gripper, scene)
    for a, b in zip(placements, walled, strict=True):
        assert set(b.grasp_ids) <= set(a.grasp_ids)
    assert sum(len(b.grasp_ids) for b in walled) < sum(len(a.grasp_ids) for a in placements)


def test_association_rejects_grasps_of_another_gripper(gripper, box_case):
    _, placements, grasps = box_case
    other = GraspSet(grasps.T_object_tcp, grasps.widths, grasps.contacts, grasps.normals,
                     grasps.quality, "panda", 0.3)  # fmt: skip
    with pytest.raises(InputError, match="panda"):
        associate_grasps(placements, other, gripper)


# --- moving a placement ----------------------------------------------------------------------
def test_placement_at_moves_the_com_and_turns_about_it():
    obj = load_object("puzzle_l")
    p = stable_placements(obj)[0]
    T = placement_at(p, [0.4, -0.1], np.pi / 3)
    com0 = transform_points(p.T_world_object, obj.center_of_mass[None])[0]
    com1 = transform_points(T, obj.center_of_mass[None])[0]
    np.testing.assert_allclose(com1, [0.4, -0.1, com0[2]], atol=1e-12)
    np.testing.assert_allclose(
        T[:3, :3], rotation_about_axis((0, 0, 1), np.pi / 3) @ p.T_world_object[:3, :3], atol=1e-12
    )
    assert abs(transform_points(T, obj.mesh.vertices)[:, 2].min()) < 1e-9
    # moving an already moved placement needs the centre of mass
    moved = Placement(T, p.margin, ())
    T2 = placement_at(moved, [0.0, 0.2], -np.pi / 3, center_of_mass=obj.center_of_mass)
    np.testing.assert_allclose(
        transform_points(T2, obj.center_of_mass[None])[0][:2], [0.0, 0.2], atol=1e-12
    )
    np.testing.assert_allclose(T2[:3, :3], p.T_world_object[:3, :3], atol=1e-12)
    np.testing.assert_allclose(invert(T2) @ T2, np.eye(4), atol=1e-12)
    with pytest.raises(InputError, match="placement_at"):
        placement_at(p, [0.1, 0.2, 0.3], 0.0)


def test_geometry_bounds_used_by_the_broad_phase_are_tight_upper_bounds():
    from lowlevel.collision import geometry_local_aabb, geometry_support

    mesh = trimesh.creation.icosphere(2, 0.05)
    mesh.apply_translation([0.3, -0.2, 0.1])
    geom = mesh_geometry(mesh.vertices, mesh.faces)
    lo, hi = geometry_local_aabb(geom)
    assert np.all(lo <= mesh.bounds[0]) and np.all(hi >= mesh.bounds[1])
    np.testing.assert_allclose([lo, hi], mesh.bounds, atol=1e-8)
    d = np.random.default_rng(0).normal(size=(6, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    h = geometry_support(geom, d)
    exact = (mesh.vertices @ d.T).max(axis=0)
    assert np.all(h >= exact) and np.all(h - exact < 1e-8)
    np.testing.assert_allclose(
        geometry_support(box_geometry([0.2, 0.4, 0.6]), d), np.abs(d) @ [0.1, 0.2, 0.3]
    )
    # a mesh built elsewhere (no vertices kept): measured by fcl queries, an upper bound
    import fcl

    raw = fcl.BVHModel()
    raw.beginModel(len(mesh.vertices), len(mesh.faces))
    raw.addSubModel(np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32))
    raw.endModel()
    h_raw = geometry_support(raw, d)
    assert np.all(h_raw >= exact) and np.all(h_raw - exact < 1e-8)


@pytest.mark.parametrize("distinct_angle", [0.0, 0.05, 0.3])
def test_placements_do_not_depend_on_how_close_pairs_are_found(distinct_angle, monkeypatch):
    """With too many close pairs of normals to list, the facets are grouped by batched
    queries of triangles and merged by comparing each with every kept facet: the placements
    of a finely tessellated bumpy sphere are the same as from the listed pairs."""
    import midlevel.facet_grouping as facet_grouping

    rng = np.random.default_rng(5)
    mesh = trimesh.creation.icosphere(4, 0.03)
    mesh.vertices = mesh.vertices * (1.0 + 0.01 * rng.standard_normal((len(mesh.vertices), 1)))
    obj = ObjectModel("bumpy", mesh, "test")
    params = PlacementParams(distinct_angle=distinct_angle)
    listed = stable_placements(obj, params)
    monkeypatch.setattr(facet_grouping, "_LISTED_PAIRS", 0)
    queried = stable_placements(obj, params)
    assert len(queried) == len(listed) > 10
    for a, b in zip(listed, queried, strict=True):
        np.testing.assert_array_equal(a.facet_normal, b.facet_normal)
        np.testing.assert_allclose(a.T_world_object, b.T_world_object, atol=1e-12)
        assert a.margin == b.margin and a.relative_margin == b.relative_margin
        assert a.drop_probability == pytest.approx(b.drop_probability, abs=1e-15)


@pytest.mark.parametrize("sides", [3, 6, 40, 64, 512])
def test_polygon_inradius_of_regular_polygons(sides, inradius_method):
    """A regular polygon of circumradius 3 cm has the inradius 3 cm * cos(pi / n)."""
    from midlevel.placements import polygon_inradius

    a = np.linspace(0.0, 2 * np.pi, sides, endpoint=False) + 0.3
    poly = 0.03 * np.stack([np.cos(a), np.sin(a)], axis=1) + [0.1, -0.2]
    assert polygon_inradius(poly) == pytest.approx(0.03 * np.cos(np.pi / sides), rel=1e-12)


def _inradius_by_linprog(poly: np.ndarray) -> float:
    """The optimum of the inradius linear programme (centre x, radius r: inward_i . (x - p_i)
    >= r for every edge i), solved by linprog on the polygon scaled to unit size."""
    from scipy.optimize import linprog

    scale = float(np.max(np.abs(poly - poly.mean(axis=0))))
    p = (poly - poly.mean(axis=0)) / scale
    e = np.roll(p, -1, axis=0) - p
    inward = np.stack([-e[:, 1], e[:, 0]], axis=1) / np.linalg.norm(e, axis=1)[:, None]
    A = np.hstack([-inward, np.ones((len(p), 1))])
    b = -np.sum(inward * p, axis=1)
    res = linprog([0.0, 0.0, -1.0], A_ub=A, b_ub=b, bounds=[(None, None)] * 2 + [(0, None)])
    assert res.status == 0
    return float(res.x[2]) * scale


@pytest.fixture(params=["pivots", "shrinking"])
def inradius_method(request, monkeypatch):
    """Inradii by pivoting, the shrinking settling what it leaves (as used), or all by the
    shrinking (pivoting switched off)."""
    import midlevel.polygons as polygons_module

    if request.param == "shrinking":
        monkeypatch.setattr(
            polygons_module,
            "_pivoted_inradii",
            lambda X, Y, C, k: (np.zeros(len(k)), np.zeros(len(k), dtype=bool)),
        )
    return request.param


def test_polygon_inradii_are_the_linear_programme_optimum(inradius_method):
    """On random convex polygons (3 to 80 vertices; round, irregular, a few micrometres wide
    or as thin as 1:1000, a few centimetres off the origin) the batched inradii are the
    optimum linprog finds and equal the one-polygon function; degenerate polygons have 0."""
    from midlevel.placements import polygon_inradii, polygon_inradius

    rng = np.random.default_rng(7)
    polygons = []
    for i in range(240):
        n = int(rng.integers(3, 80))
        if i % 3 == 0:
            pts = rng.normal(size=(n, 2))
        else:
            a = rng.uniform(0.0, 2 * np.pi, n)
            aspect = 10.0 ** rng.uniform(-3, 0) if i % 3 == 1 else rng.uniform(0.5, 1.0)
            pts = np.stack([np.cos(a), aspect * np.sin(a)], axis=1)
        pts = 10.0 ** rng.uniform(-5, -2) * pts + rng.uniform(-0.05, 0.05, 2)
        polygons.append(pts[ConvexHull(pts).vertices])
    radii = polygon_inradii(np.concatenate(polygons), [len(p) for p in polygons])
    expected = [_inradius_by_linprog(p) for p in polygons]
    np.testing.assert_allclose(radii, expected, rtol=1e-9)
    assert list(radii) == [polygon_inradius(p) for p in polygons]
    square = np.array([[0.0, 0.0], [0.02, 0.0], [0.02, 0.02], [0.0, 0.02]])
    with_collinear = np.insert(square, 1, [0.01, 0.0], axis=0)  # and a repeated vertex
    degenerate = [with_collinear, square[:1].repeat(2, axis=0), square[:2], square[[0, 1, 1]]]
    radii = polygon_inradii(np.concatenate(degenerate + [square]), [5, 2, 2, 3, 4])
    np.testing.assert_allclose(radii, [0.01, 0.0, 0.0, 0.0, 0.01], rtol=1e-12)


def test_polygon_inradii_of_triangles_and_with_points_on_the_edges(inradius_method):
    """A triangle's inradius is twice its area over its perimeter, however thin it is; points
    added on a polygon's edges (within rounding of them, so the polygon is not quite convex
    there) change nothing."""
    from midlevel.placements import polygon_inradii

    rng = np.random.default_rng(3)
    triangles = rng.normal(size=(200, 3, 2)) * 10.0 ** rng.uniform(-4, -1, (200, 1, 1))
    # every other triangle thin: its third vertex near the middle of the first two
    triangles[::2, 2] = triangles[::2, 0] + (triangles[::2, 1] - triangles[::2, 0]) * 0.5
    triangles[::2, 2] += (
        rng.normal(size=(100, 2)) * 1e-3 * np.abs(triangles[::2, 1] - triangles[::2, 0])
    )
    e1, e2 = triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    triangles[cross < 0] = triangles[cross < 0][:, ::-1]  # counter-clockwise
    sides = np.linalg.norm(np.roll(triangles, -1, axis=1) - triangles, axis=2).sum(axis=1)
    expected = np.abs(cross) / sides
    np.testing.assert_allclose(
        polygon_inradii(triangles.reshape(-1, 2), [3] * 200), expected, rtol=1e-10
    )

    polygons, with_points = [], []
    for _ in range(100):
        n = int(rng.integers(3, 60))
        pts = rng.normal(size=(n, 2)) * 0.01 + rng.uniform(-0.05, 0.05, 2)
        poly = pts[ConvexHull(pts).vertices]
        dense = []
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            t = np.sort(rng.uniform(0.05, 0.95, size=int(rng.integers(0, 6))))[:, None]
            dense += [a[None], a + t * (b - a)]  # within rounding of the edge
        polygons.append(poly)
        with_points.append(np.concatenate(dense))
    plain = polygon_inradii(np.concatenate(polygons), [len(p) for p in polygons])
    dense = polygon_inradii(np.concatenate(with_points), [len(p) for p in with_points])
    np.testing.assert_allclose(dense, plain, rtol=1e-10)
