"""The procedural meshes of the catalogue objects, and the assembly of the interlocking blocks.

Every catalogue object is built from boxes and cylinders with boolean unions and differences
(``manifold3d``), so the same call always gives the same mesh, bit for bit;
:func:`midlevel.objects.load_object` loads them by name (the list and the sizes are
:mod:`midlevel.catalogue` and :mod:`midlevel.objects`). :func:`assembly_layout` and
:func:`assembly_directions` describe the assembled interlocking blocks.
"""

from __future__ import annotations

from collections.abc import Callable

import manifold3d as m3
import numpy as np
import trimesh

from lowlevel.transform import make_transform

__all__ = ["assembly_layout", "assembly_directions", "ASSEMBLY_ORDER"]


#: Order in which the interlocking blocks are assembled (bottom to top).
ASSEMBLY_ORDER = ("interlock_base", "interlock_middle", "interlock_top")


_CUBE = 0.020  # puzzle cube side, metres


def _to_trimesh(solid) -> trimesh.Trimesh:
    mesh = solid.to_mesh64()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(mesh.tri_verts, dtype=np.int64)
    return trimesh.Trimesh(v, f, process=True)


def _box(lo, hi):
    """A solid box spanning the corners ``lo`` and ``hi`` (3,)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    return m3.Manifold.cube(tuple(hi - lo)).translate(tuple(lo))


def _cylinder_x(x0: float, x1: float, radius: float, yz, segments: int):
    """A cylinder along ``+x`` from ``x0`` to ``x1`` centred on ``(y, z) = yz``."""
    cyl = m3.Manifold.cylinder(x1 - x0, radius, circular_segments=segments)
    return cyl.rotate((0.0, 90.0, 0.0)).translate((x0, yz[0], yz[1]))


def _cylinder_z(z0: float, z1: float, r0: float, xy=(0.0, 0.0), segments: int = 32, r1=None):
    cyl = m3.Manifold.cylinder(z1 - z0, r0, -1.0 if r1 is None else r1, circular_segments=segments)
    return cyl.translate((xy[0], xy[1], z0))


def _union(solids):
    return m3.Manifold.batch_boolean(list(solids), m3.OpType.Add)


def _base_centred(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    lo, hi = mesh.bounds
    offset = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    mesh.apply_translation(offset)
    return mesh


def _polycube(cells) -> trimesh.Trimesh:
    """A flat polycube: the union of cubes of side :data:`_CUBE` at cells ``(i, j)``."""
    cubes = [
        _box((i * _CUBE, j * _CUBE, 0.0), ((i + 1) * _CUBE, (j + 1) * _CUBE, _CUBE))
        for i, j in cells
    ]
    return _to_trimesh(_union(cubes))


def _puzzle_l() -> trimesh.Trimesh:
    return _polycube([(0, 0), (1, 0), (2, 0), (0, 1)])


def _puzzle_t() -> trimesh.Trimesh:
    return _polycube([(0, 0), (1, 0), (2, 0), (1, 1)])


def _puzzle_z() -> trimesh.Trimesh:
    return _polycube([(0, 0), (1, 0), (1, 1), (2, 1)])


# interlocking blocks (assembly frame: base bottom centre at the origin, z up)
_BLOCK_X, _BLOCK_Y = 0.060, 0.040
_TONGUE = 0.020  # tongue width, metres


_SLOT = 0.021  # slot width: 1 mm lateral clearance


_SLOT_DEPTH = 0.010


_TONGUE_DEPTH = 0.0095  # 0.5 mm clearance between tongue tip and slot bottom


_BASE_H = 0.020


_MIDDLE_H = 0.020


_TOP_H = 0.015


def _interlock_solids() -> dict[str, object]:
    """The three blocks in the assembly frame, as manifold solids."""
    hx, hy = _BLOCK_X / 2, _BLOCK_Y / 2
    z0, z1 = 0.0, _BASE_H
    z2 = z1 + _MIDDLE_H
    z3 = z2 + _TOP_H
    big = 1.0  # longer than any block, for through cuts
    base = _box((-hx, -hy, z0), (hx, hy, z1)) - _box(
        (-big, -_SLOT / 2, z1 - _SLOT_DEPTH), (big, _SLOT / 2, z1 + 1e-3)
    )
    middle = _union(
        [
            _box((-hx, -hy, z1), (hx, hy, z2)),
            _box((-hx, -_TONGUE / 2, z1 - _TONGUE_DEPTH), (hx, _TONGUE / 2, z1 + 1e-3)),
        ]
    ) - _box((-_SLOT / 2, -big, z2 - _SLOT_DEPTH), (_SLOT / 2, big, z2 + 1e-3))
    top = _union(
        [
            _box((-hx, -hy, z2), (hx, hy, z3)),
            _box((-_TONGUE / 2, -hy, z2 - _TONGUE_DEPTH), (_TONGUE / 2, hy, z2 + 1e-3)),
        ]
    )
    return {"interlock_base": base, "interlock_middle": middle, "interlock_top": top}


def _interlock_offsets() -> dict[str, np.ndarray]:
    """Assembly-frame position of each block's object-frame origin (its bounding-box base)."""
    return {
        "interlock_base": np.array([0.0, 0.0, 0.0]),
        "interlock_middle": np.array([0.0, 0.0, _BASE_H - _TONGUE_DEPTH]),
        "interlock_top": np.array([0.0, 0.0, _BASE_H + _MIDDLE_H - _TONGUE_DEPTH]),
    }


