"""Object catalogue, packing box, assembly layout and loading of user meshes."""

from __future__ import annotations

import hashlib
import itertools
import warnings

import fcl
import manifold3d
import numpy as np
import pytest
import trimesh

from lowlevel.errors import InputError
from midlevel.catalogue_meshes import ASSEMBLY_ORDER, assembly_directions, assembly_layout
from midlevel.fixtures import packing_box, packing_slots
from midlevel.objects import (
    MeshRepairWarning,
    MeshScaleError,
    ObjectModel,
    catalogue,
    load_object,
)
from tests.text import assert_contains_close

NAMES = list(catalogue())


def _solid(mesh: trimesh.Trimesh, T=None) -> manifold3d.Manifold:
    m = mesh.copy()
    if T is not None:
        m.apply_transform(T)
    return manifold3d.Manifold(
        manifold3d.Mesh(
            vert_properties=np.asarray(m.vertices, dtype=np.float32),
            tri_verts=np.asarray(m.faces, dtype=np.uint32),
        )
    )


def _fcl(mesh: trimesh.Trimesh, T) -> fcl.CollisionObject:
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform(T[:3, :3], T[:3, 3]))


def _touch(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def test_catalogue_lists_the_required_objects():
    required = {
        "puzzle_l", "puzzle_t", "puzzle_z", "interlock_base", "interlock_middle",
        "interlock_top", "capacitor", "wrench", "drill",
    }  # fmt: skip
    assert set(NAMES) == required
    assert all(isinstance(d, str) and d and "\n" not in d for d in catalogue().values())
    assert "packing_box" not in NAMES


@pytest.mark.parametrize("name", NAMES)
def test_catalogue_meshes_are_watertight_solids_in_base_frame(name):
    obj = load_object(name)
    assert isinstance(obj, ObjectModel)
    assert obj.name == name and obj.source == f"catalogue:{name}"
    mesh = obj.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0
    assert np.all(np.isfinite(obj.vertices))
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-12)  # origin at the bottom of the bounding box
    assert np.allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9)
    com = obj.center_of_mass
    assert com.shape == (3,) and np.all((com > lo) & (com < hi))
    assert obj.vertices.shape[1] == 3 and obj.faces.shape[1] == 3
    assert obj.faces.dtype == np.int64 and obj.vertices.dtype == np.float64


@pytest.mark.parametrize("name", ["puzzle_l", "puzzle_t", "puzzle_z"])
def test_puzzle_blocks_are_tetrominoes_of_two_cm_cubes(name):
    obj = load_object(name)
    assert np.all((obj.extents >= 0.02 - 1e-9) & (obj.extents <= 0.06 + 1e-9))
    assert obj.volume == pytest.approx(4 * 0.02**3, rel=1e-9)


def test_puzzle_blocks_have_distinct_shapes():
    digests = {load_object(n).digest for n in ("puzzle_l", "puzzle_t", "puzzle_z")}
    assert len(digests) == 3


def test_catalogue_is_deterministic_and_digest_matches_definition():
    a, b = load_object("wrench"), load_object("wrench")
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(a.mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(a.mesh.faces, dtype=np.int64).tobytes())
    assert a.digest == h.hexdigest() == b.digest
    assert load_object("wrench", scale=2.0).digest != a.digest


def test_vertex_views_are_read_only():
    obj = load_object("capacitor")
    with pytest.raises(ValueError):
        obj.vertices[0, 0] = 1.0


def test_scale_applies_to_catalogue_objects():
    a, b = load_object("drill"), load_object("drill", scale=0.5)
    assert np.allclose(b.extents, 0.5 * a.extents)
    assert b.volume == pytest.approx(a.volume / 8, rel=1e-9)


