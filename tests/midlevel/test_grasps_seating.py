"""Pads that seat (issue 21): every kept grasp passes an independent check of its seated
contacts, written here with trimesh and numpy only (the mesh subdivided finely, the surface
under each pad's footprint, the rest plane of the points within the pad compliance of the pad
plane), and the seating and robustness behave as documented on surfaces whose answer is known.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from midlevel.grasps import GraspParams, plan_grasps
from midlevel.gripper import PAD_COMPLIANCE, get_gripper
from midlevel.objects import ObjectModel, load_object

BOX = (0.05, 0.03, 0.07)  # m


def noisy_box(sigma: float, seed: int = 0) -> ObjectModel:
    """The 50 x 30 x 70 mm box subdivided to 6,144 faces (edges <= 4 mm), every vertex moved by
    seeded Gaussian noise of ``sigma`` (m) per coordinate: the surface of a scan."""
    box = trimesh.creation.box(BOX)
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, 0.004)
    assert len(f) == 6144
    rng = np.random.default_rng(seed)
    mesh = trimesh.Trimesh(v + rng.normal(0.0, sigma, v.shape), f)
    assert mesh.is_watertight and mesh.volume > 0
    return ObjectModel(f"noisy_box_{sigma}", mesh, "test:noisy_box")


# --------------------------------------------------------------------------------------------
# the independent check
# --------------------------------------------------------------------------------------------
def _fine_surface(mesh: trimesh.Trimesh, spacing: float):
    """Vertices ``(n, 3)`` and unit vertex normals of ``mesh`` subdivided to edges of at most
    ``spacing`` (m): every vertex of the mesh and points no further apart on every face."""
    v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, spacing)
    fine = trimesh.Trimesh(v, f, process=False)
    return np.asarray(fine.vertices), np.asarray(fine.vertex_normals)


def seat_problems(
    mesh: trimesh.Trimesh,
    gripper,
    grasps,
    mu: float,
    spacing: float = 5e-4,
    touch_tol: float = 2.5e-4,
    angle_tol: float = math.radians(3.0),
    spread_tol: float = 0.05,
) -> list[str]:
    """Why each pad of each grasp does not seat (an empty list when all do).

    For each pad: the pad plane is ``y = ±width/2`` of the TCP frame, its footprint the disc of
    radius ``min(pad_width, finger_length) / 2`` about the jaw axis. Over the fine surface
    points under the footprint (from 1 mm inside the pad plane to 5 mm beyond it):

    * the width lies inside the jaw stroke;
    * the pad rests on the surface: the outermost point lies at the pad plane, no more than
      ``touch_tol`` short of it and no more than the pad compliance beyond it;
    * the resting points are those within the compliance of the outermost one;
    * the resting points spread across the footprint (the square root of their smaller
      principal variance is at least ``spread_tol`` of its radius: not an edge or a point;
      the planner asks for a tenth, on its coarser seat points), and the
      closing force at the pad (along the jaw axis) lies in the friction cone about the rest
      plane's normal (the least-squares plane of the resting points), within ``angle_tol``.
    """
    pts, _ = _fine_surface(mesh, spacing)
    tree = cKDTree(pts)
    radius = 0.5 * min(gripper.pad_width, gripper.finger_length)
    limit = math.atan(mu) + angle_tol
    out = []
    for g in range(len(grasps)):
        T = grasps.T_object_tcp[g]
        w = float(grasps.widths[g])
        if not (gripper.min_width - 1e-9 <= w <= gripper.max_width + 1e-9):
            out.append(f"grasp {g}: width {w} outside the stroke")
        for sign in (1.0, -1.0):
            u = sign * T[:3, 1]
            o = T[:3, 3] + 0.5 * w * u
            idx = np.array(tree.query_ball_point(o, math.hypot(radius, 0.005)), dtype=int)
            rel = pts[idx] - o
            h = rel @ u
            lat = rel - h[:, None] * u
            x, z = lat @ T[:3, 0], lat @ T[:3, 2]
            sel = (x * x + z * z <= radius * radius) & (h >= -PAD_COMPLIANCE - 1e-3) & (h <= 5e-3)
            if not sel.any():
                out.append(f"grasp {g} pad {sign:+.0f}: no surface under the pad")
                continue
            h, x, z = h[sel], x[sel], z[sel]
            top = h.max()
            if top < -touch_tol or top > PAD_COMPLIANCE + 1e-9:
                out.append(f"grasp {g} pad {sign:+.0f}: outermost point {1000 * top:.3f} mm")
            rest = h >= top - PAD_COMPLIANCE
            xz = np.stack([x[rest], z[rest]], axis=1)
            centred = xz - xz.mean(axis=0)
            cov = centred.T @ centred / len(xz)
            if len(xz) < 3 or np.linalg.eigvalsh(cov)[0] ** 0.5 < spread_tol * radius:
                out.append(f"grasp {g} pad {sign:+.0f}: rests on an edge or a point")
                continue
            A = np.column_stack([xz, np.ones(len(xz))])
            a, b, _ = np.linalg.lstsq(A, h[rest], rcond=None)[0]
            normal = u - a * T[:3, 0] - b * T[:3, 2]
            normal /= np.linalg.norm(normal)
            tilt = math.acos(min(1.0, float(normal @ u)))
            if tilt > limit:
                out.append(
                    f"grasp {g} pad {sign:+.0f}: closing force {math.degrees(tilt):.1f} deg "
                    f"off the rest plane's normal (cone {math.degrees(math.atan(mu)):.1f} deg)"
                )
    return out


def _every_nth(grasps, count: int):
    return grasps.subset(np.unique(np.linspace(0, len(grasps) - 1, count).astype(int)))


# --------------------------------------------------------------------------------------------
# kept grasps pass it
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "gripper_name"),
    [("puzzle_l", "robotiq85"), pytest.param("interlock_middle", "panda", marks=pytest.mark.slow),
     ("capacitor", "robotiq85"), pytest.param("wrench", "panda", marks=pytest.mark.slow)],
)  # fmt: skip
def test_catalogue_grasps_pass_the_independent_check(name, gripper_name):
    obj = load_object(name)
    gripper = get_gripper(gripper_name)
    grasps = plan_grasps(obj, gripper)
    assert seat_problems(obj.mesh, gripper, _every_nth(grasps, 60), 0.3) == []


@pytest.mark.slow
@pytest.mark.parametrize("gripper_name", ["robotiq85", "panda"])
def test_noisy_box_grasps_pass_the_independent_check(gripper_name):
    obj = noisy_box(5e-4)
    gripper = get_gripper(gripper_name)
    grasps = plan_grasps(obj, gripper)
    assert len(grasps) > 500
    assert seat_problems(obj.mesh, gripper, _every_nth(grasps, 60), 0.3) == []
    # the pads rest on the points that stand out, not on the sampled point: on average the
    # pad plane lies well outside the mean surface of the face
    assert np.all(grasps.seat_count >= 1)
    assert np.median(grasps.seat_tilt) < math.radians(6.0)


@pytest.mark.slow
def test_the_independent_check_can_fail():
    """Grasps of the noisy box with both pads pushed 1.5 mm into the surface (past the
    compliance), or pulled 1 mm off it, or turned 25 degrees about the approach axis, fail."""
    obj = noisy_box(5e-4)
    gripper = get_gripper("robotiq85")
    grasps = _every_nth(plan_grasps(obj, gripper), 10)
    for dw in (-3e-3, 2e-3):
        moved = type(grasps)(
            grasps.T_object_tcp, grasps.widths + dw, grasps.contacts, grasps.normals,
            grasps.quality, grasps.gripper, grasps.mu,
        )  # fmt: skip
        assert len(seat_problems(obj.mesh, gripper, moved, 0.3)) >= len(grasps)
    c, s = math.cos(math.radians(25)), math.sin(math.radians(25))
    turn = np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])
    turned = type(grasps)(
        grasps.T_object_tcp @ turn, grasps.widths, grasps.contacts, grasps.normals,
        grasps.quality, grasps.gripper, grasps.mu,
    )  # fmt: skip
    assert len(seat_problems(obj.mesh, gripper, turned, 0.3)) >= len(grasps)


# --------------------------------------------------------------------------------------------
# the seating on surfaces whose answer is known
# --------------------------------------------------------------------------------------------
def _cloud(points: np.ndarray, normal) -> object:
    from midlevel.seating import SeatCloud

    n = np.tile(np.asarray(normal, dtype=float), (len(points), 1))
    return SeatCloud(points, n, np.full(len(points), 1e-6), 1e-3, cKDTree(points))


def _grid(step: float = 1e-3, half: float = 0.015) -> np.ndarray:
    g = np.arange(-half, half + 1e-12, step)
    x, y = np.meshgrid(g, g)
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)


def test_a_pad_rests_on_a_tilted_plane_with_its_tilt():
    from midlevel.seating import seat_pads

    pts = _grid()
    pts[:, 2] = math.tan(math.radians(7.0)) * pts[:, 0]  # a plane tilted 7 deg about y
    seats = seat_pads(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), _cloud(pts, [0, 0, 1]),
                      0.01, 1e-3)  # fmt: skip
    # it rests on the highest rim (x = +r: 10 mm * tan 7 deg = 1.23 mm up), on the points
    # within the compliance of it, and the rest plane is the tilted plane
    assert seats.height[0] == pytest.approx(0.01 * math.tan(math.radians(7.0)), abs=1.5e-4)
    assert math.degrees(seats.tilt[0]) == pytest.approx(7.0, abs=0.05)
    # the resting points: the strip of the disc within 1 mm of the rim (x >= 1.85 mm)
    under = np.hypot(pts[:, 0], pts[:, 1]) <= 0.01
    assert seats.count[0] == np.count_nonzero(under & (pts[:, 2] >= seats.height[0] - 1e-3))
    assert np.allclose(seats.contact[0], [0, 0, seats.height[0]])


def test_a_pad_rests_on_the_peaks_of_a_rough_plane():
    """Gaussian 0.2 mm roughness with three spikes 2 mm high around the axis: a pad of 1 mm
    compliance rests on the spikes alone (seated, the rest plane their plane: level), a pad
    of 2.5 mm compliance on most of the disc."""
    from midlevel.seating import seat_pads

    rng = np.random.default_rng(4)
    pts = _grid()
    pts[:, 2] = rng.normal(0.0, 2e-4, len(pts))
    spikes = np.array([[0.003, 0.0], [-0.002, 0.003], [-0.001, -0.004]])
    idx = [int(np.argmin(np.linalg.norm(pts[:, :2] - s, axis=1))) for s in spikes]
    pts[idx, 2] = 2e-3
    cloud = _cloud(pts, [0, 0, 1])
    under = np.hypot(pts[:, 0], pts[:, 1]) <= 0.01
    assert pts[under & ~np.isin(np.arange(len(pts)), idx), 2].max() < 1e-3
    origin, up = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])
    seats = seat_pads(origin, up, cloud, 0.01, 1e-3)
    assert seats.height[0] == pytest.approx(2e-3, abs=1e-12)
    assert seats.count[0] == 3
    xy = pts[idx, :2] - pts[idx, :2].mean(axis=0)
    expected = math.sqrt(np.linalg.eigvalsh(xy.T @ xy / 3)[0])
    assert seats.spread[0] == pytest.approx(expected, rel=1e-9)
    assert seats.tilt[0] == pytest.approx(0.0, abs=1e-9)
    soft = seat_pads(origin, up, cloud, 0.01, 2.5e-3)
    assert soft.count[0] == np.count_nonzero(under & (pts[:, 2] >= -5e-4))
    assert soft.spread[0] > 2.0 * seats.spread[0]
    # where they rest: their centroid, on the pad plane; the contact on the jaw axis
    assert np.allclose(seats.centroid[0, :2], pts[idx, :2].mean(axis=0), atol=1e-12)
    assert np.allclose(seats.contact[0], [0.0, 0.0, 2e-3], atol=1e-12)


def test_a_pad_on_a_flat_disc_spreads_half_its_radius():
    from midlevel.seating import seat_pads

    pts = _grid(5e-4)
    seats = seat_pads(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), _cloud(pts, [0, 0, 1]),
                      0.01, 1e-3)  # fmt: skip
    assert seats.spread[0] == pytest.approx(0.005, rel=0.03)
    assert seats.tilt[0] == pytest.approx(0.0, abs=1e-9)


# --------------------------------------------------------------------------------------------
# robustness
# --------------------------------------------------------------------------------------------
def test_robustness_ranks_grasps_at_the_edge_of_their_friction_cone_below_others():
    """A prism whose two sides lean 3.8 degrees inwards, with a 5 degree friction cone: the
    pads on the leaning sides rest 3.8 degrees tilted, and 2 degrees of pose noise often
    tips them out of the cone; the pads on its parallel ends do not tilt. The robust quality
    orders the grasps by it."""
    from tests.midlevel.test_grasps import _wedge

    obj = ObjectModel("wedge", _wedge(), "test:wedge")
    grasps = plan_grasps(obj, get_gripper("robotiq85"), GraspParams(mu=math.tan(math.radians(5))))
    slanted = np.abs(grasps.normals[:, 0, 0]) > 0.03
    parallel = np.abs(grasps.T_object_tcp[:, 1, 1]) > 0.999  # between the ends (y)
    assert slanted.any() and parallel.any()
    assert grasps.robustness[slanted].mean() < grasps.robustness[parallel].mean() - 0.2
    assert np.all(grasps.quality <= grasps.robustness + 1e-12)
    assert np.all(np.diff(grasps.quality) <= 1e-15)


def test_robustness_is_seeded_and_can_be_turned_off():
    obj = load_object("capacitor")
    gripper = get_gripper("robotiq85")
    a = plan_grasps(obj, gripper, GraspParams(seed=2))
    b = plan_grasps(obj, gripper, GraspParams(seed=2))
    assert np.array_equal(a.robustness, b.robustness)
    assert a.robustness.min() < 1.0  # a cylinder's sides turn under the pads
    off = plan_grasps(obj, gripper, GraspParams(seed=2, robust_samples=0))
    assert np.all(off.robustness == 1.0)
    noisier = plan_grasps(
        obj, gripper, GraspParams(seed=2, robust_translation=0.006, robust_rotation=0.15)
    )
    assert noisier.robustness.mean() < a.robustness.mean()
