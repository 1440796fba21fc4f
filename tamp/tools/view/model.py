"""What the viewer draws: meshes, bodies on pose tracks, key poses, line sets, labels and the
camera of a :class:`ViewerScene` (built by :mod:`tamp.tools.view.scene` and
:mod:`tamp.tools.view.objects`, drawn by :mod:`tamp.tools.view.page`), its layers and the
objects' colours, and :class:`SceneBuilder`, which collects shared meshes and bodies."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "OBJECT_COLORS",
    "LAYERS",
    "DEFAULT_LAYERS",
    "ViewerMesh",
    "ViewerBody",
    "ViewerKeyPose",
    "ViewerLines",
    "ViewerLabel",
    "ViewerCamera",
    "ViewerScene",
    "SceneBuilder",
    "point3",
]

#: Colours (r, g, b in 0..1) of the objects, in the plan's object order.
OBJECT_COLORS = (
    (0.95, 0.50, 0.05),  # orange
    (0.10, 0.45, 0.90),  # blue
    (0.10, 0.70, 0.30),  # green
    (0.75, 0.25, 0.80),  # purple
    (0.90, 0.20, 0.25),  # red
    (0.05, 0.70, 0.75),  # teal
)
#: The layers a body or a line set belongs to; the page toggles each but ``world``.
LAYERS = ("visual", "collision", "world", "goals", "grasps", "placements", "path")
#: The layers shown when the page of a plan opens.
DEFAULT_LAYERS = ("visual", "world", "goals", "path")


def point3(v: Iterable[float]) -> tuple[float, float, float]:
    """The three numbers of ``v`` (a point or a direction, e.g. a ``(3,)`` array) as the plain
    float triple the viewer's models hold."""
    x, y, z = (float(c) for c in v)
    return (x, y, z)


@dataclass(frozen=True, eq=False)
class ViewerMesh:
    """A triangle mesh: ``vertices`` ``(n, 3)`` float (m, in the body frame), ``faces``
    ``(m, 3)`` int."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray


@dataclass(frozen=True, eq=False)
class ViewerBody:
    """One drawn body.

    Attributes:
        name: unique name (``robot/panda_link3``, ``object/item_2``, ...).
        kind: ``robot``, ``hand``, ``object``, ``obstacle``, ``table`` or ``ghost``.
        layer: one of :data:`LAYERS`.
        mesh: index into :attr:`ViewerScene.meshes`.
        color: ``(r, g, b)`` in 0..1.
        opacity: 0..1.
        track: index into :attr:`ViewerScene.tracks`, or -1 for a static body.
        T_track_body: ``(4, 4)`` the body in its track's frame (the world for a static body).
        window: ``(first, last)`` sample indices the body is shown in (inclusive).
    """

    name: str
    kind: str
    layer: str
    mesh: int
    color: tuple[float, float, float]
    opacity: float
    track: int
    T_track_body: np.ndarray
    window: tuple[int, int] | None = None


@dataclass(frozen=True)
class ViewerKeyPose:
    """A key pose on the timeline: its exact sample, time (s), the action (0-based), its index
    in the action, kind, regrasp node, grasp index, the caption shown, the object the action
    moves and ``view``, the unit direction (world) the page looks at it and the hand from
    (:func:`~tamp.tools.view.camera.key_view_direction`); in a plan of several arms ``arm``
    names the arm the key pose moves (its hand is framed), else it is empty."""

    sample: int
    time: float
    action: int
    index: int
    kind: str
    node: str
    grasp: int
    label: str
    object: str = ""
    view: tuple[float, float, float] = (0.0, 0.0, 1.0)
    arm: str = ""


@dataclass(frozen=True, eq=False)
class ViewerLines:
    """Line segments ``segments`` ``(k, 2, 3)`` float (m, world) of one layer, shown in the
    sample ``window`` (inclusive; None: always)."""

    name: str
    layer: str
    segments: np.ndarray
    color: tuple[float, float, float]
    window: tuple[int, int] | None = None


@dataclass(frozen=True)
class ViewerLabel:
    """A text label at ``position`` ``(3,)`` (m, world) of one layer."""

    text: str
    position: tuple[float, float, float]
    layer: str
    window: tuple[int, int] | None = None


@dataclass(frozen=True)
class ViewerCamera:
    """A perspective camera looking from ``position`` at ``target`` (m, world; z up) with a
    vertical field of view ``fov_deg`` (degrees). ``bounds`` ``(lo, hi)`` (m, world) is what
    the whole scene spans over time (the robot's reach along the plan included): the page
    keeps the view direction and refits the distance to it and the bodies shown, for the
    canvas it has."""

    position: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float = 40.0
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


@dataclass(frozen=True, eq=False)
class ViewerScene:
    """Everything the page draws.

    Attributes:
        title: the page title.
        meshes: shared meshes.
        bodies: every body.
        times: ``(s,)`` float, seconds, non-decreasing.
        tracks: ``(k, s, 4, 4)`` float world poses of the moving frames.
        track_names: ``k`` names.
        keyposes: the key poses in time order.
        actions: ``(name, first sample, last sample)`` per action.
        lines: line sets (TCP path, grasp glyphs).
        labels: text labels.
        camera: the initial camera.
        table_z: table height (m) or None.
        layers_on: the layers shown when the page opens.
    """

    title: str
    meshes: tuple[ViewerMesh, ...]
    bodies: tuple[ViewerBody, ...]
    times: np.ndarray
    tracks: np.ndarray
    track_names: tuple[str, ...]
    keyposes: tuple[ViewerKeyPose, ...]
    actions: tuple[tuple[str, int, int], ...]
    lines: tuple[ViewerLines, ...] = ()
    labels: tuple[ViewerLabel, ...] = ()
    camera: ViewerCamera = field(
        default_factory=lambda: ViewerCamera((1.6, -1.2, 1.1), (0.4, 0, 0.1))
    )
    table_z: float | None = 0.0
    layers_on: tuple[str, ...] = DEFAULT_LAYERS

    def body_names(self) -> list[str]:
        """Names of every body, in drawing order."""
        return [b.name for b in self.bodies]

    def pose(self, body: str, sample: int) -> np.ndarray:
        """``(4, 4)`` world pose of ``body`` at ``sample``."""
        b = next(x for x in self.bodies if x.name == body)
        if b.track < 0:
            return np.array(b.T_track_body)
        return self.tracks[b.track, sample] @ b.T_track_body


class SceneBuilder:
    """The meshes and bodies of a scene as they are added: a mesh is stored once per key and
    shared by every body that draws it."""

    def __init__(self) -> None:
        self.meshes: list[ViewerMesh] = []
        self.bodies: list[ViewerBody] = []
        self._mesh_ids: dict[tuple, int] = {}

    def mesh(self, key: tuple, name: str, V: np.ndarray, F: np.ndarray) -> int:
        """The index of the mesh stored under ``key`` (added from ``V``, ``F`` the first time)."""
        if key not in self._mesh_ids:
            self._mesh_ids[key] = len(self.meshes)
            self.meshes.append(
                ViewerMesh(name, np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64))
            )
        return self._mesh_ids[key]

    def mesh_id(self, key: tuple) -> int:
        """The index of the mesh already stored under ``key``."""
        return self._mesh_ids[key]

    def body(self, **kw: Any) -> None:
        """Add a :class:`ViewerBody` (``T_track_body`` defaults to the identity)."""
        kw["T_track_body"] = np.asarray(kw.get("T_track_body", np.eye(4)), dtype=np.float64)
        self.bodies.append(ViewerBody(**kw))
