"""Stable placements of tessellated curved meshes made here, against physics-free arguments.

Each mesh is built in the test; its expected resting poses follow from its symmetry and the
quasi-static rule (the centre of mass projects inside the support), worked out in closed form
in the test's docstring and compared with :func:`midlevel.placements.stable_placements`.
"""

import numpy as np
import pytest
import trimesh

from lowlevel.transform import transform_points
from midlevel.objects import ObjectModel
from midlevel.placements import PlacementParams, object_radius, stable_placements

R_CYL = 0.02  # m
L_CYL = 0.08  # m
#: every stable facet, none merged with a neighbour (the facet-by-facet arguments below)
#: Every statically stable facet: no resting poses merged, no facets clustered into one support.
EVERY = PlacementParams(distinct_angle=0.0, cluster_angle=0.0)


def _object(name, mesh):
    return ObjectModel(name, mesh, "test")


def _down(p):
    """The facet normal of a placement (object frame, pointing at the table)."""
    return np.asarray(p.facet_normal)


def _tol(obj, params=None):
    params = PlacementParams() if params is None else params
    radius = object_radius(obj.mesh.convex_hull.vertices, obj.center_of_mass)
    return params.support_tol_for(radius)


@pytest.mark.parametrize("sections", [32, 128])
def test_cylinder_on_its_side_rests_on_every_side_face(sections):
    """A right prism over a regular N-gon (radius r, length L, centre of mass on the axis by
    symmetry) rests on its two end caps, with the centre of mass over the cap's centre (margin
    the N-gon's inradius r cos(pi/N)), and on each of its N side faces: the axis projects on
    the face's centre line. The support of a side face is the band of vertices within the
    support tolerance t of its plane: a vertex at angle phi from the face normal lies
    r (cos(pi/N) - cos(phi)) above it, phi = (2k+1) pi/N, so the band has half width
    r sin((2k+1) pi/N) for the largest k that fits, and the margin is the smaller of that and
    L/2. With 32 segments (half width 1.96 mm) and 128 (0.49 mm for one face, the band is
    wider) the old fixed 2 mm margin kept only the caps."""
    N = sections
    obj = _object(f"cyl{N}", trimesh.creation.cylinder(radius=R_CYL, height=L_CYL, sections=N))
    placements = stable_placements(obj, EVERY)
    assert len(placements) == N + 2
    t = _tol(obj)
    k = 0
    while R_CYL * (np.cos(np.pi / N) - np.cos((2 * k + 3) * np.pi / N)) <= t:
        k += 1
    half_width = R_CYL * np.sin((2 * k + 1) * np.pi / N)
    caps = [p for p in placements if abs(_down(p)[2]) > 0.999]
    sides = [p for p in placements if abs(_down(p)[2]) < 1e-9]
    assert len(caps) == 2 and len(sides) == N
    for p in caps:
        assert p.margin == pytest.approx(R_CYL * np.cos(np.pi / N), abs=1e-9)
    # the side normals are the N face directions (2j+1) pi/N around the axis, one each
    angles = np.sort(np.mod([np.arctan2(_down(p)[1], _down(p)[0]) for p in sides], 2 * np.pi))
    offsets = np.mod(angles - np.pi / N, 2 * np.pi / N)
    offsets = np.minimum(offsets, 2 * np.pi / N - offsets)
    assert np.all(offsets < 1e-9)
    assert np.all(np.diff(angles) > np.pi / N)
    for p in sides:
        assert p.margin == pytest.approx(min(half_width, L_CYL / 2), abs=1e-9)
        assert 0 < p.relative_margin <= 1.0
    assert sum(p.drop_probability for p in placements) == pytest.approx(1.0)


def test_cone_rests_on_its_base_and_on_every_side_facet():
    """A cone of N facets (base radius r at z = 0, apex at z = H) has its centre of mass on
    the axis at H/4. On its base it stands with the centre of mass over the N-gon's centre
    (margin r cos(pi/N)). On its side it lies along a generator: the foot of the centre of
    mass on the generator is at (3H/4) cos(a) from the apex, a = atan(r/H), which is shorter
    than the generator sqrt(H^2 + r^2) whatever the cone, so it rests on each of the N side
    facets (planes through the apex and the mid-chord at r cos(pi/N) from the axis, whose
    normals have z component r cos(pi/N) / sqrt(H^2 + r^2 cos^2(pi/N))), with the apex on the
    table. Each side facet is a sliver 2 r sin(pi/N) wide at the base, so its margin is
    below 2 mm and the old 2 mm rule kept only the base."""
    N, r, H = 64, 0.02, 0.06
    obj = _object("cone", trimesh.creation.cone(radius=r, height=H, sections=N))
    np.testing.assert_allclose(obj.center_of_mass, [0, 0, H / 4], atol=1e-6)
    placements = stable_placements(obj, EVERY)
    assert len(placements) == N + 1
    base = [p for p in placements if _down(p)[2] < -0.999]
    assert len(base) == 1
    assert base[0].margin == pytest.approx(r * np.cos(np.pi / N), abs=1e-6)
    c = r * np.cos(np.pi / N)
    nz = c / np.hypot(H, c)
    sides = [p for p in placements if p is not base[0]]
    for p in sides:
        assert _down(p)[2] == pytest.approx(nz, abs=1e-9)
        apex = transform_points(p.T_world_object, np.array([[0.0, 0.0, H]]))[0]
        assert abs(apex[2]) < 1e-9
        assert 0 < p.margin < 2e-3
    assert len({round(float(np.arctan2(_down(p)[1], _down(p)[0])), 6) for p in sides}) == N


