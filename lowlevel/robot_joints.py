"""A robot's joints beyond the arm: the jaw joints, the jaw width's limits and speed.

The **jaw joints** are every movable prismatic joint that is not an arm joint (the Panda's
two finger joints); one jaw width ``w`` drives them all, each at ``w / 2`` clipped to its
limits. Without jaw joints a tool with sliding parts carries the width limits and the finger
speed. :class:`lowlevel.robot.Robot` uses these when it is built.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, TypeGuard

import numpy as np

from lowlevel.tool import DEFAULT_FINGER_SPEED, Tool

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["as_slice", "jaw_finger_speed", "jaw_joint_ids", "jaw_width_limits"]


def jaw_joint_ids(model: pin.Model, arm_ids: Sequence[int]) -> tuple[int, ...]:
    """The pinocchio joints driven by the jaw width: 1-dof prismatic joints not in ``arm_ids``."""
    jaw: list[int] = []
    for j in range(1, model.njoints):
        if j in arm_ids:
            continue
        S = np.array(model.joints[j].createData().S, dtype=np.float64).reshape(-1)
        if model.joints[j].nq == 1 and S.size == 6 and np.linalg.norm(S[:3]) > 0.5:
            jaw.append(j)
    return tuple(jaw)


def _has_sliding_parts(tool: Tool | None) -> TypeGuard[Tool]:
    return tool is not None and any(p.jaw_sign for p in tool.parts)


def jaw_width_limits(
    model: pin.Model, jaw_ids: Sequence[int], tool: Tool | None
) -> tuple[float, float]:
    """``(min, max)`` jaw width, metres: twice the jaw joints' common range, else the tool's
    ``width_limits`` when it has sliding parts, else ``(0, 0)``."""
    if jaw_ids:
        iq = [model.joints[j].idx_q for j in jaw_ids]
        lo = float(np.max(model.lowerPositionLimit[iq]))
        hi = float(np.min(model.upperPositionLimit[iq]))
        return (2.0 * lo, 2.0 * hi)
    if _has_sliding_parts(tool):
        return tool.width_limits
    return (0.0, 0.0)


def jaw_finger_speed(model: pin.Model, jaw_ids: Sequence[int], tool: Tool | None) -> float | None:
    """m/s, the speed limit of one finger: the smallest URDF velocity limit of the jaw joints
    (:data:`lowlevel.tool.DEFAULT_FINGER_SPEED` when it is not a positive number), else the
    tool's ``finger_speed`` when it has sliding parts, else ``None`` (no moving jaw)."""
    if jaw_ids:
        iv = [model.joints[j].idx_v for j in jaw_ids]
        limit = float(np.min(model.velocityLimit[iv]))
        return limit if np.isfinite(limit) and limit > 0.0 else DEFAULT_FINGER_SPEED
    if _has_sliding_parts(tool):
        return float(tool.finger_speed)
    return None


def as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` ``(k,)`` int as a slice when it is a run of consecutive indices (cheaper)."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx
