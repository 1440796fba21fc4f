"""Parallel-jaw gripper models as plain data.

Frame convention (the TCP frame, shared by every gripper in this project):

* origin: the tool centre point, midway between the two finger pads;
* ``+z`` (:data:`APPROACH_AXIS`): the approach direction, pointing from the palm towards
  the object;
* ``±y`` (:data:`JAW_AXIS`): the closing direction; the finger with ``finger_sign=+1`` sits at
  ``y = +width/2`` and moves along ``+y`` when the jaws open.

A :class:`Gripper` is a list of :class:`GripperPart` meshes whose pose in the TCP frame is a
function of the jaw width. Adding a gripper is a few lines: see :func:`robotiq_2f85`.

Pad contact model (the grasp planner and the plan validator both hold grasps to it):

* the *pad plane* of a finger is the plane ``y = ±width/2`` of the TCP frame at the grasp width
  (where the planner puts the contacts); *depth* is the distance behind it, into the finger;
* the *pad layer* of a finger is the part of the finger within :data:`PAD_COMPLIANCE` (1 mm)
  of depth: the object may reach into it, as far as that depth (a real pad's rubber and the
  fingers' give take up that much);
* everything else of the hand (the rest of each finger, and every fixed part: palm, body)
  must not overlap the object at all; the grasp planner keeps the fixed parts a further
  :data:`HAND_CLEARANCE` (0.5 mm) away, so that a grasp reached within the arm's IK tolerance
  still holds.

:meth:`Gripper.strict_parts` gives the hand minus the pad layers as convex pieces.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from lowlevel.collision import box_geometry, mesh_geometry
from lowlevel.errors import InputError
from lowlevel.transform import make_transform

__all__ = [
    "APPROACH_AXIS",
    "JAW_AXIS",
    "GripperPart",
    "Gripper",
    "box_part",
    "robotiq_2f85",
    "get_gripper",
    "GRIPPERS",
    "PAD_COMPLIANCE",
    "HAND_CLEARANCE",
]

APPROACH_AXIS = np.array([0.0, 0.0, 1.0])
JAW_AXIS = np.array([0.0, 1.0, 0.0])
#: m, how deep the object may reach into a finger through its pad (the pad layer of the
#: module docstring's pad contact model); the plan validator uses the same value.
PAD_COMPLIANCE = 1e-3
#: m, the clearance the grasp planner keeps between the object and the fixed parts of the hand
#: (palm, body) at a grasp: the arm reaches a grasp pose within its IK tolerance (0.1 mm and
#: 1 mrad, up to about 0.2 mm at the palm), and the plan validator allows no overlap there.
HAND_CLEARANCE = 0.5e-3


def _grown(part: GripperPart, clearance: float) -> GripperPart:
    """``part`` grown by ``clearance`` (m) on every side (see :meth:`Gripper.strict_parts`)."""
    if clearance == 0:
        return part
    if part.is_box:
        T = np.asarray(part.T_tcp_part_closed, dtype=np.float64)
        ext = np.asarray(part.extents, dtype=np.float64) + 2.0 * clearance
        V, F = _box_mesh(ext)
        return GripperPart(part.name, V, F, T, part.finger_sign, is_box=True, extents=ext)

    # the part's vertices moved by +-clearance along each axis: their hull holds every point
    # within the clearance of the part (a cube of half-side clearance holds that ball)
    cube = clearance * np.array(
        [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=np.float64
    )
    V = (np.asarray(part.vertices, dtype=np.float64)[:, None] + cube[None]).reshape(-1, 3)
    hull = trimesh.Trimesh(V).convex_hull
    return GripperPart(
        part.name,
        np.asarray(hull.vertices, dtype=np.float64),
        np.asarray(hull.faces, dtype=np.int64),
        part.T_tcp_part_closed,
        part.finger_sign,
    )


def _box_mesh(extents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    hx, hy, hz = np.asarray(extents, dtype=np.float64) / 2.0
    v = np.array(
        [[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
        dtype=np.float64,
    )
    f = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
            [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
        ],
        dtype=np.int64,
    )  # fmt: skip
    return v, f


def _clip_convex(points: np.ndarray, n: np.ndarray, c: float, min_extent: float = 1e-6):
    """Vertices ``(k, 3)`` of the convex hull of ``points`` ``(p, 3)`` cut to ``n . x <= c``
    (``n`` a unit normal, ``c`` metres), or ``None`` when less than ``min_extent`` (m) of it
    is left along ``n``."""
    hull = ConvexHull(points)
    P = points[hull.vertices]
    h = P @ n - c
    if h.min() > -min_extent:
        return None
    if h.max() <= 0.0:
        return P
    # the hull's edges are the sides of its (triangulated) facets
    tri = hull.simplices
    edges = np.unique(
        np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])), axis=0
    )
    a, b = points[edges[:, 0]], points[edges[:, 1]]
    ha, hb = a @ n - c, b @ n - c
    cross = (ha < 0) != (hb < 0)
    t = ha[cross] / (ha[cross] - hb[cross])
    X = a[cross] + t[:, None] * (b[cross] - a[cross])
    return np.vstack([P[h <= 0.0], X])


@dataclass(frozen=True, eq=False)
class GripperPart:
    """A rigid piece of a gripper.

    Attributes:
        name: part name (``"palm"``, ``"finger_left"``...).
        vertices: ``(n, 3)`` float, metres, in the part's own frame.
        faces: ``(m, 3)`` int, outward-oriented triangles.
        T_tcp_part_closed: ``(4, 4)`` float, the part's pose in the TCP frame at zero width.
        finger_sign: ``0`` for parts that do not move, ``+1``/``-1`` for the finger that
            translates by ``±width/2`` along :data:`JAW_AXIS`.
        is_box: ``True`` when the part is an axis-aligned box (``extents`` is then set), which
            lets collision code use analytic tests.
        extents: ``(3,)`` float full side lengths for boxes, else ``None``.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    T_tcp_part_closed: np.ndarray
    finger_sign: int = 0
    is_box: bool = False
    extents: np.ndarray | None = None

    def __post_init__(self) -> None:
        for attr in ("vertices", "faces", "T_tcp_part_closed"):
            arr = np.array(getattr(self, attr))
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)
        if self.finger_sign not in (-1, 0, 1):
            raise InputError(f"finger_sign must be -1, 0 or +1, got {self.finger_sign}")


