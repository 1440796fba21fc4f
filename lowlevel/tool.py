"""Tool geometry mounted on a robot's flange: rigid or jaw-sliding parts and the TCP pose.

A tool mounted on a flange frame (e.g. a parallel gripper on the UR5's ``tool0``) is given as
generic geometry, a :class:`Tool`; the low-level tier does not know it is a gripper. A tool
part may slide with the jaw width (``ToolPart.jaw_sign`` ``±1``: translated by
``jaw_sign * width / 2`` along ``Tool.jaw_axis``, a flange-frame direction), so that a tool
gripper's fingers are posed, and collision-checked, at the width passed with each
configuration. :meth:`lowlevel.robot.Robot.from_urdf` mounts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError

__all__ = ["DEFAULT_FINGER_SPEED", "Tool", "ToolPart"]


#: Default finger speed of a tool gripper, m/s per finger (the jaw width changes twice as
#: fast): the Robotiq 2F-85 closes its 85 mm stroke at 20 to 150 mm/s, i.e. at most 75 mm/s
#: per finger. URDF jaw joints (the Panda's: 0.2 m/s) carry their own limit.
DEFAULT_FINGER_SPEED = 0.075


@dataclass(frozen=True)
class ToolPart:
    """One rigid part of a tool: a triangle mesh posed in the flange frame.

    Attributes:
        name: unique part name (reported in collisions).
        vertices: ``(n, 3)`` float, metres, in the part frame.
        faces: ``(m, 3)`` int.
        T_flange_part: ``(4, 4)`` float, the part frame in the flange frame at jaw width 0.
        jaw_sign: ``0`` for a part rigid with the flange; ``+1`` / ``-1`` for a part that
            translates by ``jaw_sign * width / 2`` (metres) along the tool's ``jaw_axis``.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    T_flange_part: np.ndarray
    jaw_sign: int = 0

    def __post_init__(self) -> None:
        if self.jaw_sign not in (-1, 0, 1):
            raise InputError(f"tool part {self.name!r}: jaw_sign must be -1, 0 or +1")
        v = np.array(self.vertices, dtype=np.float64)
        f = np.array(self.faces, dtype=np.int64)
        T = np.array(self.T_flange_part, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
            raise InputError(f"tool part {self.name!r}: vertices must be (n>=4, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise InputError(f"tool part {self.name!r}: faces must be (m, 3), got {f.shape}")
        if T.shape != (4, 4):
            raise InputError(f"tool part {self.name!r}: T_flange_part must be 4x4")
        for a in (v, f, T):
            a.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "T_flange_part", T)


@dataclass(frozen=True)
class Tool:
    """A rigid tool on a flange frame: collision parts plus the TCP pose.

    Attributes:
        parts: the collision parts.
        T_flange_tcp: ``(4, 4)`` float, the TCP in the flange frame.
        flange_frame: name of the URDF frame the tool is mounted on.
        jaw_axis: ``(3,)`` unit direction in the flange frame along which parts with
            ``jaw_sign != 0`` slide; default: the TCP's ``y`` axis (the project's jaw axis).
        width_limits: ``(min, max)`` jaw width, metres, when the tool has sliding parts and
            the URDF has no jaw joints; widths are clipped to it.
        finger_speed: m/s, the largest speed of one sliding part (a finger) along the jaw
            axis, i.e. half the jaw width's rate; default :data:`DEFAULT_FINGER_SPEED`.
    """

    parts: tuple[ToolPart, ...]
    T_flange_tcp: np.ndarray
    flange_frame: str = "tool0"
    jaw_axis: np.ndarray | None = None
    width_limits: tuple[float, float] = (0.0, 0.0)
    finger_speed: float = DEFAULT_FINGER_SPEED

    def __post_init__(self) -> None:
        parts = tuple(p if isinstance(p, ToolPart) else ToolPart(*p) for p in self.parts)
        T = np.array(self.T_flange_tcp, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError("tool T_flange_tcp must be a 4x4 matrix")
        T.setflags(write=False)
        axis = T[:3, 1] if self.jaw_axis is None else np.array(self.jaw_axis, dtype=np.float64)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
            raise InputError("tool jaw_axis must be a non-zero 3-vector")
        axis = axis / np.linalg.norm(axis)
        axis.setflags(write=False)
        lo, hi = (float(x) for x in self.width_limits)
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo <= hi):
            raise InputError(f"tool width_limits must be 0 <= min <= max, got {(lo, hi)}")
        object.__setattr__(self, "jaw_axis", axis)
        object.__setattr__(self, "width_limits", (lo, hi))
        fs = float(self.finger_speed)
        if not np.isfinite(fs) or fs <= 0.0:
            raise InputError(f"tool finger_speed must be a positive speed, got {self.finger_speed}")
        object.__setattr__(self, "finger_speed", fs)
        names = [p.name for p in parts]
        if len(set(names)) != len(names):
            raise InputError(f"tool part names must be unique, got {names}")
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "T_flange_tcp", T)
