"""Key poses: the output of the regrasp sequence solver (paper Alg. 1, Fig. 10)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

__all__ = ["KEYPOSE_KINDS", "KeyPoseKind", "KeyPose"]


class KeyPoseKind(StrEnum):
    """The kind of a key pose (see :data:`KEYPOSE_KINDS`); compares equal to its string."""

    HOME = "home"
    PREGRASP = "pregrasp"
    GRASP = "grasp"
    LIFT = "lift"
    LOWER = "lower"
    PLACE = "place"
    RELEASE = "release"
    HOLD = "hold"
    USE = "use"


#: Kinds of key poses, in the order a pick-and-place visits them:
#: ``home`` (robot at rest), ``pregrasp`` (open hand ω back along the approach),
#: ``grasp`` (hand closed on the object where it rests), ``lift`` (object retracted ω along
#: ``backward`` after picking it up), ``lower`` (object held ω along ``backward`` above the
#: place pose), ``place`` (object put down, hand still closed), ``release`` (open hand ω back
#: along the approach after letting go), ``hold`` (the object kept in the hand at a held goal,
#: e.g. a tool at its working pose: the last key pose of such a plan, with no release and no
#: return home), ``use`` (a held goal's use motion: the object moved straight by a given
#: displacement, after which the plan returns to ``hold``).
KEYPOSE_KINDS = tuple(k.value for k in KeyPoseKind)


@dataclass(frozen=True, eq=False)
class KeyPose:
    """One key pose of a plan.

    The object moves with the hand on the way from key pose ``k`` to ``k + 1`` exactly when
    both are ``holding``; otherwise it stays where it is.

    Attributes:
        kind: a :class:`KeyPoseKind` (a plain string of :data:`KEYPOSE_KINDS` is converted).
        q: ``(n,)`` float, all arm joints, radians.
        gripper_width: jaw width, metres.
        T_world_object: ``(4, 4)`` float, the object pose in the world at this key pose.
        T_world_tcp: ``(4, 4)`` float, the TCP pose in the world (forward kinematics of ``q``).
        holding: whether the hand holds the object.
        node: the regrasp-graph node (object pose) this key pose belongs to.
        grasp_id: the grasp in use (index into the object's grasp set), ``-1`` for ``home``.
    """

    kind: KeyPoseKind
    q: np.ndarray
    gripper_width: float
    T_world_object: np.ndarray
    T_world_tcp: np.ndarray
    holding: bool
    node: str = ""
    grasp_id: int = -1

    def __post_init__(self) -> None:
        if self.kind not in KEYPOSE_KINDS:
            raise ValueError(f"unknown key pose kind {self.kind!r}")
        object.__setattr__(self, "kind", KeyPoseKind(self.kind))
        for attr in ("q", "T_world_object", "T_world_tcp"):
            arr = np.array(getattr(self, attr), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)
        object.__setattr__(self, "gripper_width", float(self.gripper_width))
        object.__setattr__(self, "holding", bool(self.holding))

    def to_json(self) -> dict:
        return {
            "kind": self.kind.value,
            "q": [float(v) for v in self.q],
            "gripper_width": self.gripper_width,
            "object_pose": self.T_world_object.tolist(),
            "tcp_pose": self.T_world_tcp.tolist(),
            "holding": self.holding,
            "node": self.node,
            "grasp": self.grasp_id,
        }