def box_part(
    name: str,
    extents: np.ndarray | Sequence[float],
    center: np.ndarray | Sequence[float],
    finger_sign: int = 0,
) -> GripperPart:
    """A box part with full side lengths ``extents`` (3,) centred at ``center`` (3,) in the TCP
    frame at zero width."""
    ext = np.asarray(extents, dtype=np.float64)
    v, f = _box_mesh(ext)
    return GripperPart(
        name=name,
        vertices=v,
        faces=f,
        # make_transform takes a (3,) array too, its annotation names a Sequence
        T_tcp_part_closed=make_transform(None, center),
        finger_sign=finger_sign,
        is_box=True,
        extents=ext,
    )


@dataclass(frozen=True, eq=False)
class Gripper:
    """A parallel-jaw gripper: geometry as a function of jaw width.

    Attributes:
        name: catalogue name (``"robotiq85"``, ``"panda"``).
        max_width: the stroke, metres (fully open jaw distance).
        parts: the rigid parts; their poses come from :meth:`part_poses`.
        finger_length: length of the finger pads along the approach axis, metres; a contact
            must lie within ``[-finger_length/2, +finger_length/2]`` of the TCP along ``z``
            to be covered by the pads.
        pad_width: width of the finger pads along ``x``, metres.
        T_mount_tcp: ``(4, 4)`` float, the TCP's pose in the robot flange frame it mounts on.
        min_width: smallest jaw opening, metres.
    """

    name: str
    max_width: float
    parts: tuple[GripperPart, ...]
    finger_length: float
    pad_width: float
    T_mount_tcp: np.ndarray = field(default_factory=lambda: np.eye(4))
    min_width: float = 0.0
    #: compliance -> strict parts (the gripper is immutable, so they are made once)
    _strict: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    #: fcl geometries of the parts, made on first use (not pickled: fcl objects are not)
    _geometries: list = field(default_factory=list, init=False, repr=False, compare=False)
    #: convex-hull vertices of the parts, made on first use
    _hulls: list = field(default_factory=list, init=False, repr=False, compare=False)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_geometries"] = []
        return state

    def part_hull_vertices(self) -> tuple[np.ndarray, ...]:
        """``(m_i, 3)`` float per part (metres, in the part's frame): the vertices of its
        convex hull (all its vertices when qhull refuses them, e.g. a flat part), made once."""
        if not self._hulls:
            for part in self.parts:
                v = np.asarray(part.vertices, dtype=np.float64)
                try:
                    v = v[ConvexHull(v).vertices]
                except (QhullError, ValueError):
                    pass
                v.setflags(write=False)
                self._hulls.append(v)
        return tuple(self._hulls)

    def part_geometries(self) -> tuple:
        """fcl collision geometries of :attr:`parts`, in order (a box primitive for a box part,
        a BVH mesh otherwise), made once."""
        if not self._geometries:
            for p in self.parts:
                if p.is_box:
                    assert p.extents is not None  # a box part has its extents
                    # (3,) array: box_geometry takes any three numbers, its annotation a Sequence
                    self._geometries.append(box_geometry(p.extents))
                else:
                    self._geometries.append(mesh_geometry(p.vertices, p.faces))
        return tuple(self._geometries)

    def check_width(self, width: float) -> None:
        if not (self.min_width - 1e-9 <= width <= self.max_width + 1e-9):
            raise InputError(
                f"jaw width {width:.4f} m outside the {self.name} stroke "
                f"[{self.min_width:.4f}, {self.max_width:.4f}] m"
            )

    def part_poses(self, width: float | np.ndarray) -> np.ndarray:
        """Part poses in the TCP frame.

        Args:
            width: jaw width(s), metres, scalar or ``(n,)``.

        Returns:
            ``(k, 4, 4)`` float for a scalar width, ``(n, k, 4, 4)`` for ``(n,)`` widths,
            with ``k = len(self.parts)``.
        """
        w = np.asarray(width, dtype=np.float64)
        base = np.stack([p.T_tcp_part_closed for p in self.parts])  # (k, 4, 4)
        signs = np.array([p.finger_sign for p in self.parts], dtype=np.float64)  # (k,)
        out = np.broadcast_to(base, (*w.shape, *base.shape)).copy()
        out[..., :, 1, 3] += (w[..., None] / 2.0) * signs
        return out

    def strict_parts(
        self, compliance: float = PAD_COMPLIANCE, clearance: float = 0.0
    ) -> tuple[GripperPart, ...]:
        """The hand minus the fingers' pad layers (``compliance`` m deep; see the module
        docstring): the parts that must not touch the object at the grasp width.

        Fixed parts are grown by ``clearance`` (m) on every side (a box's extents by
        ``2 clearance``, a mesh to the convex hull of its vertices moved by ``±clearance``
        along each axis, which holds every point within ``clearance`` of it); each finger
        (taken as convex: a box or a hull) becomes the convex piece of it behind
        ``depth >= compliance``, named ``<finger>/back``, with the finger's ``finger_sign``
        (a box stays a box). ``compliance == clearance == 0`` gives :attr:`parts`.

        Raises:
            InputError: ``compliance`` or ``clearance`` is negative or not finite, or
                ``compliance`` is at least as deep as a finger (nothing of it would be left).
        """
        if not (np.isfinite(compliance) and compliance >= 0):
            raise InputError(f"pad compliance must be a finite depth >= 0 m, got {compliance}")
        if not (np.isfinite(clearance) and clearance >= 0):
            raise InputError(f"hand clearance must be a finite distance >= 0 m, got {clearance}")
        if compliance == 0 and clearance == 0:
            return self.parts
        key = (float(compliance), float(clearance))
        if key not in self._strict:
            self._strict[key] = self._make_strict_parts(*key)
        return self._strict[key]

    def _make_strict_parts(self, compliance: float, clearance: float) -> tuple[GripperPart, ...]:
        out: list[GripperPart] = []
        for part in self.parts:
            if part.finger_sign == 0:
                out.append(_grown(part, clearance))
                continue
            if compliance == 0:
                out.append(part)
                continue
            s = float(part.finger_sign)
            T = np.asarray(part.T_tcp_part_closed, dtype=np.float64)
            V = np.asarray(part.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
            # keep s * y >= compliance (the pad plane is y = 0 at zero width)
            piece = _clip_convex(V, np.array([0.0, -s, 0.0]), -compliance)
            if piece is None:
                raise InputError(
                    f"{self.name} finger {part.name} is thinner than the pad compliance "
                    f"{1000 * compliance:.1f} mm"
                )
            name = f"{part.name}/back"
            if part.is_box and np.allclose(T[:3, :3], np.eye(3)):
                lo, hi = piece.min(axis=0), piece.max(axis=0)
                out.append(box_part(name, hi - lo, (lo + hi) / 2.0, part.finger_sign))
                continue

            hull = trimesh.Trimesh(piece).convex_hull
            out.append(
                GripperPart(
                    name=name,
                    vertices=np.asarray(hull.vertices, dtype=np.float64),
                    faces=np.asarray(hull.faces, dtype=np.int64),
                    T_tcp_part_closed=np.eye(4),
                    finger_sign=part.finger_sign,
                )
            )
        return tuple(out)

    def mesh(self, width: float) -> trimesh.Trimesh:
        """The whole gripper at ``width`` as one ``trimesh.Trimesh`` in the TCP frame."""
        poses = self.part_poses(width)
        meshes = []
        for part, T in zip(self.parts, poses, strict=True):
            m = trimesh.Trimesh(part.vertices, part.faces, process=False)
            m.apply_transform(T)
            meshes.append(m)
        # meshes in, one Trimesh out (trimesh types the result as any of its geometries)
        return cast(trimesh.Trimesh, trimesh.util.concatenate(meshes))


def robotiq_2f85() -> Gripper:
    """A parametric Robotiq 2F-85: 85 mm stroke, 22 mm wide pads, boxes for palm and fingers.

    Dimensions (metres) follow the vendor drawing closely enough for collision checking:
    fingers 22 x 10 x 45 mm reaching 10 mm past the TCP, a 50 x 150 x 40 mm knuckle block
    behind them and a 75 x 75 x 60 mm body down to the flange.
    """
    finger = np.array([0.022, 0.010, 0.045])
    finger_tip_z = 0.010
    finger_z = finger_tip_z - finger[2] / 2  # centre of the finger along z
    knuckle = np.array([0.050, 0.150, 0.040])
    knuckle_z = finger_tip_z - finger[2] - knuckle[2] / 2
    body = np.array([0.075, 0.075, 0.060])
    body_z = knuckle_z - knuckle[2] / 2 - body[2] / 2
    flange_z = body_z - body[2] / 2
    parts = (
        box_part("body", body, [0, 0, body_z]),
        box_part("knuckle", knuckle, [0, 0, knuckle_z]),
        box_part("finger_left", finger, [0, finger[1] / 2, finger_z], finger_sign=+1),
        box_part("finger_right", finger, [0, -finger[1] / 2, finger_z], finger_sign=-1),
    )
    return Gripper(
        name="robotiq85",
        max_width=0.085,
        parts=parts,
        finger_length=0.020,
        pad_width=finger[0],
        T_mount_tcp=make_transform(None, [0.0, 0.0, -flange_z]),
    )


def _panda_hand() -> Gripper:
    from midlevel.panda_hand import panda_hand  # cycle: the Panda hand is built of Gripper parts

    return panda_hand()


GRIPPERS = {"robotiq85": robotiq_2f85, "panda": _panda_hand}


def get_gripper(name: str) -> Gripper:
    """A gripper from the catalogue by name (``"robotiq85"`` or ``"panda"``)."""
    try:
        factory = GRIPPERS[name]
    except KeyError:
        raise InputError(
            f"unknown gripper {name!r}; known grippers: {', '.join(sorted(GRIPPERS))}"
        ) from None
    return factory()
