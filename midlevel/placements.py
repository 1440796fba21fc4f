"""Stable placements of an object on a table and the grasps accessible in each (paper IV-B).

Types only for now; the planner is added below them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Placement"]


@dataclass(frozen=True, eq=False)
class Placement:
    """A stable resting pose of the object on the table plane ``z = 0``.

    Attributes:
        T_world_object: ``(4, 4)`` float, the object pose in the world (metres); by default the
            centre of mass is above the world origin and the support facet lies on ``z = 0``.
        margin: distance (metres) from the centre of mass's projection to the nearest edge of
            the support polygon; larger is more stable.
        grasp_ids: indices into the object's :class:`~midlevel.grasps.GraspSet` of the grasps
            that are accessible (collision-free) in this placement, ascending.
        drop_probability: probability that the object, dropped from a random orientation,
            comes to rest in this placement (quasi-static estimate), in ``[0, 1]``.
        facet_normal: ``(3,)`` float, outward normal of the support facet in the object frame.
    """

    T_world_object: np.ndarray
    margin: float
    grasp_ids: tuple[int, ...]
    drop_probability: float = 0.0
    facet_normal: np.ndarray | None = None

    def __post_init__(self) -> None:
        T = np.array(self.T_world_object, dtype=np.float64)
        T.setflags(write=False)
        object.__setattr__(self, "T_world_object", T)
        object.__setattr__(self, "grasp_ids", tuple(int(i) for i in self.grasp_ids))
        if self.facet_normal is not None:
            n = np.array(self.facet_normal, dtype=np.float64)
            n.setflags(write=False)
            object.__setattr__(self, "facet_normal", n)

    def to_json(self) -> dict:
        return {
            "pose": self.T_world_object.tolist(),
            "margin": float(self.margin),
            "drop_probability": float(self.drop_probability),
            "grasps": list(self.grasp_ids),
        }
