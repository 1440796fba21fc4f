"""Words for what happens at a key pose, shared by the pictures and the viewer.

Regrasp nodes are named by the mid-level planner ``start``, ``goal`` and ``p<i>@s<j>``
(stable placement ``i`` of the object on regrasp spot ``j``); :func:`node_text` spells them
out and :func:`keypose_caption` says what the robot does, e.g. ``"grasp item_2 at grasp 417
(jaw 40 mm)"`` or ``"place item_2 on spot 1, placement p3"``.
"""

from __future__ import annotations

import re

__all__ = ["node_text", "parse_node", "keypose_caption"]

_REGRASP = re.compile(r"^p(\d+)@s(\d+)$")


def parse_node(node: str) -> tuple[int, int] | None:
    """``(placement, spot)`` of a regrasp node ``p<i>@s<j>``, else None."""
    m = _REGRASP.match(node)
    return None if m is None else (int(m.group(1)), int(m.group(2)))


def node_text(node: str) -> str:
    """``"spot 1, placement p3"`` for ``p3@s1``; other node names as they are."""
    parsed = parse_node(node)
    if parsed is None:
        return node
    return f"spot {parsed[1]}, placement p{parsed[0]}"


def keypose_caption(kind: str, obj: str, node: str, grasp: int, width: float) -> str:
    """One line saying what happens at a key pose.

    Args:
        kind: the key-pose kind (``home``, ``pregrasp``, ``grasp``, ...).
        obj: the object the action moves.
        node: the regrasp node of the key pose (``start``, ``goal``, ``p3@s1``).
        grasp: the grasp index in the object's grasp catalogue (-1: none).
        width: jaw width, metres.
    """
    where = node_text(node) if parse_node(node) else f"the {node}"
    on = f"on {where}" if parse_node(node) else f"at {where}"
    jaw = f"jaw {1000 * width:.0f} mm"
    g = f"grasp {grasp}" if grasp >= 0 else "its grasp"
    if kind == "home":
        return "home"
    if kind == "pregrasp":
        return f"approach {obj} {on}, open ({jaw}) for {g}"
    if kind == "grasp":
        return f"grasp {obj} at {g} ({jaw})"
    if kind == "lift":
        return f"lift {obj} from {where}"
    if kind == "lower":
        return f"lower {obj} to {where}"
    if kind == "place":
        return f"place {obj} {on}"
    if kind == "release":
        return f"release {obj} {on}, open ({jaw})"
    if kind == "hold":
        return f"hold {obj} at the goal ({g})"
    if kind == "use":
        return f"use {obj} at the goal"
    return f"{kind} {obj} {on}"
