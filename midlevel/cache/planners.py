"""Grasp and placement planning through the result cache: :func:`cached_plan_grasps` and
:func:`cached_plan_placements` (and how their results are stored as arrays)."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from midlevel.cache.disk import ResultCache, _warn
from midlevel.cache.keys import grasps_key, placements_key

if TYPE_CHECKING:
    from lowlevel.collision import CollisionScene
    from midlevel.grasps import GraspParams, GraspSet
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel
    from midlevel.placements import Placement, PlacementParams

_T = TypeVar("_T")

__all__ = ["cached_plan_grasps", "cached_plan_placements"]


def _grasps_from_arrays(a: Mapping[str, np.ndarray]) -> GraspSet:
    from midlevel.grasps import GRASP_ARRAYS, GraspSet  # cycle: the planners read the cache

    return GraspSet(
        **{name: a[name] for name in GRASP_ARRAYS}, gripper=str(a["gripper"]), mu=float(a["mu"])
    )


def _grasps_to_arrays(grasps: GraspSet) -> dict[str, np.ndarray]:
    from midlevel.grasps import GRASP_ARRAYS  # cycle: the planners read the cache

    return {
        **{name: getattr(grasps, name) for name in GRASP_ARRAYS},
        "gripper": np.array(grasps.gripper),
        "mu": np.array(grasps.mu),
    }


def _placements_to_arrays(placements: list[Placement]) -> dict[str, np.ndarray]:
    ids = [np.asarray(p.grasp_ids, dtype=np.int64) for p in placements]
    normals = [np.full(3, np.nan) if p.facet_normal is None else p.facet_normal for p in placements]
    return {
        "T_world_object": np.stack([p.T_world_object for p in placements]).reshape(-1, 4, 4),
        "margin": np.array([p.margin for p in placements], dtype=np.float64),
        "drop_probability": np.array([p.drop_probability for p in placements], dtype=np.float64),
        "relative_margin": np.array([p.relative_margin for p in placements], dtype=np.float64),
        "fragility": np.array([p.fragility for p in placements], dtype=np.float64),
        "com_height": np.array([p.com_height for p in placements], dtype=np.float64),
        "tip_angle": np.array([p.tip_angle for p in placements], dtype=np.float64),
        "holds": np.array([p.holds for p in placements], dtype=bool),
        "why": np.array([p.why for p in placements], dtype=str),
        "drop_shift": np.array([p.drop_shift for p in placements], dtype=np.float64),
        "drop_tilt": np.array([p.drop_tilt for p in placements], dtype=np.float64),
        "facet_normal": np.array(normals, dtype=np.float64).reshape(-1, 3),
        "grasp_ids": np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64),
        "offsets": np.cumsum([0] + [len(i) for i in ids]).astype(np.int64),
    }


def _placements_from_arrays(a: Mapping[str, np.ndarray]) -> list[Placement]:
    from midlevel.placements import Placement  # cycle: the planners read the cache

    out = []
    offsets = a["offsets"]
    for i in range(len(a["margin"])):
        n = a["facet_normal"][i]
        out.append(
            Placement(
                T_world_object=a["T_world_object"][i],
                margin=float(a["margin"][i]),
                grasp_ids=tuple(a["grasp_ids"][offsets[i] : offsets[i + 1]].tolist()),
                drop_probability=float(a["drop_probability"][i]),
                facet_normal=None if np.any(np.isnan(n)) else n,
                relative_margin=float(a["relative_margin"][i]),
                fragility=float(a["fragility"][i]),
                com_height=float(a["com_height"][i]),
                tip_angle=float(a["tip_angle"][i]),
                holds=bool(a["holds"][i]),
                why=str(a["why"][i]),
                drop_shift=float(a["drop_shift"][i]),
                drop_tilt=float(a["drop_tilt"][i]),
            )
        )
    return out


def _cached(
    cache: ResultCache, key: str, decode: Callable[[Mapping[str, np.ndarray]], _T], label: str
) -> _T | None:
    """Decoded cached value or ``None``; a stored value that does not decode is dropped."""
    arrays = cache.get(key, label)
    if arrays is None:
        return None
    try:
        return decode(arrays)
    except Exception as exc:
        _warn(f"result cache {cache.path}: {label} entry {key[:12]} invalid ({exc}); recomputing")
        return None


def cached_plan_grasps(
    obj: ObjectModel,
    gripper: Gripper,
    params: GraspParams | None = None,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> tuple[GraspSet, bool]:
    """:func:`midlevel.grasps.plan_grasps` through the cache.

    Returns:
        ``(GraspSet, hit)`` where ``hit`` says whether the result came from the cache.
    """
    from midlevel.grasps import GraspParams, plan_grasps  # cycle: the planners read the cache

    params = GraspParams() if params is None else params
    if not use_cache:
        return plan_grasps(obj, gripper, params), False
    cache = ResultCache(cache_dir)
    key = grasps_key(obj, gripper, params)
    grasps = _cached(cache, key, _grasps_from_arrays, "grasps")
    if grasps is not None:
        return grasps, True
    grasps = plan_grasps(obj, gripper, params)
    cache.put(key, _grasps_to_arrays(grasps), kind="grasps")
    return grasps, False


def cached_plan_placements(
    obj: ObjectModel,
    grasps: GraspSet,
    gripper: Gripper,
    obstacles: CollisionScene | None = None,
    params: PlacementParams | None = None,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> tuple[list[Placement], bool]:
    """:func:`midlevel.placements.plan_placements` through the cache (the key also covers the
    grasp set and the obstacle bodies, see :func:`~midlevel.cache.keys.placements_key`).

    Returns:
        ``(placements, hit)``.
    """
    from midlevel.placements import (  # cycle: the planners read the cache
        PlacementParams,
        plan_placements,
    )

    params = PlacementParams() if params is None else params
    if not use_cache:
        return plan_placements(obj, grasps, gripper, obstacles, params), False
    cache = ResultCache(cache_dir)
    key = placements_key(obj, grasps, gripper, obstacles, params)
    placements = _cached(cache, key, _placements_from_arrays, "placements")
    if placements is not None:
        return placements, True
    placements = plan_placements(obj, grasps, gripper, obstacles, params)
    cache.put(key, _placements_to_arrays(placements), kind="placements")
    return placements, False