def test_sphere_with_a_flat_cut_rests_on_the_cut_and_on_its_pole():
    """A tessellated sphere of radius r cut flat at z = -h keeps its centre of mass on the axis
    at z = d > 0 (the removed cap was below). On the cut disc (radius sqrt(r^2 - h^2),
    tessellated as an M-gon) it stands with the centre of mass over the centre: margin the
    M-gon's inradius. On the curved part, the height of the centre of mass above the table
    when the sphere touches it at direction u is r - d u.z, lowest at u = +z: the only resting
    pose of the curved part is on the pole opposite the cut, upside down. A facet whose normal
    is at angle alpha from +z sees the centre of mass d sin(alpha) from the point nearest the
    sphere's centre, and its support lies in the sphere's cap within the support tolerance t
    of its plane (plane at distance p from the centre: radius sqrt(r^2 - (p - t)^2)), so
    every curved placement has d sin(alpha) below that radius. The crease where the cut
    meets the sphere is an equilibrium too (the centre of mass is seen from the rim within
    its normal cone), a tipping point in the continuum but a finite facet once tessellated:
    placements touching the cut's rim are the only others allowed."""
    r, h, M = 0.03, 0.015, 48
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=r)
    keep = sphere.vertices[sphere.vertices[:, 2] > -h + 1e-4]
    rho = np.sqrt(r**2 - h**2)
    phi = 2 * np.pi * np.arange(M) / M
    ring = np.stack([rho * np.cos(phi), rho * np.sin(phi), np.full(M, -h)], axis=1)
    mesh = trimesh.Trimesh(np.vstack([keep, ring])).convex_hull
    obj = _object("cut_sphere", mesh)
    com = obj.center_of_mass
    assert abs(com[0]) < 1e-6 and abs(com[1]) < 1e-6 and com[2] > 1e-3
    d = com[2]
    placements = stable_placements(obj, EVERY)
    cut = [p for p in placements if _down(p)[2] < -0.9999]
    assert len(cut) == 1
    assert cut[0].margin == pytest.approx(rho * np.cos(np.pi / M), abs=1e-6)
    curved = [p for p in placements if p is not cut[0]]
    assert curved, "no placement on the pole opposite the cut"
    t = _tol(obj)
    best = max(curved, key=lambda p: _down(p)[2])
    # the facets around the pole: the closest to +z is within one facet's angular size
    assert _down(best)[2] > np.cos(0.1)
    for p in curved:
        n = _down(p)
        alpha = np.arccos(np.clip(n[2], -1, 1))
        centre_height = transform_points(p.T_world_object, np.zeros((1, 3)))[0, 2]
        reach = np.sqrt(max(r**2 - (centre_height - t) ** 2, 0.0))
        assert d * np.sin(alpha) < reach + 1e-9
        z_ring = transform_points(p.T_world_object, ring)[:, 2]
        if z_ring.min() > t + 1e-9:  # not on the rim: on the pole's side of the equator
            assert n[2] > 0.0
    assert sum(p.drop_probability for p in placements) == pytest.approx(1.0)


def _prism(points_xz, width):
    """A convex prism: the convex polygon ``points_xz`` (x, z) extruded over y in +-width/2."""
    p = np.asarray(points_xz, dtype=np.float64)
    v = np.vstack(
        [np.c_[p[:, 0], np.full(len(p), -width / 2), p[:, 1]]]
        + [np.c_[p[:, 0], np.full(len(p), width / 2), p[:, 1]]]
    )
    return trimesh.Trimesh(v).convex_hull


