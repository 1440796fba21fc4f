"""A robot's joints beyond the arm: the jaw joints, the jaw width's limits and speed.

The **jaw joints** are every movable prismatic joint that is not an arm joint (the Panda's
two finger joints); one jaw width ``w`` drives them all, each at ``w / 2`` clipped to its
leader joints' limits, and a jaw joint that mimics another jaw joint at
``multiplier * (w / 2) + offset`` (any non-arm joint mimicking a jaw joint is driven so). A
prismatic joint mimicking a joint that is not a jaw joint is not a jaw joint (it follows its
leader). The width limits and the finger speed come from
the jaw joints that mimic none. Without jaw joints a tool with sliding parts carries the width
limits and the finger speed. :class:`lowlevel.robot.Robot` uses these when it is built.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, TypeGuard

import numpy as np

from lowlevel.tool import DEFAULT_FINGER_SPEED, Tool
from lowlevel.urdf_source import MimicJoint

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = [
    "as_slice",
    "jaw_affine",
    "jaw_finger_speed",
    "jaw_joint_ids",
    "jaw_leader_ids",
    "jaw_width_limits",
]


def _prismatic(model: pin.Model, j: int) -> bool:
    S = np.array(model.joints[j].createData().S, dtype=np.float64).reshape(-1)
    return bool(model.joints[j].nq == 1 and S.size == 6 and np.linalg.norm(S[:3]) > 0.5)


def jaw_joint_ids(
    model: pin.Model,
    arm_ids: Sequence[int],
    mimic_joints: Mapping[str, MimicJoint] | None = None,
) -> tuple[int, ...]:
    """The pinocchio joints driven by the jaw width, in model order: the 1-dof prismatic
    joints not in ``arm_ids`` that mimic no joint (the leaders), and the joints not in
    ``arm_ids`` that mimic a leader."""
    mimic = mimic_joints or {}
    leaders = {
        model.names[j]
        for j in range(1, model.njoints)
        if j not in arm_ids and model.names[j] not in mimic and _prismatic(model, j)
    }
    return tuple(
        j
        for j in range(1, model.njoints)
        if j not in arm_ids
        and (
            model.names[j] in leaders
            or (model.names[j] in mimic and mimic[model.names[j]].leader in leaders)
        )
    )


def jaw_leader_ids(
    model: pin.Model, jaw_ids: Sequence[int], mimic_joints: Mapping[str, MimicJoint] | None
) -> tuple[int, ...]:
    """The jaw joints that mimic no joint (they set the width limits and finger speed)."""
    mimic = mimic_joints or {}
    return tuple(j for j in jaw_ids if model.names[j] not in mimic)


def jaw_affine(
    model: pin.Model, jaw_ids: Sequence[int], mimic_joints: Mapping[str, MimicJoint] | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """``(multiplier (n_jaw,), offset (n_jaw,))``: each jaw joint's value is
    ``multiplier * (w / 2) + offset`` (m); ``None`` when every jaw joint is at ``w / 2``."""
    mimic = mimic_joints or {}
    m = np.ones(len(jaw_ids))
    c = np.zeros(len(jaw_ids))
    for k, j in enumerate(jaw_ids):
        mj = mimic.get(model.names[j])
        if mj is not None:
            m[k], c[k] = mj.multiplier, mj.offset
    if np.all(m == 1.0) and np.all(c == 0.0):
        return None
    return m, c


def _has_sliding_parts(tool: Tool | None) -> TypeGuard[Tool]:
    return tool is not None and any(p.jaw_sign for p in tool.parts)


def jaw_width_limits(
    model: pin.Model, jaw_ids: Sequence[int], tool: Tool | None
) -> tuple[float, float]:
    """``(min, max)`` jaw width, metres: twice the common range of the jaw joints
    ``jaw_ids`` (the leaders, :func:`jaw_leader_ids`), else the tool's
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
    ``jaw_ids`` (the leaders, :func:`jaw_leader_ids`; :data:`lowlevel.tool.DEFAULT_FINGER_SPEED`
    when it is not a positive number), else the tool's ``finger_speed`` when it has sliding
    parts, else ``None`` (no moving jaw)."""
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
