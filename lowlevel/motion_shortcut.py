"""Path shortcutting: shorten a valid joint-space path by straight pieces, deterministically.

Greedy vertex reduction, then seeded random shortcuts between two points on the path (OMPL's
partial shortcutting), then vertex reduction again; every new straight piece is checked by a
:class:`lowlevel.motion_validity.SegmentChecker`. :func:`lowlevel.motion.shortcut_path` is the
public entry point.
"""

from __future__ import annotations

import numpy as np

from lowlevel.motion_validity import SegmentChecker

__all__ = ["shortcut"]


def _reduce_vertices(
    check: SegmentChecker, path: np.ndarray, skip: tuple[int, int] | None
) -> np.ndarray:
    """Greedy vertex reduction: from each kept vertex jump to the farthest later vertex the
    straight piece to which is valid. ``skip``: a vertex pair known to be blocked."""
    k = len(path)
    keep = [0]
    i = 0
    while i < k - 1:
        j = k - 1
        while j > i + 1:
            if (i, j) != skip and check.segment_valid(path[i], path[j], end=False):
                break
            j -= 1
        keep.append(j)
        i = j
    return path[keep]


def _on_path(path: np.ndarray, cum: np.ndarray, s: float, snap: float, after: bool):
    """The point at arc length ``s``: ``(point, is_vertex, index)``. A point within ``snap``
    of a vertex is that vertex (``index`` its index); otherwise ``index`` is the vertex before
    the point (``after=False``) or after it (``after=True``)."""
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(path) - 2))
    if s - cum[i] <= snap:
        return path[i], True, i
    if cum[i + 1] - s <= snap:
        return path[i + 1], True, i + 1
    t = (s - cum[i]) / (cum[i + 1] - cum[i])
    return path[i] + t * (path[i + 1] - path[i]), False, i + 1 if after else i


def _random_shortcuts(
    check: SegmentChecker, path: np.ndarray, attempts: int, rng: np.random.Generator
) -> np.ndarray:
    """Shortcuts between two random points on the path (OMPL's partial shortcutting),
    kept when the straight piece between them is valid and shorter."""
    snap = check.resolution
    for _ in range(attempts):
        if len(path) < 3 or check.stopped():
            break
        cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
        s0, s1 = np.sort(rng.uniform(0.0, cum[-1], 2))
        p0, vertex0, i0 = _on_path(path, cum, s0, snap, after=False)
        p1, vertex1, i1 = _on_path(path, cum, s1, snap, after=True)
        if i1 - i0 < (2 if vertex0 and vertex1 else 1):
            continue  # no vertex strictly between the two points: nothing to cut
        along = float(
            np.linalg.norm(path[i0] - p0) + (cum[i1] - cum[i0]) + np.linalg.norm(p1 - path[i1])
        )
        if float(np.linalg.norm(p1 - p0)) >= along - 1e-9:
            continue
        if not check.segment_valid(p0, p1, start=not vertex0, end=not vertex1):
            continue
        head = path[: i0 + 1] if vertex0 else np.vstack([path[: i0 + 1], p0])
        tail = path[i1:] if vertex1 else np.vstack([p1, path[i1:]])
        path = np.vstack([head, tail])
    return path


def shortcut(
    check: SegmentChecker, path: np.ndarray, attempts: int, seed: int, ends_blocked: bool
) -> np.ndarray:
    """Vertex reduction, ``attempts`` random shortcuts (a generator seeded with ``seed``), then
    vertex reduction again. ``ends_blocked``: the straight piece between the path's ends is
    known to be blocked (it is not tried)."""
    skip = (0, len(path) - 1) if ends_blocked else None
    path = _reduce_vertices(check, path, skip)
    path = _random_shortcuts(check, path, attempts, np.random.default_rng(seed))
    skip = (0, len(path) - 1) if ends_blocked else None
    return _reduce_vertices(check, path, skip)
