"""Key poses: the output of the regrasp sequence solver (paper Alg. 1, Fig. 10).

:class:`KeyPose` is one key pose; :func:`expand_path` expands a path through the regrasp
graph into them (Alg. 1, part 2).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from lowlevel.robot import Robot
    from midlevel.gripper import Gripper
    from midlevel.regrasp_graph import GraphPath, RegraspGraph

__all__ = ["KEYPOSE_KINDS", "KeyPoseKind", "KeyPose", "expand_path"]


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
    HANDOVER = "handover"


#: Kinds of key poses, in the order a pick-and-place visits them:
#: ``home`` (robot at rest), ``pregrasp`` (open hand ω back along the approach),
#: ``grasp`` (hand closed on the object where it rests), ``lift`` (object retracted ω along
#: ``backward`` after picking it up), ``lower`` (object held ω along ``backward`` above the
#: place pose), ``place`` (object put down, hand still closed), ``release`` (open hand ω back
#: along the approach after letting go), ``hold`` (the object kept in the hand at a held goal,
#: e.g. a tool at its working pose: the last key pose of such a plan, with no release and no
#: return home), ``use`` (a held goal's use motion: the object moved straight by a given
#: displacement, after which the plan returns to ``hold``), ``handover`` (dual-arm plans,
#: :mod:`midlevel.dual_keyposes`: a hand closed on the object in the air at a handover pose —
#: the giver's when it arrives there, the receiver's when it takes hold; appended last so that
#: the indices of the others stay).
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
        arm: the arm this key pose moves (dual-arm plans, :mod:`midlevel.dual_keyposes`);
            ``""`` for the one arm of a single-arm plan. In a plan of several arms the rule
            above holds along each arm's own key poses.
    """

    kind: KeyPoseKind
    q: np.ndarray
    gripper_width: float
    T_world_object: np.ndarray
    T_world_tcp: np.ndarray
    holding: bool
    node: str = ""
    grasp_id: int = -1
    arm: str = ""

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


def expand_path(
    graph: RegraspGraph,
    path: GraphPath,
    robot: Robot,
    gripper: Gripper,
    widths: np.ndarray,
    T_tcp_object: np.ndarray,
    approach_width: Callable[[float], float],
    hold: bool = False,
    use: bool = False,
) -> tuple[KeyPose, ...]:
    """Alg. 1, part 2: the key poses of ``path`` through ``graph``: every transfer u -> v
    becomes pregrasp, grasp, lift at u and lower, place, release at v; the robot's home
    configuration starts and ends the plan. With ``hold`` the last transfer ends lower, hold
    at the goal, and the plan ends there (with ``use``: lower, hold, use, hold).

    ``widths`` ``(n,)`` and ``T_tcp_object`` ``(n, 4, 4)`` are each grasp's jaw width (m) and
    the object pose in its TCP frame; ``approach_width(width)`` is the jaw width (m) while
    approaching or leaving a grasp of that width; the open width is the robot's (else the
    ``gripper``'s) largest."""
    open_w = float(robot.width_limits[1] or gripper.max_width)
    first = graph.nodes[path.nodes[0]]
    q_home = np.asarray(robot.q_home, dtype=np.float64)
    keys = [
        KeyPose(
            KeyPoseKind.HOME, q_home, open_w, first.T_world_object, robot.fk(q_home), False, "home"
        )
    ]
    last_v = path.nodes[-1]
    for u, v, g in zip(path.nodes[:-1], path.nodes[1:], path.grasp_ids, strict=True):
        held_goal = hold and v == last_v
        a, b = graph.nodes[u], graph.nodes[v]
        ia, ib = a.row(g), b.row(g)
        w = float(widths[g])
        T_to = T_tcp_object[g]
        at_b = ("hold", "lower") if held_goal else ("release", "place", "lower")
        for node, i, kinds in (
            (a, ia, ("pregrasp", "grasp", "lift")),
            (b, ib, at_b),
        ):
            qs = {
                "pregrasp": node.q_pregrasp[i],
                "grasp": node.q_grasp[i],
                "lift": node.q_retract[i],
            }
            qs["release"], qs["place"], qs["lower"] = qs["pregrasp"], qs["grasp"], qs["lift"]
            qs["hold"] = qs["grasp"]
            seq = kinds if node is a else kinds[::-1]
            for kind in seq:
                q = qs[kind]
                T_wt = robot.fk(q)
                held = kind in ("grasp", "lift", "lower", "place", "hold")
                if kind in ("lift", "lower"):
                    T_wo = T_wt @ T_to
                else:
                    T_wo = node.T_world_object
                width = w if held else float(approach_width(w))
                keys.append(
                    KeyPose(KeyPoseKind(kind), q, width, T_wo, T_wt, held, node.name, int(g))
                )
            if held_goal and use and node is b:
                assert b.q_use is not None  # a held goal with a use motion has its q_use
                q_use = np.asarray(b.q_use[ib], dtype=np.float64)
                T_wt = robot.fk(q_use)
                keys.append(
                    KeyPose(KeyPoseKind.USE, q_use, w, T_wt @ T_to, T_wt, True, b.name, int(g))
                )
                keys.append(keys[-2])
    if not hold:
        last = graph.nodes[path.nodes[-1]]
        keys.append(
            KeyPose(
                KeyPoseKind.HOME,
                q_home,
                open_w,
                last.T_world_object,
                robot.fk(q_home),
                False,
                "home",
            )
        )
    return tuple(keys)
