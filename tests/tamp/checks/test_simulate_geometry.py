"""Collision parts for the physics engine (tamp.checks.simulate.geometry), checked against the
meshes' own volumes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tamp.checks.simulate.geometry import decompose, mass_properties


def _volume(part) -> float:
    if part.kind == "box":
        return float(np.prod(2 * np.asarray(part.half_size)))
    return float(trimesh.convex.convex_hull(np.asarray(part.vertices)).volume)


def test_convex_mesh_is_one_part():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    dec = decompose(mesh.vertices, mesh.faces)
    assert dec.method == "convex" and len(dec.parts) == 1
    assert abs(_volume(dec.parts[0]) - mesh.volume) < 1e-9


def test_orthogonal_mesh_is_exact_boxes():
    big = trimesh.creation.box(bounds=[[0, 0, 0], [0.06, 0.04, 0.02]])
    cut = trimesh.creation.box(bounds=[[0.02, 0.02, -0.01], [0.07, 0.05, 0.03]])
    ell = big.difference(cut)
    dec = decompose(ell.vertices, ell.faces)
    assert dec.method == "boxes" and all(p.kind == "box" for p in dec.parts)
    assert abs(sum(_volume(p) for p in dec.parts) - ell.volume) < 1e-6 * ell.volume


@pytest.mark.slow
def test_convex_decomposition_keeps_box_parts_as_boxes():
    """The catalogue drill (boxes and cylinders, so CoACD splits it): the parts that fill
    their bounding box (the handle, the battery) come back as exact box geoms, which MuJoCo
    collides exactly; the round parts as meshes. Every box lies inside the drill."""
    from midlevel.objects import load_object

    mesh = load_object("drill").mesh
    dec = decompose(mesh.vertices, mesh.faces)
    assert dec.method == "coacd"
    boxes = [p for p in dec.parts if p.kind == "box"]
    assert boxes and any(p.kind == "mesh" for p in dec.parts)
    for p in boxes:  # inside: the box less the drill is empty
        c, h = np.asarray(p.center), np.asarray(p.half_size)
        box = trimesh.creation.box(bounds=[c - h, c + h])
        assert box.difference(mesh).volume < 1e-3 * box.volume
    total = sum(_volume(p) for p in dec.parts)
    assert abs(total - mesh.volume) < 0.05 * mesh.volume


def test_mass_properties_of_a_box():
    mesh = trimesh.creation.box(extents=[0.02, 0.04, 0.06])
    props = mass_properties(mesh.vertices, mesh.faces, 1000.0)
    assert abs(props.mass - 0.02 * 0.04 * 0.06 * 1000.0) < 1e-12
    Ixx = props.mass * (0.04**2 + 0.06**2) / 12
    assert abs(props.inertia[0][0] - Ixx) < 1e-12