def test_assembly_blocks_touch_but_do_not_interpenetrate():
    layout = assembly_layout()
    dirs = assembly_directions()
    assert tuple(layout) == ASSEMBLY_ORDER == tuple(dirs)
    meshes = {n: load_object(n).mesh for n in ASSEMBLY_ORDER}
    for name in ASSEMBLY_ORDER:
        assert layout[name].shape == (4, 4)
        assert np.linalg.norm(dirs[name]) == pytest.approx(1.0)
    # exact booleans: pairwise intersection volume is zero
    solids = {n: _solid(meshes[n], layout[n]) for n in ASSEMBLY_ORDER}
    for a, b in itertools.combinations(ASSEMBLY_ORDER, 2):
        assert (solids[a] ^ solids[b]).volume() < 1e-12
    # fcl: every block lifted by 10 um against its insertion direction is free of the blocks
    # below, lowered by 0.2 mm it collides (it rests on them), and its tongue has lateral play
    for i, name in enumerate(ASSEMBLY_ORDER[1:], start=1):
        below = [_fcl(meshes[n], layout[n]) for n in ASSEMBLY_ORDER[:i]]

        def at(offset, name=name):
            T = layout[name].copy()
            T[:3, 3] += offset
            return _fcl(meshes[name], T)

        up = -dirs[name]
        assert not any(_touch(at(1e-5 * up), o) for o in below)
        assert any(_touch(at(-2e-4 * up), o) for o in below)
        for side in ([4e-4, 0, 0], [-4e-4, 0, 0], [0, 4e-4, 0], [0, -4e-4, 0]):
            assert not any(_touch(at(1e-5 * up + np.array(side)), o) for o in below)
        # a 1.5 mm sideways shift across the joint jams the tongue into the slot wall
        across = (
            np.array([0, 1.5e-3, 0]) if name == "interlock_middle" else np.array([1.5e-3, 0, 0])
        )
        assert any(_touch(at(1e-5 * up + across), o) for o in below)


def test_assembled_stack_is_compact():
    layout = assembly_layout()
    union = None
    for n in ASSEMBLY_ORDER:
        s = _solid(load_object(n).mesh, layout[n])
        union = s if union is None else union + s
    lo, hi = np.array(union.bounding_box()).reshape(2, 3)
    assert np.allclose(hi - lo, [0.06, 0.04, 0.055], atol=1e-6)
    # the tongues fill most of the slots: the stack is nearly a solid box
    assert union.volume() > 0.95 * 0.06 * 0.04 * 0.055


def test_packing_box_holds_the_three_puzzle_blocks():
    box = packing_box()
    assert box.mesh.is_watertight and box.volume > 0
    assert box.name == "packing_box"
    slots = packing_slots()
    assert set(slots) == {"puzzle_l", "puzzle_t", "puzzle_z"}
    box_solid = _solid(box.mesh)
    blocks = {n: _solid(load_object(n).mesh, T) for n, T in slots.items()}
    lo_box, hi_box = box.mesh.bounds
    for name, solid in blocks.items():
        assert (solid ^ box_solid).volume() < 1e-12
        lo, hi = np.array(solid.bounding_box()).reshape(2, 3)
        assert np.all(lo > lo_box) and np.all(hi[:2] < hi_box[:2]) and hi[2] <= hi_box[2]
        # resting on the floor
        box_fcl = _fcl(box.mesh, np.eye(4))
        T = slots[name].copy()
        T[2, 3] += 1e-5
        assert not _touch(_fcl(load_object(name).mesh, T), box_fcl)
        T[2, 3] -= 2e-4
        assert _touch(_fcl(load_object(name).mesh, T), box_fcl)
    for a, b in itertools.combinations(blocks, 2):
        assert (blocks[a] ^ blocks[b]).volume() < 1e-12


# --------------------------------------------------------------------------------------------
# loading files
# --------------------------------------------------------------------------------------------
def test_load_file_keeps_its_frame_and_scales(tmp_path):
    box = trimesh.creation.box([20.0, 30.0, 40.0])
    box.apply_translation([100.0, 0, 0])
    path = tmp_path / "part.stl"
    box.export(path)
    obj = load_object(path, scale=0.001)
    assert obj.name == "part" and obj.source == str(path.resolve())
    assert np.allclose(obj.extents, [0.02, 0.03, 0.04], atol=1e-7)
    assert np.allclose(obj.mesh.bounds.mean(axis=0), [0.1, 0, 0], atol=1e-7)
    assert obj.volume == pytest.approx(0.02 * 0.03 * 0.04, rel=1e-5)


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_load_other_formats(tmp_path, suffix):
    path = tmp_path / f"cyl{suffix}"
    trimesh.creation.cylinder(0.01, 0.03, sections=24).export(path)
    obj = load_object(str(path))
    assert obj.mesh.is_watertight and obj.volume > 0


def test_inverted_mesh_is_flipped(tmp_path):
    box = trimesh.creation.box([0.02] * 3)
    box.invert()
    path = tmp_path / "inside_out.stl"
    box.export(path)
    assert load_object(path).volume == pytest.approx(8e-6, rel=1e-5)


def _error(spec, **kw) -> str:
    with pytest.raises(InputError) as info:
        load_object(spec, **kw)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_unknown_name_lists_known_names():
    msg = _error("teapot")
    assert "teapot" in msg and all(n in msg for n in NAMES)


