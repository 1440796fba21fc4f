"""Grouping of unit normals within an angle, for the placement planner (:mod:`midlevel.placements`).

:func:`_facet_labels` merges the convex hull's nearly coplanar triangles into facets (each
unlabelled triangle, largest first, seeds a facet of the unlabelled triangles whose normals lie
within the angle); :func:`_resting_facets` decides which facets are distinct resting poses (a
facet within ``distinct_angle`` of a stable facet already kept is that pose). Both list the
close pairs of normals from a k-d tree when they are few enough (:data:`_LISTED_PAIRS`, bounded
by :func:`_close_pair_bound`) and fall back to batched queries otherwise.

Everything here is a step of :func:`~midlevel.placements.stable_placements` (no public names).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

__all__: list[str] = []


def _facet_labels(normals: np.ndarray, areas: np.ndarray, tol: float) -> tuple[np.ndarray, int]:
    """Facet label ``(m,)`` int of every hull triangle and the number of facets: triangles are
    taken largest first and each unlabelled one seeds a facet of every unlabelled triangle
    whose unit normal ``(m, 3)`` lies within ``tol`` radians of its own; facets are numbered
    in the order of their seeds.

    The triangles are ranked largest first (ties by index), so that a seed claims only
    triangles ranked after it (those before are labelled already). When the close pairs are
    few enough to list (a grid bound on their number), they come from a k-d tree of the
    normals and the seeds are one pass over the ranks; otherwise (large flat facets of many
    equal normals) the candidates of a batch of possible seeds are queried at a time.
    """
    m = len(normals)
    cos_tol = np.cos(tol)
    radius = float(np.sqrt(max(0.0, 2.0 - 2.0 * cos_tol))) + 1e-9  # chord of the angle tol
    order = np.argsort(-areas, kind="stable")
    ranked = normals[order]
    tree = cKDTree(ranked, balanced_tree=False)
    own = np.einsum("ij,ij->i", ranked, ranked) >= cos_tol  # a zero normal seeds no triangle
    if _close_pair_bound(ranked, radius) <= _LISTED_PAIRS:
        pairs = tree.query_pairs(radius, output_type="ndarray")  # rank i < rank j
        a, b = pairs[:, 0], pairs[:, 1]
        x, y, z = ranked.T.copy()
        dots = (x[a] * x[b] + y[a] * y[b]) + z[a] * z[b]
        close = dots >= cos_tol
        # within rounding of the threshold, the products as einsum sums them decide
        unsure = np.flatnonzero(np.abs(dots - cos_tol) <= _DOT_ROUNDING)
        close[unsure] = np.einsum("ij,ij->i", ranked[a[unsure]], ranked[b[unsure]]) >= cos_tol
        first, later = np.divmod(np.sort(a[close].astype(np.int64) * m + b[close]), m)
        bounds = [0, *np.cumsum(np.bincount(first, minlength=m)).tolist()]
        later = later.tolist()  # the close triangles ranked after each, by rank
        label = [-1] * m
        n_facets = 0
        for t, is_own in enumerate(own.tolist()):
            if label[t] >= 0:
                continue
            if is_own:
                label[t] = n_facets
            for j in later[bounds[t] : bounds[t + 1]]:
                if label[j] < 0:
                    label[j] = n_facets
            n_facets += 1
        ranked_labels = np.array(label, dtype=np.int64)
    else:
        ranked_labels, n_facets = _greedy_facet_labels(tree, ranked, own, radius, cos_tol)
    labels = np.empty(m, dtype=np.int64)
    labels[order] = ranked_labels
    return labels, n_facets


#: Close pairs of normals, as bounded by :func:`_close_pair_bound`, up to which they are listed
#: at once (about 50 bytes each while listed, and the true number is far below the bound).
_LISTED_PAIRS = 1 << 24


def _close_pair_bound(points: np.ndarray, radius: float) -> int:
    """An upper bound on the number of pairs of ``points`` ``(m, 3)`` within ``radius``:
    ``27 sum n^2`` over grid cells of side ``radius`` (a close pair lies in one cell or two
    neighbouring ones). Cells are told apart by a hash, which can only merge them."""
    cells = np.floor(points / radius).astype(np.int64).astype(np.uint64)
    key = cells[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    key = (key ^ cells[:, 1]) * np.uint64(0xBF58476D1CE4E5B9)
    key = (key ^ cells[:, 2]) * np.uint64(0x94D049BB133111EB)
    _, per_cell = np.unique(key, return_counts=True)
    return 27 * int(np.sum(per_cell.astype(np.int64) ** 2))


def _greedy_facet_labels(tree, ranked: np.ndarray, own: np.ndarray, radius: float,
                         cos_tol: float) -> tuple[np.ndarray, int]:  # fmt: skip
    """The labels ``(m,)`` of :func:`_facet_labels` by rank, and the number of facets, for
    normals ``ranked`` ``(m, 3)`` (in ``tree``) whose close pairs are too many to list: the
    k-d tree is queried for a batch of unlabelled triangles at a time (at most ~2 M
    neighbours), and each that is still unlabelled in turn seeds a facet."""
    m = len(ranked)
    labels = np.full(m, -1, dtype=np.int64)
    n_facets = 0
    at = 0
    while at < m:
        pos = at + np.flatnonzero(labels[at : at + 1024] < 0)
        if len(pos) == 0:
            at += 1024
            continue
        counts = tree.query_ball_point(ranked[pos], radius, return_length=True)
        pos = pos[: max(1, int(np.searchsorted(np.cumsum(counts), 1 << 21)))]
        lists = tree.query_ball_point(ranked[pos], radius)
        sizes = np.array([len(x) for x in lists], dtype=np.int64)
        near = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
        seed_of = np.repeat(pos, sizes)
        keep = np.einsum("ij,ij->i", ranked[near], ranked[seed_of]) >= cos_tol
        sizes = np.add.reduceat(keep, np.cumsum(sizes) - sizes)
        near = near[keep]
        offsets = np.cumsum(sizes) - sizes
        for seed, lo, n in zip(pos.tolist(), offsets.tolist(), sizes.tolist(), strict=True):
            if labels[seed] >= 0:
                continue
            members = near[lo : lo + n]
            labels[members[labels[members] < 0]] = n_facets
            n_facets += 1
        at = int(pos[-1]) + 1
    return labels, n_facets


def _resting_facets(
    normals: np.ndarray, cos: float, stable: Callable[[np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which facets are resting poses: ``(kept (k,), merged (j,), into (j,))``.

    The facets' unit normals ``(f, 3)`` are in the order they are taken (largest first). In
    turn, a facet whose normal has a dot product of at least ``cos`` with a kept facet's is
    merged into the kept facet of the largest dot product (the first kept of equal ones),
    else it is kept if it is stable. ``stable(positions (b,)) -> (b,) bool`` evaluates
    facets; it is called on batches of the next facets that would be evaluated if every facet
    not evaluated yet were stable (those an unstable one would have merged are evaluated in a
    later batch). Returns the positions of the kept facets and of the merged ones (ascending)
    and, for each merged facet, the index of its kept facet in ``kept``.

    The facets within the angle of each facet come from a k-d tree of the normals when the
    pairs are few enough to list; otherwise (a large ``distinct_angle``, so few kept facets)
    each facet is compared with every kept one.
    """
    f = len(normals)
    state = np.zeros(f, dtype=np.int8)  # 0 not evaluated, 1 stable, 2 unstable
    batch = 256

    def evaluate(candidates: np.ndarray | list[int]) -> None:
        nonlocal batch
        state[candidates] = np.where(stable(np.asarray(candidates, dtype=np.int64)), 1, 2)
        batch = min(2 * batch, 4096)

    nothing = np.zeros(0, dtype=np.int64)
    if not cos <= 1.0:  # no merging: every facet is evaluated
        for at in range(0, f, 4096):
            evaluate(np.arange(at, min(at + 4096, f)))
        return np.flatnonzero(state == 1), nothing, nothing
    chord = float(np.sqrt(max(0.0, 2.0 - 2.0 * cos))) + 1e-9
    if _close_pair_bound(normals, chord) > _LISTED_PAIRS:
        return _resting_facets_by_products(normals, cos, state, evaluate, lambda: batch)

    pairs = cKDTree(normals, balanced_tree=False).query_pairs(chord, output_type="ndarray")
    a, b = np.divmod(np.sort(pairs[:, 0].astype(np.int64) * f + pairs[:, 1]), f)
    x, y, z = normals.T.copy()
    dots = (x[a] * x[b] + y[a] * y[b]) + z[a] * z[b]
    near = dots >= cos - _DOT_ROUNDING
    a, b, dots = a[near], b[near], dots[near]
    sure = dots >= cos + _DOT_ROUNDING
    # the facets after each within the angle, and those maybe within it (Python lists and
    # flags: the loop below reads them one at a time)
    within, maybe = b[sure].tolist(), b[~sure].tolist()
    within_at = [0, *np.cumsum(np.bincount(a[sure], minlength=f)).tolist()]
    maybe_at = [0, *np.cumsum(np.bincount(a[~sure], minlength=f)).tolist()]
    merged, doubtful = bytearray(f), bytearray(f)
    kept_normals = np.empty((f, 3))
    kept: list[int] = []
    for i in range(f):
        if merged[i]:
            continue
        if doubtful[i] and np.max(kept_normals[: len(kept)] @ normals[i]) >= cos:
            merged[i] = 1
            continue
        if state[i] == 0:
            # the next facets to evaluate if every facet not evaluated yet were stable
            ahead, then, known = [], bytearray(merged), state.tolist()
            for j in range(i, f):
                if then[j] or known[j] == 2:
                    continue
                if known[j] == 0:
                    ahead.append(j)
                    if len(ahead) == batch:
                        break
                for m in within[within_at[j] : within_at[j + 1]]:
                    then[m] = 1
            evaluate(ahead)
        if state[i] == 1:
            kept_normals[len(kept)] = normals[i]
            kept.append(i)
            for m in within[within_at[i] : within_at[i + 1]]:
                merged[m] = 1
            for m in maybe[maybe_at[i] : maybe_at[i + 1]]:
                doubtful[m] = 1
    is_merged = np.frombuffer(bytes(merged), dtype=np.uint8).astype(bool)
    kept_ids = np.asarray(kept, dtype=np.int64)
    # each merged facet goes to the kept facet of the largest dot product, the first of equal
    is_kept = np.zeros(f, dtype=bool)
    is_kept[kept_ids] = True
    pick = is_kept[a] & is_merged[b]
    a, b, dots = a[pick], b[pick], dots[pick]
    by_dot = np.lexsort((a, -dots, b))
    a, b, dots = a[by_dot], b[by_dot], dots[by_dot]
    first = np.ones(len(b), dtype=bool)
    first[1:] = b[1:] != b[:-1]
    top = np.flatnonzero(first)  # ascending merged positions
    runner_up = np.where(top + 1 < len(b), top + 1, top)
    tied = (b[runner_up] == b[top]) & (runner_up != top)
    tied &= dots[top] - dots[runner_up] <= 2.0 * _DOT_ROUNDING
    into = np.searchsorted(kept_ids, a[top])
    for j in np.flatnonzero(tied | (dots[top] < cos + _DOT_ROUNDING)).tolist():
        into[j] = int(
            np.argmax(kept_normals[: np.searchsorted(kept_ids, b[top[j]])] @ normals[b[top[j]]])
        )
    return kept_ids, b[top], into


