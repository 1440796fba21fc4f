"""Rigid transforms: a frozen :class:`Pose` and batched helpers over ``(n, 4, 4)`` arrays.

Conventions
-----------
* Homogeneous 4x4 matrices, row-major, translation in metres, angles in radians.
* ``T_a_b`` maps coordinates expressed in frame ``b`` to frame ``a``; composition reads
  left to right: ``T_world_tcp = T_world_object @ T_object_tcp``.
* Roll-pitch-yaw is the extrinsic X-Y-Z convention: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``.
* Rotation vectors (:func:`so3_log`, :func:`so3_exp`): axis times angle, the angle in
  ``[0, pi]``; pose errors and straight-segment pose interpolation are built on them.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError

__all__ = [
    "Pose",
    "compose",
    "invert",
    "transform_points",
    "transform_vectors",
    "rotation_about_axis",
    "rpy_to_matrix",
    "matrix_to_rpy",
    "rotation_angle",
    "make_transform",
    "is_rigid",
    "look_rotation",
    "so3_log",
    "so3_exp",
    "pose_error",
    "interpolate_poses",
]


def _as_array(matrix: object) -> np.ndarray:
    arr = np.array(matrix, dtype=np.float64)
    if arr.shape != (4, 4):
        raise InputError(f"a pose must be a 4x4 matrix, got shape {arr.shape}")
    return arr


def is_rigid(T: np.ndarray, atol: float = 1e-6) -> np.ndarray:
    """Whether ``T`` (``(..., 4, 4)`` float) is a proper rigid transform.

    Returns a bool array of shape ``T.shape[:-2]``.
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    eye = np.eye(3)
    ortho = np.all(np.abs(np.swapaxes(R, -1, -2) @ R - eye) < atol, axis=(-1, -2))
    det = np.abs(np.linalg.det(R) - 1.0) < atol
    last = np.all(np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])) < atol, axis=-1)
    finite = np.all(np.isfinite(T), axis=(-1, -2))
    return ortho & det & last & finite


