"""The viewer scene of one object: its grasps (gripper glyphs, coloured by quality) and its
stable placements side by side on the table, each labelled with its drop probability, its
margin and its accessible grasp count."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from midlevel.cache import cached_plan_grasps, cached_plan_placements
from midlevel.grasps import GraspParams
from midlevel.gripper import get_gripper
from tamp.tools.commands.common import no_grasp_error
from tamp.tools.view.camera import fit_camera
from tamp.tools.view.geometry import box_mesh, transform_points
from tamp.tools.view.model import (
    OBJECT_COLORS,
    ViewerBody,
    ViewerLabel,
    ViewerLines,
    ViewerMesh,
    ViewerScene,
    point3,
)
from tamp.tools.view.overlays import glyph_segments

if TYPE_CHECKING:
    from midlevel.objects import ObjectModel

__all__ = ["MAX_OBJECT_GLYPHS", "QUALITY_BINS", "scene_from_object"]

#: At most this many grasp glyphs (evenly chosen over the catalogue order).
MAX_OBJECT_GLYPHS = 150
#: Grasp quality classes: (lowest quality, label, colour).
QUALITY_BINS = (
    (0.0, "quality < 0.33", (0.85, 0.25, 0.20)),
    (0.33, "quality 0.33-0.66", (0.90, 0.65, 0.10)),
    (0.66, "quality >= 0.66", (0.10, 0.60, 0.25)),
)


def scene_from_object(
    obj: ObjectModel,
    gripper: str,
    mu: float = 0.3,
    grasps: bool = True,
    placements: bool = True,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> ViewerScene:
    """The grasps and / or placements of the :class:`~midlevel.objects.ObjectModel` ``obj``
    for the catalogue gripper ``gripper`` at friction ``mu``.

    Raises:
        InputError: a bad ``mu`` or gripper name; no grasp at all.
    """
    if not mu > 0:
        raise InputError(f"--mu must be > 0, got {mu}")
    g = get_gripper(gripper)
    G, _ = cached_plan_grasps(obj, g, GraspParams(mu=mu), cache_dir, use_cache)
    if len(G) == 0:
        raise no_grasp_error(obj, g, mu)
    P, _ = cached_plan_placements(obj, G, g, None, None, cache_dir, use_cache)
    V = np.asarray(obj.vertices, dtype=np.float64)
    F = np.asarray(obj.faces, dtype=np.int64)
    meshes = [ViewerMesh(f"object/{obj.name}", V, F)]
    bodies: list[ViewerBody] = []
    lines: list[ViewerLines] = []
    labels: list[ViewerLabel] = []
    step = 1.6 * float(np.max(np.ptp(V, axis=0)))
    poses = (
        [np.array(p.T_world_object) for p in P] if placements else [np.array(P[0].T_world_object)]
    )
    for i, T in enumerate(_side_by_side(poses, step)):
        bodies.append(
            ViewerBody(
                f"object/{obj.name}/p{i}", "object", "world", 0, OBJECT_COLORS[0], 1.0, -1, T
            )
        )
        if placements:
            labels.append(_placement_label(i, P[i], T, step))
        if grasps and i == 0:
            more, label = _grasp_glyphs(G, g, mu, T, step)
            lines += more
            labels.append(label)
    pts = np.concatenate([transform_points(b.T_track_body, V) for b in bodies])
    meshes.append(_table(bodies, pts))
    what = " and ".join(w for w, on in (("grasps", grasps), ("placements", placements)) if on)
    return ViewerScene(
        title=f"{obj.name}: {what} ({g.name})",
        meshes=tuple(meshes),
        bodies=tuple(bodies),
        times=np.zeros(1),
        tracks=np.zeros((0, 1, 4, 4)),
        track_names=(),
        keyposes=(),
        actions=(),
        lines=tuple(lines),
        labels=tuple(labels),
        camera=fit_camera(np.concatenate([pts, pts + [0, 0, step]])),
        table_z=0.0,
        layers_on=("world", "grasps", "placements"),
    )


def _side_by_side(poses: list[np.ndarray], step: float) -> list[np.ndarray]:
    """The object ``poses`` moved apart on the table: rows of four, ``step`` (m) apart."""
    out = []
    for i, T in enumerate(poses):
        T = np.array(T)
        T[0, 3] += step * (i % 4)
        T[1, 3] -= step * (i // 4)
        out.append(T)
    return out


def _placement_label(i: int, p, T: np.ndarray, step: float) -> ViewerLabel:
    """The label above placement ``i`` (``p``, shown at ``T``): drop probability, margin and
    accessible grasp count."""
    return ViewerLabel(
        f"p{i}: drop probability {p.drop_probability:.2f}, margin "
        f"{1000 * p.margin:.1f} mm, {len(p.grasp_ids)} grasps",
        point3(T[:3, 3] + [0.0, 0.0, 0.6 * step]),
        "world",
    )


def _grasp_glyphs(
    G, g, mu: float, T: np.ndarray, step: float
) -> tuple[list[ViewerLines], ViewerLabel]:
    """Glyphs of at most :data:`MAX_OBJECT_GLYPHS` grasps of ``G`` (gripper ``g``) on the
    object at ``T``, one line set per :data:`QUALITY_BINS` class, and their label."""
    lines = []
    ids = np.arange(len(G))
    if len(ids) > MAX_OBJECT_GLYPHS:
        ids = ids[np.linspace(0, len(ids) - 1, MAX_OBJECT_GLYPHS).round().astype(int)]
    q = G.quality[ids]
    for k, (lo, name, c) in enumerate(QUALITY_BINS):
        hi = QUALITY_BINS[k + 1][0] if k + 1 < len(QUALITY_BINS) else np.inf
        sel = ids[(q >= lo) & (q < hi)]
        if len(sel):
            lines.append(
                ViewerLines(
                    f"grasps {name}",
                    "grasps",
                    glyph_segments(T @ G.T_object_tcp[sel], G.widths[sel], g.finger_length),
                    c,
                )
            )
    label = ViewerLabel(
        f"{len(G)} grasps ({len(ids)} drawn), {g.name}, mu {mu:g}",
        point3(T[:3, 3] + [0.0, 0.0, 0.9 * step]),
        "grasps",
    )
    return lines, label


def _table(bodies: list[ViewerBody], pts: np.ndarray) -> ViewerMesh:
    """Add the table body (mesh 1) under ``pts`` (10 cm beyond them); its mesh."""
    lo, hi = pts.min(axis=0) - 0.1, pts.max(axis=0) + 0.1
    Vt, Ft = box_mesh([(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.005])
    Tt = np.eye(4)
    Tt[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.005]
    bodies.append(ViewerBody("table", "table", "world", 1, (0.86, 0.85, 0.80), 1.0, -1, Tt))
    return ViewerMesh("table", Vt, Ft)