#: A bound on how much a dot product of unit 3-vectors differs between two ways of summing it
#: (about 18 units in the last place near 1). The close pairs are found with a cheaper sum;
#: closer than this to a threshold (or, merging a facet, to another kept facet's dot
#: product), the decision is taken on the dot product as einsum sums it (facet grouping) or
#: as the matrix product with all kept normals does (merging).
_DOT_ROUNDING = 4e-15


def _resting_facets_by_products(
    normals: np.ndarray,
    cos: float,
    state: np.ndarray,
    evaluate: Callable[[np.ndarray], None],
    batch: Callable[[], int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_resting_facets` comparing each facet with every kept one (``state`` ``(f,)``
    int8: 0 not evaluated, 1 stable, 2 unstable; ``evaluate(positions)`` fills it in;
    ``batch()``: how many facets to evaluate at a time)."""
    f = len(normals)
    kept_normals = np.empty((f, 3))
    kept: list[int] = []
    merged: list[int] = []
    into: list[int] = []
    for i in range(f):
        n = len(kept)
        if n:
            dots = kept_normals[:n] @ normals[i]
            best = int(np.argmax(dots))
            if dots[best] >= cos:
                merged.append(i)
                into.append(best)
                continue
        if state[i] == 0:
            ahead = i + np.arange(min(4 * batch(), f - i))
            ahead = ahead[state[ahead] == 0]
            if n:
                ahead = ahead[np.max(normals[ahead] @ kept_normals[:n].T, axis=1) < cos]
            evaluate(ahead[: batch()])
        if state[i] == 1:
            kept_normals[n] = normals[i]
            kept.append(i)
    return (
        np.asarray(kept, dtype=np.int64),
        np.asarray(merged, dtype=np.int64),
        np.asarray(into, dtype=np.int64),
    )
