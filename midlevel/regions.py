"""Grasp regions: where on an object the hand may hold it (a functional grasp of a tool).

A :class:`GraspRegion` is an axis-aligned box in the object frame; a grasp lies in it when
its TCP point (the middle between the finger pads) does. A drill, for example, is held by its
handle with the trigger under the fingers: the catalogue gives it such a region
(:func:`catalogue_grasp_region`), and a scene may set its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError

__all__ = ["GraspRegion", "catalogue_grasp_region", "CATALOGUE_GRASP_REGIONS"]


@dataclass(frozen=True, eq=False)
class GraspRegion:
    """An axis-aligned box ``lower`` .. ``upper`` (``(3,)`` float, metres, object frame)."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lo = np.array(self.lower, dtype=np.float64)
        hi = np.array(self.upper, dtype=np.float64)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(np.r_[lo, hi])):
            raise InputError("a grasp region needs lower and upper corners of three numbers")
        if np.any(lo >= hi):
            raise InputError(f"grasp region: lower {lo.tolist()} must be below upper {hi.tolist()}")
        for a in (lo, hi):
            a.setflags(write=False)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def contains(self, T_object_tcp: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: which grasps ``(n, 4, 4)`` (``T_object_tcp``) lie in the region."""
        p = np.asarray(T_object_tcp, dtype=np.float64)[:, :3, 3]
        return np.all((p >= self.lower) & (p <= self.upper), axis=1)

    def key(self) -> tuple:
        """A hashable identity (for caches)."""
        return (tuple(self.lower.tolist()), tuple(self.upper.tolist()))


#: Catalogue name -> its functional grasp region (lower, upper), metres, object frame: the
#: drill's handle (the catalogue drill's frame is centred on its bounding box in x and y).
CATALOGUE_GRASP_REGIONS = {
    "drill": ((-0.066, -0.016, 0.03), (-0.029, 0.016, 0.10)),
}


def catalogue_grasp_region(name: str) -> GraspRegion | None:
    """The functional grasp region of catalogue object ``name``, or None."""
    corners = CATALOGUE_GRASP_REGIONS.get(name)
    return None if corners is None else GraspRegion(*corners)
