"""Grasp regions: where on an object the hand may hold it (a functional grasp of a tool).

A :class:`GraspRegion` is an axis-aligned box in the object frame, optionally with a closing
direction: a grasp lies in it when its TCP point (the middle between the finger pads) does
and, when the region names an ``axis``, the line through its two contacts is within
``max_angle`` of that axis (either sign). A drill, for example, is held by its handle, the
fingers on the handle's two sides (closing across it, the trigger under the index finger of
a human hand): the catalogue gives it such a region (:func:`catalogue_grasp_region`), and a
scene may set its own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError

if TYPE_CHECKING:
    from midlevel.grasps import GraspSet

__all__ = ["GraspRegion", "catalogue_grasp_region", "CATALOGUE_GRASP_REGIONS"]


@dataclass(frozen=True, eq=False)
class GraspRegion:
    """An axis-aligned box ``lower`` .. ``upper`` (``(3,)`` float, metres, object frame) and,
    optionally, the closing direction ``axis`` (``(3,)``, object frame, either sign) within
    ``max_angle`` (radians)."""

    lower: np.ndarray
    upper: np.ndarray
    axis: np.ndarray | None = None
    max_angle: float = float(np.radians(20.0))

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
        if self.axis is not None:
            ax = np.array(self.axis, dtype=np.float64)
            n = float(np.linalg.norm(ax)) if ax.shape == (3,) else 0.0
            if not np.isfinite(n) or n < 1e-9:
                raise InputError("grasp region: axis must be three numbers, not all zero")
            ax = ax / n
            ax.setflags(write=False)
            object.__setattr__(self, "axis", ax)
        if not 0.0 < float(self.max_angle) <= np.pi / 2:
            raise InputError("grasp region: max_angle must be in (0, 90] degrees")
        object.__setattr__(self, "max_angle", float(self.max_angle))

    def contains(self, T_object_tcp: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: which grasps ``(n, 4, 4)`` (``T_object_tcp``) have their TCP point in
        the box (the closing direction is not looked at: see :meth:`admits`)."""
        p = np.asarray(T_object_tcp, dtype=np.float64)[:, :3, 3]
        return np.all((p >= self.lower) & (p <= self.upper), axis=1)

    def admits(self, grasps: GraspSet) -> np.ndarray:
        """``(n,)`` bool: which grasps of the :class:`~midlevel.grasps.GraspSet` lie in the
        region: TCP point in the box and, with an ``axis``, contact line within
        ``max_angle`` of it."""
        ok = self.contains(grasps.T_object_tcp)
        if self.axis is not None:
            c = np.asarray(grasps.contacts, dtype=np.float64)
            d = c[:, 1] - c[:, 0]
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
            ok &= np.abs(d @ self.axis) >= np.cos(self.max_angle) - 1e-12
        return ok

    def key(self) -> tuple:
        """A hashable identity (for caches)."""
        axis = None if self.axis is None else tuple(self.axis.tolist())
        return (tuple(self.lower.tolist()), tuple(self.upper.tolist()), axis, self.max_angle)


#: Catalogue name -> its functional grasp region (lower, upper, closing axis), metres, object
#: frame: the drill's handle, the fingers on its two sides (closing along y); the catalogue
#: drill's frame is centred on its bounding box in x and y.
CATALOGUE_GRASP_REGIONS = {
    "drill": ((-0.066, -0.016, 0.03), (-0.029, 0.016, 0.10), (0.0, 1.0, 0.0)),
}


def catalogue_grasp_region(name: str) -> GraspRegion | None:
    """The functional grasp region of catalogue object ``name``, or None."""
    corners = CATALOGUE_GRASP_REGIONS.get(name)
    if corners is None:
        return None
    lower, upper, axis = (np.array(c, dtype=np.float64) for c in corners)
    return GraspRegion(lower, upper, axis)