def test_wedge_rests_on_its_heel_face_and_its_tip_edge():
    """A wedge (30 mm wide along y) made of a 30 mm heel plate (x in [0, 30] mm, 1 mm thick)
    and a body rising to 40 mm at its tip, whose underside is notched and whose tip edge (x =
    34 mm) is 0.1 mm above the heel's plane. Its centre of mass is at x_c ~ 29 mm, about
    1 mm short of the heel's edge. Standing on the heel, the tip edge is within the support
    tolerance of the table, so the support is the heel face and that edge: margin
    min(x_c, 34 mm - x_c, 15 mm). The hull facet from the heel's edge to the tip (tilted by
    atan(0.1/4) = 0.025 rad, more than the coplanarity tolerance, so a facet of its own) is
    not a resting pose: the centre of mass projects outside it, on the heel's side."""
    mm = 1e-3
    heel = _prism(np.array([(0, 0), (30, 0), (30, 1), (0, 1)]) * mm, 30 * mm)
    body = _prism(np.array([(30, 0.8), (32, 0.8), (34, 0.1), (34, 40), (30, 35)]) * mm, 30 * mm)
    mesh = trimesh.util.concatenate([heel, body])
    obj = _object("wedge", mesh)
    x_c = obj.center_of_mass[0]
    # independently: the volume-weighted centroids of the two convex parts
    expected_x = (heel.volume * heel.center_mass[0] + body.volume * body.center_mass[0]) / (
        heel.volume + body.volume
    )
    assert x_c == pytest.approx(expected_x, abs=1e-9)
    assert 0.028 < x_c < 0.030
    assert _tol(obj) >= 0.1 * mm
    placements = stable_placements(obj, EVERY)
    bottom = [p for p in placements if _down(p)[2] < -np.cos(0.05)]
    assert len(bottom) == 1
    (p,) = bottom
    np.testing.assert_allclose(_down(p), [0, 0, -1], atol=1e-12)
    assert p.margin == pytest.approx(min(x_c, 34 * mm - x_c, 15 * mm), abs=1e-9)
    # the tilted bridge from the heel's edge to the tip is not in the list
    tilt = np.array([0.1, 0.0, -4.0])
    tilt /= np.linalg.norm(tilt)
    assert all(abs(_down(q) @ tilt) < 0.9999 for q in placements)


@pytest.mark.parametrize("sections", [32, 128])
def test_the_same_shape_at_3_and_12_cm_gets_the_same_placements(sections):
    """The defaults scale with the object: a cylinder (and a polytope) at 3 cm and at 12 cm
    get the same placements, margins in proportion, the same relative margins, fragilities and
    drop probabilities."""
    mesh = trimesh.creation.cylinder(radius=0.5, height=2.0, sections=sections)
    rng = np.random.default_rng(7)
    poly = trimesh.Trimesh(rng.normal(size=(40, 3))).convex_hull
    for base in (mesh, poly):
        extent = float(np.max(base.extents))
        out = []
        for size in (0.03, 0.12):
            m = base.copy()
            m.apply_scale(size / extent)
            out.append(stable_placements(_object("s", m), EVERY))
        small, large = out
        assert len(small) == len(large) > 0
        for a, b in zip(small, large, strict=True):
            np.testing.assert_allclose(a.facet_normal, b.facet_normal, atol=1e-9)
            assert b.margin == pytest.approx(4 * a.margin, rel=1e-9)
            assert b.relative_margin == pytest.approx(a.relative_margin, rel=1e-6)  # LP tolerance
            assert b.fragility == pytest.approx(a.fragility, abs=1e-9)
            assert b.drop_probability == pytest.approx(a.drop_probability, abs=1e-9)
            np.testing.assert_allclose(b.T_world_object[:3, :3], a.T_world_object[:3, :3])


def test_near_identical_resting_poses_of_a_fine_cylinder_are_one():
    """The 128-segment cylinder's side faces are 2.8 degrees apart, each one statically stable
    (above). Placements whose support normals lie within ``distinct_angle`` of a more robust
    one stand for it (with no facets clustered into one support beforehand): the kept side normals are pairwise at least that far
    apart, every side face is within it of a kept one, the caps stay, and the drop
    probabilities of the merged faces are kept (they still sum to 1)."""
    obj = _object("cyl128", trimesh.creation.cylinder(radius=R_CYL, height=L_CYL, sections=128))
    every = stable_placements(obj, EVERY)
    merged = stable_placements(obj, PlacementParams(cluster_angle=0.0))  # no facets clustered
    angle = PlacementParams().distinct_angle
    assert 2 < len(merged) < len(every)
    n_kept = np.array([_down(p) for p in merged])
    cos = n_kept @ n_kept.T
    np.fill_diagonal(cos, -1.0)
    assert cos.max() < np.cos(angle)
    n_all = np.array([_down(p) for p in every])
    assert np.all((n_all @ n_kept.T).max(axis=1) >= np.cos(angle) - 1e-12)
    assert sum(abs(_down(p)[2]) > 0.999 for p in merged) == 2
    assert sum(p.drop_probability for p in merged) == pytest.approx(1.0)
    caps = [p for p in merged if abs(_down(p)[2]) > 0.999]
    caps_every = [p for p in every if abs(_down(p)[2]) > 0.999]
    assert sum(p.drop_probability for p in caps) == pytest.approx(
        sum(p.drop_probability for p in caps_every)
    )