def test_missing_file():
    assert "not found" in _error("/nonexistent/dir/part.stl")


def test_unreadable_file(tmp_path):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"\x00garbage")
    assert "bad.ply" in _error(bad)


def test_unsupported_suffix(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    assert "unsupported" in _error(path)


def test_open_mesh_is_closed_with_one_warning(tmp_path):
    """(An open mesh used to be refused; see tests/midlevel/test_objects_real.py.)"""
    box = trimesh.creation.box([0.02] * 3)
    path = tmp_path / "open.stl"
    trimesh.Trimesh(box.vertices, box.faces[:-1]).export(path)
    with pytest.warns(MeshRepairWarning) as record:
        obj = load_object(path)
    assert len(record) == 1 and obj.mesh.is_watertight and obj.repair == "closed"


def test_zero_volume(tmp_path):
    v = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0]], dtype=float)
    path = tmp_path / "sheet.stl"
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 1]], process=False).export(path)
    assert "has no volume" in _error(path)


def test_flat_open_mesh_has_no_volume_rather_than_holes(tmp_path):
    """A flat sheet (here one open square) is reported as having no volume, not as leaky."""
    v = np.array([[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]], dtype=float)
    path = tmp_path / "square.obj"
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False).export(path)
    msg = _error(path)
    assert "has no volume" in msg and "one plane" in msg and "watertight" not in msg


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_garbage_bytes_are_not_a_valid_mesh_file(tmp_path, suffix):
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(bytes(np.random.default_rng(3).integers(0, 256, 3000, dtype=np.uint8)))
    msg = _error(path)
    assert msg.startswith(f"cannot read mesh file {path}: not a valid {suffix[1:].upper()} file")
    assert "charset_normalizer" not in msg and "module" not in msg


def test_nan_vertices(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 1\nf 1 2 3\nf 1 2 4\nf 2 3 4\nf 1 3 4\n")
    assert "NaN" in _error(path)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), "x"])
def test_bad_scale(scale):
    assert "scale" in _error("puzzle_l", scale=scale)


def test_huge_mesh_is_an_error_with_a_scale_hint(tmp_path):
    path = tmp_path / "mm.stl"
    trimesh.creation.box([300.0, 20.0, 20.0]).export(path)
    with pytest.raises(MeshScaleError) as info:
        load_object(path)
    msg = str(info.value)
    assert_contains_close(msg, "300.0 m across")
    assert msg.endswith("load it with scale=0.001")
    assert "--scale" not in msg
    hinted = info.value.with_hint("use --scale 0.001")
    assert isinstance(hinted, InputError) and str(hinted).endswith("use --scale 0.001")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_object(path, scale=0.001).extents.max() == pytest.approx(0.3)


def test_catalogue_table_gives_the_sizes_of_the_built_objects():
    """``tamp objects`` lists the table without building meshes: its figures must be those of
    the meshes (extents to 0.1 mm, volume to four significant digits)."""
    from midlevel.catalogue import CATALOGUE
    from midlevel.objects import catalogue

    assert list(CATALOGUE) == list(catalogue())
    for name, entry in CATALOGUE.items():
        obj = load_object(name)
        np.testing.assert_allclose(obj.extents, entry.extents, atol=5e-5, err_msg=name)
        assert obj.volume == pytest.approx(entry.volume, rel=5e-4), name


def test_fixture_table_gives_the_packing_box_as_built():
    """The packing box's listed size, inside space and floor against the built mesh: an
    axis-aligned open box whose vertices lie on the planes z = 0, the floor's top and the
    walls' top, and x, y = the inside's and the outside's half widths."""
    from midlevel.catalogue import FIXTURES
    from midlevel.fixtures import packing_box

    entry = FIXTURES["packing_box"]
    box = packing_box().mesh
    np.testing.assert_allclose(box.extents, entry.extents, atol=5e-5)
    assert box.volume == pytest.approx(entry.volume, rel=5e-4)
    V = np.round(np.asarray(box.vertices), 9)
    np.testing.assert_allclose(
        np.unique(V[:, 2]), [0.0, entry.floor, entry.floor + entry.inside[2]], atol=1e-9
    )
    for axis in (0, 1):
        np.testing.assert_allclose(
            np.unique(np.abs(V[:, axis])),
            [entry.inside[axis] / 2, entry.extents[axis] / 2],
            atol=1e-9,
        )
