"""Grasps of a parallel gripper on an object (paper IV-A).

Types only for now; the planner is added below them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Grasp", "GraspSet"]


def _frozen(arr, dtype=np.float64) -> np.ndarray:
    out = np.array(arr, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Grasp:
    """One force-closure grasp, expressed in the object frame.

    Attributes:
        T_object_tcp: ``(4, 4)`` float, the gripper TCP pose in the object frame (metres).
        width: jaw width at contact, metres.
        contacts: ``(2, 3)`` float, the contact points in the object frame; row 0 touches the
            ``+y`` finger, row 1 the ``-y`` finger.
        normals: ``(2, 3)`` float, outward unit surface normals at the contacts.
        quality: score in ``[0, 1]``, higher is better (see the planner's docstring).
    """

    T_object_tcp: np.ndarray
    width: float
    contacts: np.ndarray
    normals: np.ndarray
    quality: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_object_tcp", _frozen(self.T_object_tcp))
        object.__setattr__(self, "contacts", _frozen(self.contacts))
        object.__setattr__(self, "normals", _frozen(self.normals))
        object.__setattr__(self, "width", float(self.width))
        object.__setattr__(self, "quality", float(self.quality))

    def to_json(self) -> dict:
        return {
            "pose_in_object": self.T_object_tcp.tolist(),
            "width": self.width,
            "contacts": self.contacts.tolist(),
            "normals": self.normals.tolist(),
            "quality": self.quality,
        }


@dataclass(frozen=True, eq=False)
class GraspSet:
    """``n`` grasps as batched arrays (the form every hot path uses).

    Attributes:
        T_object_tcp: ``(n, 4, 4)`` float.
        widths: ``(n,)`` float, metres.
        contacts: ``(n, 2, 3)`` float, object frame.
        normals: ``(n, 2, 3)`` float, outward unit normals.
        quality: ``(n,)`` float in ``[0, 1]``.
        gripper: gripper name.
        mu: friction coefficient used.
    """

    T_object_tcp: np.ndarray
    widths: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    quality: np.ndarray
    gripper: str
    mu: float

    def __post_init__(self) -> None:
        n = len(self.widths)
        object.__setattr__(self, "T_object_tcp", _frozen(self.T_object_tcp).reshape(n, 4, 4))
        object.__setattr__(self, "widths", _frozen(self.widths).reshape(n))
        object.__setattr__(self, "contacts", _frozen(self.contacts).reshape(n, 2, 3))
        object.__setattr__(self, "normals", _frozen(self.normals).reshape(n, 2, 3))
        object.__setattr__(self, "quality", _frozen(self.quality).reshape(n))
        object.__setattr__(self, "mu", float(self.mu))

    def __len__(self) -> int:
        return len(self.widths)

    def __getitem__(self, i: int) -> Grasp:
        return Grasp(
            self.T_object_tcp[i], self.widths[i], self.contacts[i], self.normals[i], self.quality[i]
        )

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def subset(self, indices) -> GraspSet:
        idx = np.asarray(indices, dtype=np.int64)
        return GraspSet(
            self.T_object_tcp[idx], self.widths[idx], self.contacts[idx], self.normals[idx],
            self.quality[idx], self.gripper, self.mu,
        )  # fmt: skip

    def to_json(self) -> list[dict]:
        return [g.to_json() for g in self]
