"""Key poses of a dual-arm regrasp plan (:mod:`midlevel.dual_regrasp`; its graph:
:mod:`midlevel.dual_graph`).

:func:`expand_dual` turns the steps of a :class:`~midlevel.dual_regrasp.DualPlan` into
:class:`~midlevel.keyposes.KeyPose` s, each naming its arm
(:attr:`~midlevel.keyposes.KeyPose.arm`):

* the plan starts with every arm at ``home`` (in name order) and ends with every arm at
  ``home`` (each arm's last key pose is ``home``);
* a transfer by arm ``x`` from a resting pose (start, placement) starts as in a single-arm
  plan: ``pregrasp``, ``grasp``, ``lift``; from a handover pose, where ``x`` has just taken
  the object, it starts at once from ``x``'s ``handover`` key pose — the object is already in
  the air, so there is no ``lift`` (``x`` carries it from its grasp configuration there);
* a transfer that ends at a resting pose (placement, goal) ends as in a single-arm plan:
  ``lower``, ``place``, ``release``; one that ends at a handover pose ends with a
  ``handover`` key pose of ``x`` (its grasp configuration there, holding; no lower, no place);
* a **handover** from ``x`` to ``y``: ``y`` (at ``home``) goes to its ``pregrasp`` (open,
  ω back along its approach; ``x`` holds the object) and its ``handover`` (closed: both hold);
  then ``x`` opens at its ``release`` (its pre-grasp: ``y`` holds) and goes ``home``. The
  object is held by at least one hand at every key pose of a handover;
* a **table regrasp** by one arm is the single-arm one (``release``, then the next
  ``pregrasp``); between two arms the releasing arm goes ``home`` before the other picks the
  object up.

Jaw widths and object poses follow :func:`midlevel.keyposes.expand_path`: the grasp width
while holding, the approach width otherwise, the robot's open width at home; the object moves
with an arm's hand between two of that arm's key poses exactly when both hold it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.transform import invert
from midlevel.keyposes import KeyPose, KeyPoseKind

if TYPE_CHECKING:
    from collections.abc import Sequence

    from midlevel.dual_graph import DualGraph, DualStep

__all__ = ["ArmTransfer", "arm_transfers", "expand_dual"]


class _Writer:
    """Appends key poses, one arm at a time, remembering each arm's last one."""

    def __init__(self, graph: DualGraph) -> None:
        self.graph = graph
        self.keys: list[KeyPose] = []
        self.last: dict[str, KeyPose] = {}

    def open_width(self, arm: str) -> float:
        s = self.graph.arms[arm]
        return float(s.robot.width_limits[1] or s.gripper.max_width)

    def add(self, arm: str, kind: KeyPoseKind, q, width: float, T_wo, held: bool, node: str,
            g: int) -> None:  # fmt: skip
        robot = self.graph.arms[arm].robot
        key = KeyPose(kind, q, width, T_wo, robot.fk(np.asarray(q)), held, node, int(g), arm)
        self.keys.append(key)
        self.last[arm] = key

    def home(self, arm: str, T_wo: np.ndarray) -> None:
        robot = self.graph.arms[arm].robot
        self.add(arm, KeyPoseKind.HOME, robot.q_home, self.open_width(arm), T_wo, False,
                 "home", -1)  # fmt: skip

    def at(self, arm: str, node: str, g: int, kinds: Sequence[str]) -> None:
        """The key poses ``kinds`` of ``arm`` with grasp ``g`` at pose node ``node``."""
        graph = self.graph
        e = graph.entries[graph.index[(arm, node)]]
        r = int(np.searchsorted(e.grasp_ids, g))
        solver = graph.arms[arm]
        w = float(solver.grasps.widths[g])
        T_to = invert(solver.grasps.T_object_tcp[g])
        qs = {
            "pregrasp": e.q_pregrasp[r], "release": e.q_pregrasp[r], "grasp": e.q_grasp[r],
            "place": e.q_grasp[r], "handover": e.q_grasp[r], "lift": e.q_carry[r],
            "lower": e.q_carry[r],
        }  # fmt: skip
        for kind in kinds:
            q = qs[kind]
            held = kind in ("grasp", "lift", "lower", "place", "handover")
            T_wo = solver.robot.fk(q) @ T_to if kind in ("lift", "lower") else e.T_world_object
            width = w if held else float(solver.approach_width(w))
            self.add(arm, KeyPoseKind(kind), q, width, T_wo, held, node, g)


def expand_dual(graph: DualGraph, steps: Sequence[DualStep]) -> tuple[KeyPose, ...]:
    """The key poses of ``steps`` through ``graph`` (module doc)."""
    out = _Writer(graph)
    start = next(e for e in graph.entries if e.kind == "start")
    goal = next(e for e in graph.entries if e.kind == "goal")
    for arm in sorted(graph.arms):
        out.home(arm, start.T_world_object)
    kinds = {(e.arm, e.name): e.kind for e in graph.entries}
    for step in steps:
        if step.kind == "transfer":
            x, g = step.arm, step.grasp_id
            if kinds[(x, step.node)] != "handover":
                out.at(x, step.node, g, ("pregrasp", "grasp", "lift"))
            if kinds[(x, step.to_node)] == "handover":
                out.at(x, step.to_node, g, ("handover",))
            else:
                out.at(x, step.to_node, g, ("lower", "place", "release"))
        elif step.kind == "handover":
            x, y = step.arm, step.to_arm
            if out.last[y].kind != KeyPoseKind.HOME:
                out.home(y, out.last[y].T_world_object)
            out.at(y, step.node, step.to_grasp_id, ("pregrasp", "handover"))
            out.at(x, step.node, step.grasp_id, ("release",))
            out.home(x, out.last[x].T_world_object)
        elif step.kind == "table" and step.to_arm != step.arm:
            out.home(step.arm, out.last[step.arm].T_world_object)
    for arm in sorted(graph.arms):
        if out.last[arm].kind != KeyPoseKind.HOME:
            out.home(arm, goal.T_world_object)
    return tuple(out.keys)


@dataclass(frozen=True, eq=False)
class ArmTransfer:
    """One transfer of a plan of several arms: the arm that holds the object, the key pose
    where its hand closes on it, its grasp ``T_object_tcp`` ``(4, 4)`` and jaw width (m)."""

    arm: str
    keypose: int
    T_object_tcp: np.ndarray
    width: float


def arm_transfers(keyposes: Sequence[KeyPose]) -> tuple[ArmTransfer, ...]:
    """The transfers of ``keyposes`` in order: each time an arm's hand closes on the object
    (a key pose that holds after one of the same arm that did not)."""
    holding: dict[str, bool] = {}
    out = []
    for k, kp in enumerate(keyposes):
        if kp.holding and not holding.get(kp.arm, False):
            T = invert(kp.T_world_object) @ kp.T_world_tcp
            out.append(ArmTransfer(kp.arm, k, T, float(kp.gripper_width)))
        holding[kp.arm] = kp.holding
    return tuple(out)
