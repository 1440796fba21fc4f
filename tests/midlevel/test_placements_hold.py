"""Placements that hold: the tipping angle, the MuJoCo drop test, rough faces merged into one
support, and the regrasp spots using only placements that hold."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from lowlevel.transform import make_transform, rotation_about_axis
from midlevel.droptest import HOLD_TILT, drop_test, mass_properties
from midlevel.objects import ObjectModel, load_object
from midlevel.placements import Placement, PlacementParams, stable_placements
from midlevel.regrasp_selection import select_placements
from midlevel.stability import MIN_TIP_ANGLE

BOX = (0.05, 0.03, 0.07)


def _object(name: str, mesh: trimesh.Trimesh) -> ObjectModel:
    return ObjectModel(name=name, mesh=mesh, source=f"test:{name}")


def _by_hand(obj: ObjectModel, p: Placement) -> tuple[float, float]:
    """Margin (m) and tipping angle (rad) of placement ``p`` of a clean polyhedron, by hand:
    the vertices on the table (within 1 um), their 2-D hull (scipy), the centre of mass's
    distance to its nearest edge over its height."""
    T = p.T_world_object
    V = obj.vertices @ T[:3, :3].T + T[:3, 3]
    low = V[V[:, 2] <= 1e-6, :2]
    com = T[:3, :3] @ obj.center_of_mass + T[:3, 3]
    eq = ConvexHull(low).equations
    margin = float(-np.max(eq[:, :2] @ com[:2] + eq[:, 2]))
    return margin, float(np.arctan2(margin, com[2]))


def test_the_drop_test_tips_a_pose_past_its_tipping_angle_and_only_then():
    """A 20 x 20 x 100 mm box stood on its end and turned about a bottom edge by a fraction
    of its tipping angle atan(10 / 50) = 11.3 degrees: below it the box falls back onto its
    end (it ends turned by less than that angle from where it was let go), beyond it the box
    falls over (turned by far more); upright it stays put."""
    box = trimesh.creation.box([0.02, 0.02, 0.1])
    tip = np.arctan2(0.01, 0.05)
    fractions = np.array([0.0, 0.3, 0.6, 1.3, 1.8])
    poses = []
    for a in fractions * tip:
        R = rotation_about_axis((0.0, 1.0, 0.0), float(a))[:3, :3]
        V = box.vertices @ R.T
        poses.append(make_transform(R, [0.0, 0.0, -V[:, 2].min()]))
    result = drop_test(box.vertices, mass_properties(box), np.array(poses))
    tilt = np.degrees(result.tilt)
    assert result.holds[0] and tilt[0] < 0.5 and result.shift[0] < 5e-4
    assert np.all(tilt[1:3] < np.degrees(tip))  # back about upright (rocking, not fallen)
    assert np.all(tilt[3:] > 45.0)  # fallen over
    assert np.array_equal(result.holds, tilt < np.degrees(HOLD_TILT))


@pytest.mark.parametrize("name", ["puzzle_l", "interlock_middle", "wrench"])
def test_catalogue_placements_state_their_tipping_angle_and_whether_they_hold(name):
    """Each placement's tipping angle is the one computed by hand from its pose (the blocks'
    faces are flat; the wrench's sides end in tessellated rings, whose facets within 4
    degrees count as the side's, deeper than the table, so its angle is at most that); it
    holds exactly when that angle is at least 5 degrees and the drop test left it within
    5 mm / 5 degrees; the wrench on its 6 mm edge (2.3 degrees) is listed but does not
    hold."""
    obj = load_object(name)
    placements = stable_placements(obj)
    for p in placements:
        margin, angle = _by_hand(obj, p)
        assert p.margin == pytest.approx(margin, abs=1e-6)
        if name == "wrench":
            assert 0.0 < p.tip_angle <= angle + 1e-9
        else:
            assert p.tip_angle == pytest.approx(angle, abs=1e-6)
        angle = p.tip_angle
        assert p.com_height == pytest.approx(p.T_world_object[2] @ np.r_[obj.center_of_mass, 1])
        dropped = np.isfinite(p.drop_shift)
        assert dropped == (angle >= MIN_TIP_ANGLE)
        stays = dropped and p.drop_shift < 5e-3 and p.drop_tilt < np.radians(5.0)
        assert p.holds == (angle >= MIN_TIP_ANGLE and stays)
        assert ("dropped" in p.why) == dropped and "tipping angle" in p.why
    if name == "wrench":
        edge = [p for p in placements if not p.holds]
        assert len(edge) == 1 and np.degrees(edge[0].tip_angle) == pytest.approx(2.26, abs=0.05)


def _noisy_box(seed: int, faces: int = 12288, sigma: float = 5e-4) -> ObjectModel:
    """The 50 x 30 x 70 mm box subdivided to ``faces`` faces, every vertex moved by Gaussian
    noise of ``sigma`` m (seeded), as a scanned box."""
    mesh = trimesh.creation.box(BOX)
    while len(mesh.faces) < faces:
        mesh = mesh.subdivide()
    rng = np.random.default_rng(seed)
    return _object(f"noisy_box_{seed}", trimesh.Trimesh(mesh.vertices + rng.normal(0, sigma, mesh.vertices.shape), mesh.faces))  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_rough_box_has_the_clean_box_placements(seed):
    """With 0.5 mm of noise on every vertex (12,288 faces), the hull facets of each face are
    one support: the placements that hold are the clean box's six, one per face normal
    (within 5 degrees), each with at least half the clean margin (half the face's shorter side) on
    its merged support polygon. Without merging (every hull facet a support of its own) fewer
    of them hold."""
    obj = _noisy_box(seed)
    clean = stable_placements(_object("box", trimesh.creation.box(BOX)))
    assert len(clean) == 6 and all(p.holds for p in clean)
    holding = [p for p in stable_placements(obj) if p.holds]
    assert len(holding) == 6
    for c in clean:
        (match,) = [p for p in holding if p.facet_normal @ c.facet_normal >= np.cos(np.radians(5))]
        assert 0.5 * c.margin <= match.margin <= c.margin + 2e-3
        assert match.tip_angle > MIN_TIP_ANGLE
    unmerged = [p for p in stable_placements(obj, PlacementParams(cluster_angle=0.0)) if p.holds]
    assert len(unmerged) < 6


def test_round_surfaces_hold_nowhere_but_on_flat_ends():
    """A sphere rests on any of its facets but holds on none (it rolls: its tipping angle is
    a fraction of a degree); a 256-sided cylinder holds on its two flat ends only."""
    sphere = _object("sphere", trimesh.creation.icosphere(subdivisions=3, radius=0.03))
    placements = stable_placements(sphere)
    assert len(placements) > 20 and not any(p.holds for p in placements)
    assert max(p.tip_angle for p in placements) < MIN_TIP_ANGLE
    cylinder = _object(
        "cylinder", trimesh.creation.cylinder(radius=0.015, height=0.06, sections=256)
    )
    holding = [p for p in stable_placements(cylinder) if p.holds]
    assert len(holding) == 2
    assert all(abs(p.facet_normal[2]) == pytest.approx(1.0) for p in holding)


def test_regrasp_spots_use_only_placements_that_hold():
    """select_placements picks among the placements that hold, most robust first, whatever
    the fragility of those that do not."""
    normals = np.eye(3)
    placements = [
        Placement(make_transform(rotation_about_axis(normals[i % 3], 0.3 * i)[:3, :3]), 0.01,
                  (), drop_probability=0.1 * i, fragility=0.0 if i % 2 else 0.5,
                  holds=bool(i % 3))
        for i in range(9)
    ]  # fmt: skip
    for limit in (None, 2, 4, 20):
        chosen = select_placements(placements, limit).tolist()
        assert all(placements[i].holds for i in chosen)
        assert len(chosen) == min(sum(p.holds for p in placements), limit or 99)
        assert chosen == sorted(chosen)