def make_transform(
    rotation: np.ndarray | None = None, translation: Sequence[float] | np.ndarray | None = None
) -> np.ndarray:
    """Build ``(..., 4, 4)`` transforms from ``(..., 3, 3)`` rotations and ``(..., 3)`` translations."""
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    t = np.zeros(3) if translation is None else np.asarray(translation, dtype=np.float64)
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros((*batch, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def compose(*transforms: np.ndarray) -> np.ndarray:
    """Compose transforms left to right with broadcasting: ``compose(A, B, C) = A @ B @ C``.

    Each argument is ``(4, 4)`` or ``(n, 4, 4)`` float.
    """
    if not transforms:
        return np.eye(4)
    out = np.asarray(transforms[0], dtype=np.float64)
    for T in transforms[1:]:
        out = np.matmul(out, np.asarray(T, dtype=np.float64))
    return out


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)`` float, using ``R^T`` (no general inverse)."""
    T = np.asarray(T, dtype=np.float64)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = R_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", R_t, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` (``(4, 4)`` or ``(n, 4, 4)``) to points ``(m, 3)``.

    Returns ``(m, 3)`` for a single transform, ``(n, m, 3)`` for a batch.
    """
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return np.einsum("...ij,mj->...mi", T[..., :3, :3], p) + T[..., None, :3, 3]


def transform_vectors(T: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate direction vectors ``(m, 3)`` by ``T`` (translation ignored)."""
    T = np.asarray(T, dtype=np.float64)
    return np.einsum("...ij,mj->...mi", T[..., :3, :3], np.asarray(vectors, dtype=np.float64))


def rotation_about_axis(axis: Sequence[float], angle: float | np.ndarray) -> np.ndarray:
    """Rodrigues rotation(s) about a unit ``axis`` (3,) by ``angle`` (scalar or ``(n,)``) radians.

    Returns ``(3, 3)`` or ``(n, 3, 3)`` float.
    """
    a = np.asarray(axis, dtype=np.float64)
    norm = np.linalg.norm(a)
    if norm < 1e-12:
        raise InputError("rotation axis must be non-zero")
    a = a / norm
    theta = np.asarray(angle, dtype=np.float64)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    s = np.sin(theta)[..., None, None]
    c = np.cos(theta)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``(3, 3)`` rotation ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    return (
        rotation_about_axis((0, 0, 1), yaw)
        @ rotation_about_axis((0, 1, 0), pitch)
        @ rotation_about_axis((1, 0, 0), roll)
    )


def matrix_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`rpy_to_matrix` (roll, pitch, yaw) in radians."""
    R = np.asarray(R, dtype=np.float64)
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    if abs(np.cos(pitch)) > 1e-9:
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = float(np.arctan2(-R[0, 1], R[1, 1]))
    return roll, pitch, yaw


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) between rotations ``(..., 3, 3)``."""
    R = np.swapaxes(np.asarray(R_a), -1, -2) @ np.asarray(R_b)
    tr = np.trace(R, axis1=-2, axis2=-1)
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def look_rotation(z_axis: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` whose z column is ``z_axis`` and whose y column is the part of
    ``y_hint`` orthogonal to it (both ``(..., 3)``)."""
    z = np.asarray(z_axis, dtype=np.float64)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.asarray(y_hint, dtype=np.float64)
    y = y - np.sum(y * z, axis=-1, keepdims=True) * z
    y = y / np.linalg.norm(y, axis=-1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


# --------------------------------------------------------------------------------------------
# SO(3) logarithm and exponential, pose errors and interpolation
# --------------------------------------------------------------------------------------------
def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of rotations ``(..., 3, 3)`` (angle in [0, pi])."""
    R = np.asarray(R, dtype=np.float64)
    w = 0.5 * np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    s = np.linalg.norm(w, axis=-1)
    c = 0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0)
    theta = np.arctan2(s, c)
    small = s < 1e-9
    factor = np.where(small, 1.0 + theta * theta / 6.0, theta / np.where(small, 1.0, s))
    out = w * factor[..., None]
    near_pi = c < -0.99
    if np.any(near_pi):
        Rn = R[near_pi]
        cn = c[near_pi][:, None, None]
        # symmetric part: (R + R^T) / 2 = cos(t) I + (1 - cos(t)) a a^T, exact for the axis
        B = (0.5 * (Rn + np.swapaxes(Rn, -1, -2)) - cn * np.eye(3)) / (1.0 - cn)
        k = np.argmax(np.diagonal(B, axis1=-2, axis2=-1), axis=-1)
        col = np.take_along_axis(B, k[:, None, None].repeat(3, axis=1), axis=2)[..., 0]
        axis = col / np.linalg.norm(col, axis=-1, keepdims=True)
        wn = w[near_pi]
        sign = np.where(np.sum(axis * wn, axis=-1) < 0, -1.0, 1.0)
        out[near_pi] = axis * (sign * theta[near_pi])[:, None]
    return out


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotations ``(..., 3, 3)`` of rotation vectors ``(..., 3)`` (Rodrigues)."""
    w = np.asarray(w, dtype=np.float64)
    theta = np.linalg.norm(w, axis=-1)
    small = theta < 1e-9
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(theta) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(theta)) / (safe * safe))
    K = np.zeros((*w.shape[:-1], 3, 3))
    K[..., 0, 1] = -w[..., 2]
    K[..., 0, 2] = w[..., 1]
    K[..., 1, 0] = w[..., 2]
    K[..., 1, 2] = -w[..., 0]
    K[..., 2, 0] = -w[..., 1]
    K[..., 2, 1] = w[..., 0]
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def pose_error(T_target: np.ndarray, T_actual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position error (m) and rotation angle error (rad) between ``(..., 4, 4)`` poses."""
    T_target = np.asarray(T_target, dtype=np.float64)
    T_actual = np.asarray(T_actual, dtype=np.float64)
    dp = np.linalg.norm(T_target[..., :3, 3] - T_actual[..., :3, 3], axis=-1)
    Rerr = T_target[..., :3, :3] @ np.swapaxes(T_actual[..., :3, :3], -1, -2)
    return dp, np.linalg.norm(so3_log(Rerr), axis=-1)


def interpolate_poses(T_a: np.ndarray, T_b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses ``(m, k, 4, 4)`` along straight segments: linear position, geodesic rotation.

    Args:
        T_a, T_b: ``(m, 4, 4)`` float segment ends.
        s: ``(k,)`` float fractions in [0, 1].
    """
    s = np.asarray(s, dtype=np.float64)
    Ra, Rb = T_a[:, :3, :3], T_b[:, :3, :3]
    w = so3_log(np.swapaxes(Ra, -1, -2) @ Rb)  # (m, 3) in the frame of a
    out = np.zeros((len(T_a), len(s), 4, 4))
    out[..., :3, :3] = Ra[:, None] @ so3_exp(w[:, None, :] * s[None, :, None])
    out[..., :3, 3] = (1 - s)[None, :, None] * T_a[:, None, :3, 3] + s[None, :, None] * T_b[
        :, None, :3, 3
    ]
    out[..., 3, 3] = 1.0
    return out


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid transform ``T_a_b`` (4x4, metres) held as a read-only numpy array.

    >>> T_world_object = Pose.from_xyz_rpy([0.4, 0.0, 0.02], [0, 0, np.pi / 2])
    >>> T_world_tcp = T_world_object @ Pose.identity()
    """

    matrix: np.ndarray

    def __post_init__(self) -> None:
        arr = _as_array(self.matrix)
        if not bool(is_rigid(arr, atol=1e-5)):
            raise InputError("a pose must be a rigid transform (orthonormal rotation, det +1)")
        arr.setflags(write=False)
        object.__setattr__(self, "matrix", arr)

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def identity(cls) -> Pose:
        return cls(np.eye(4))

    @classmethod
    def from_rt(
        cls, rotation: np.ndarray | None = None, translation: Sequence[float] | None = None
    ) -> Pose:
        """From a ``(3, 3)`` rotation and a ``(3,)`` translation (metres)."""
        return cls(make_transform(rotation, translation))

    @classmethod
    def from_translation(cls, translation: Sequence[float]) -> Pose:
        return cls(make_transform(None, translation))

    @classmethod
    def from_xyz_rpy(cls, xyz: Sequence[float], rpy: Sequence[float] = (0.0, 0.0, 0.0)) -> Pose:
        """From a position (metres) and roll-pitch-yaw (radians)."""
        return cls(make_transform(rpy_to_matrix(*rpy), xyz))

    @classmethod
    def from_list(cls, rows: Iterable[Iterable[float]]) -> Pose:
        """From a row-major nested list, as written in the JSON outputs."""
        return cls(np.array([list(r) for r in rows], dtype=np.float64))

    # --- access ------------------------------------------------------------------------------
    @property
    def rotation(self) -> np.ndarray:
        """``(3, 3)`` float rotation."""
        return self.matrix[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        """``(3,)`` float translation in metres."""
        return self.matrix[:3, 3]

    def rpy(self) -> tuple[float, float, float]:
        return matrix_to_rpy(self.rotation)

    def to_list(self) -> list[list[float]]:
        """Row-major nested list of floats (JSON friendly)."""
        return [[float(v) for v in row] for row in self.matrix]

    # --- algebra -----------------------------------------------------------------------------
    def __matmul__(self, other: Pose) -> Pose:
        if not isinstance(other, Pose):
            return NotImplemented
        return Pose(self.matrix @ other.matrix)

    def inverse(self) -> Pose:
        return Pose(invert(self.matrix))

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points ``(m, 3)`` or a single point ``(3,)``."""
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 1:
            return transform_points(self.matrix, p[None])[0]
        return transform_points(self.matrix, p)

    def isclose(self, other: Pose, atol_m: float = 1e-6, atol_rad: float = 1e-6) -> bool:
        """Position within ``atol_m`` metres and orientation within ``atol_rad`` radians."""
        dp = float(np.linalg.norm(self.translation - other.translation))
        da = float(rotation_angle(self.rotation, other.rotation))
        return dp <= atol_m and da <= atol_rad

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Pose) and bool(np.array_equal(self.matrix, other.matrix))

    def __hash__(self) -> int:
        return hash(self.matrix.tobytes())

    def __repr__(self) -> str:
        x, y, z = self.translation
        r, p, yw = self.rpy()
        return f"Pose(xyz=[{x:.4f}, {y:.4f}, {z:.4f}], rpy=[{r:.4f}, {p:.4f}, {yw:.4f}])"