def _interlock(name: str) -> Callable[[], trimesh.Trimesh]:
    def build() -> trimesh.Trimesh:
        mesh = _to_trimesh(_interlock_solids()[name])
        mesh.apply_translation(-_interlock_offsets()[name])
        return mesh

    return build


def assembly_layout() -> dict[str, np.ndarray]:
    """Pose ``T_assembly_block`` ``(4, 4)`` float of each interlocking block when assembled.

    The assembly frame has its origin at the centre of the base block's bottom face, ``+z`` up.
    Assembled blocks touch (the middle block's underside rests on the base's top face, the top
    block's underside on the middle's top face) and do not interpenetrate: every tongue has
    0.5 mm lateral clearance on each side and 0.5 mm under its tip.
    """
    # make_transform takes a (3,) array, its annotation names a Sequence
    offsets = _interlock_offsets().items()
    return {name: make_transform(None, t) for name, t in offsets}


def assembly_directions() -> dict[str, np.ndarray]:
    """Unit insertion direction ``(3,)`` float of each block, in the assembly frame.

    The base goes straight down onto the table (``-z``). The slots are cut through the whole
    block (the base's along ``x``, the middle block's along ``y``) and open at the top, so a
    tongue can enter its slot obliquely: the middle block slides in along ``x`` while going
    down (``(1, 0, -1) / sqrt(2)``), the top block along ``-y`` while going down
    (``(0, -1, -1) / sqrt(2)``). Each block touches the ones below only at the end of its
    motion.
    """
    r = 1.0 / np.sqrt(2.0)
    return {
        "interlock_base": np.array([0.0, 0.0, -1.0]),
        "interlock_middle": np.array([r, 0.0, -r]),
        "interlock_top": np.array([0.0, -r, -r]),
    }


def _capacitor() -> trimesh.Trimesh:
    seal = _cylinder_z(0.0, 0.0015, 0.0070, segments=32)
    body = _cylinder_z(0.0015, 0.0215, 0.0080, segments=32)
    top = _cylinder_z(0.0215, 0.0230, 0.0080, segments=32, r1=0.0065)
    return _to_trimesh(_union([seal, body, top]))


def _wrench() -> trimesh.Trimesh:
    t = 0.006  # thickness
    handle = _box((-0.062, -0.008, 0.0), (0.052, 0.008, t))
    jaw_head = _cylinder_z(0.0, t, 0.017, xy=(0.065, 0.0), segments=32)
    jaw_gap = _box((0.062, -0.0065, -0.001), (0.1, 0.0065, t + 0.001))
    ring = _cylinder_z(0.0, t, 0.013, xy=(-0.065, 0.0), segments=32)
    hex_hole = m3.Manifold.cylinder(t + 0.002, 0.0075, circular_segments=6).translate(
        (-0.065, 0.0, -0.001)
    )
    solid = _union([handle, jaw_head, ring]) - jaw_gap - hex_hole
    return _to_trimesh(solid)


def _drill() -> trimesh.Trimesh:
    battery = _box((-0.050, -0.022, 0.0), (0.010, 0.022, 0.025))
    handle = _box((-0.035, -0.0125, 0.020), (-0.005, 0.0125, 0.105))
    body = _cylinder_x(-0.060, 0.050, 0.022, (0.0, 0.120), segments=32)
    chuck = _cylinder_x(0.045, 0.070, 0.012, (0.0, 0.120), segments=24)
    bit = _cylinder_x(0.065, 0.115, 0.003, (0.0, 0.120), segments=12)
    return _to_trimesh(_union([battery, handle, body, chuck, bit]))


#: name -> builder (the descriptions and sizes are in :data:`midlevel.catalogue.CATALOGUE`)
_CATALOGUE: dict[str, Callable[[], trimesh.Trimesh]] = {
    "puzzle_l": _puzzle_l,
    "puzzle_t": _puzzle_t,
    "puzzle_z": _puzzle_z,
    "interlock_base": _interlock("interlock_base"),
    "interlock_middle": _interlock("interlock_middle"),
    "interlock_top": _interlock("interlock_top"),
    "capacitor": _capacitor,
    "wrench": _wrench,
    "drill": _drill,
}
