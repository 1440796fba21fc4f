import numpy as np
import pytest

from lowlevel.errors import InputError
from lowlevel.transform import (
    Pose,
    compose,
    invert,
    matrix_to_rpy,
    rotation_about_axis,
    rpy_to_matrix,
    transform_points,
)


def random_poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    R = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = rng.normal(size=(n, 3))
    return T


def test_batch_inverse_matches_numpy_inverse():
    T = random_poses(50)
    np.testing.assert_allclose(invert(T), np.linalg.inv(T), atol=1e-12)
    np.testing.assert_allclose(compose(T, invert(T)), np.tile(np.eye(4), (50, 1, 1)), atol=1e-12)


def test_pose_algebra_and_points():
    A, B = (Pose(T) for T in random_poses(2, seed=3))
    p = np.array([[0.1, -0.2, 0.3], [1.0, 2.0, 3.0]])
    np.testing.assert_allclose((A @ B).apply(p), A.apply(B.apply(p)), atol=1e-12)
    np.testing.assert_allclose((A @ A.inverse()).matrix, np.eye(4), atol=1e-12)
    batch = transform_points(np.stack([A.matrix, B.matrix]), p)
    assert batch.shape == (2, 2, 3)
    np.testing.assert_allclose(batch[1], B.apply(p))
    assert A.isclose(Pose.from_list(A.to_list()))


def test_pose_is_read_only_and_validated():
    P = Pose.from_xyz_rpy([1, 2, 3], [0.1, 0.2, 0.3])
    with pytest.raises(ValueError):
        P.matrix[0, 0] = 5.0
    with pytest.raises(InputError):
        Pose(np.ones((4, 4)))
    with pytest.raises(InputError):
        Pose(np.eye(3))


def test_rpy_roundtrip_and_axis_rotation():
    R = rpy_to_matrix(0.3, -0.5, 1.2)
    np.testing.assert_allclose(matrix_to_rpy(R), (0.3, -0.5, 1.2), atol=1e-12)
    Rz = rotation_about_axis([0, 0, 1], np.pi / 2)
    np.testing.assert_allclose(Rz @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    assert rotation_about_axis([0, 0, 2], np.zeros(7)).shape == (7, 3, 3)
