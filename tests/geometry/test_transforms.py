"""Tests of geometry.transforms: validation, inverse and pose round trips, composition, frames, rpy, errors."""

from __future__ import annotations

import numpy as np
import pytest

from geometry import quaternions as Q
from geometry import transforms as T


def random_transform(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    return T.transform_from_pose(rng.normal(size=3), q / np.linalg.norm(q))


def test_check_transform_rejects_bad_matrices() -> None:
    with pytest.raises(ValueError, match=r"4x4 homogeneous transform, got shape \(3, 3\)"):
        T.check_transform(np.eye(3))
    bad = np.eye(4)
    bad[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        T.check_transform(bad)
    with pytest.raises(ValueError, match="not orthonormal"):
        T.check_transform(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="determinant -1"):
        T.check_transform(np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        T.check_transform(np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match=r"\(n, 4, 4\), got \(4, 4\)"):
        T.check_transforms(np.eye(4))


def test_inverse_round_trip_and_composition() -> None:
    a, b = random_transform(1), random_transform(2)
    np.testing.assert_allclose(T.invert_transform(a) @ a, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(T.invert_transform(T.invert_transform(a)), a, atol=1e-12)
    # inv(A B) = inv(B) inv(A)
    np.testing.assert_allclose(T.invert_transform(a @ b), T.invert_transform(b) @ T.invert_transform(a), atol=1e-12)
    stack = np.stack([a, b])
    np.testing.assert_allclose(T.invert_transform(stack)[1], T.invert_transform(b), atol=1e-15)


def test_pose_round_trip_and_points() -> None:
    a = random_transform(3)
    p, q = T.pose_from_transform(a)
    assert q[0] >= 0
    np.testing.assert_allclose(T.transform_from_pose(p, q), a, atol=1e-12)
    np.testing.assert_allclose(T.transform_from_pose(p, -q), a, atol=1e-12)
    pts = np.random.default_rng(4).normal(size=(10, 3))
    homo = np.concatenate([pts, np.ones((10, 1))], axis=1) @ a.T
    np.testing.assert_allclose(T.transform_points(a, pts), homo[:, :3], atol=1e-12)
    np.testing.assert_allclose(T.transform_points(a, pts), Q.rotate(q, pts) + p, atol=1e-12)


def test_known_transform() -> None:
    # T_a_b: frame b sits at (1, 2, 3) in a, turned 90 degrees about z; b's x axis is a's y axis
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    T_ab = T.transform_from_pose([1.0, 2.0, 3.0], q)
    np.testing.assert_allclose(T.transform_points(T_ab, [1.0, 0.0, 0.0]), [1.0, 3.0, 3.0], atol=1e-15)
    assert T.yaw_of(T_ab) == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(T.rotation_about_z(np.pi / 2), T_ab[:3, :3], atol=1e-15)
    np.testing.assert_allclose(T.rotation_about_axis([0, 0, 2.0], np.pi / 2), T_ab[:3, :3], atol=1e-15)


def test_angles() -> None:
    np.testing.assert_allclose(T.wrap_angle([np.pi, -np.pi, 3 * np.pi / 2]), [-np.pi, -np.pi, -np.pi / 2])
    np.testing.assert_allclose(T.wrap_angle(0.75 * np.pi, period=np.pi), -0.25 * np.pi)
    r = T.rotation_about_axis([1.0, 0.0, 0.0], 0.3)
    assert T.rotation_error_deg(np.eye(3), r) == pytest.approx(np.degrees(0.3))


def test_transform_error_of_a_known_offset() -> None:
    # b is a turned 90 degrees about z and shifted by (3, 4, 0) mm
    T_a = T.transform_from(np.eye(3), [0.1, 0.2, 0.3])
    T_b = T.transform_from(T.rotation_about_z(np.pi / 2), [0.103, 0.204, 0.3])
    rot, trans = T.transform_error(T_a, T_b)
    assert rot == pytest.approx(90.0, abs=1e-12)
    assert trans == pytest.approx(5.0, abs=1e-12)
    assert T.transform_error(T_b, T_b) == (0.0, 0.0)


def test_transform_errors_of_stacks_match_each_pair() -> None:
    a = np.stack([random_transform(s) for s in range(5)])
    b = np.stack([random_transform(s) for s in range(5, 10)])
    rot, trans = T.transform_errors(a, b)
    assert rot.shape == trans.shape == (5,)
    for i in range(5):
        assert (rot[i], trans[i]) == T.transform_error(a[i], b[i])
    with pytest.raises(ValueError, match=r"\(n, 4, 4\), got \(5, 4, 4\) and \(4, 4\)"):
        T.transform_errors(a, b[0])


AXIS_PAIRS = ["xy", "yz", "zx", "yx", "zy", "xz"]


@pytest.mark.parametrize("axes", AXIS_PAIRS)
def test_frame_from_axes_of_basis_vectors_is_the_identity(axes: str) -> None:
    i, j = "xyz".index(axes[0]), "xyz".index(axes[1])
    e = np.eye(3)
    # the primary's length and the hint's component along it do not matter
    R = T.frame_from_axes(2.0 * e[i], e[j] + 0.75 * e[i], axes)
    np.testing.assert_array_equal(R, np.eye(3))


def test_frame_from_axes_known_grasp_frame() -> None:
    # y across (1, 1, 0), z straight down: x = y cross z = (-1, 1, 0) / sqrt 2
    R = T.frame_from_axes([1.0, 1.0, 0.0], [0.0, 0.0, -1.0], "yz")
    h = np.sqrt(0.5)
    np.testing.assert_allclose(R, [[-h, h, 0.0], [h, h, 0.0], [0.0, 0.0, -1.0]], atol=1e-15)


@pytest.mark.parametrize("axes", AXIS_PAIRS)
def test_frame_from_axes_properties(axes: str) -> None:
    rng = np.random.default_rng(7)
    i, j = "xyz".index(axes[0]), "xyz".index(axes[1])
    for _ in range(20):
        p, h = rng.normal(size=3), rng.normal(size=3)
        R = T.frame_from_axes(p, h, axes)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
        # the primary axis is exact, the hinted one is the hint's part perpendicular to it
        np.testing.assert_array_equal(R[:, i], p / np.linalg.norm(p))
        g = h - (h @ R[:, i]) * R[:, i]
        np.testing.assert_allclose(R[:, j], g / np.linalg.norm(g), atol=1e-14)


def test_frame_from_axes_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="parallel"):
        T.frame_from_axes([0.0, 0.0, 1.0], [0.0, 0.0, -3.0])
    with pytest.raises(ValueError, match="parallel"):
        T.frame_from_axes([1.0, 0.0, 0.0], [1.0, 1e-7, 0.0], tol=1e-6)
    with pytest.raises(ValueError, match="two different letters"):
        T.frame_from_axes([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], "zz")
    with pytest.raises(ValueError, match="zero vector"):
        T.frame_from_axes([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"3-vector, got shape \(2,\)"):
        T.frame_from_axes([0.0, 1.0], [1.0, 0.0, 0.0])


def test_rotation_between_known_and_random_vectors() -> None:
    np.testing.assert_allclose(
        T.rotation_between([2.0, 0.0, 0.0], [0.0, 0.5, 0.0]), T.rotation_about_z(np.pi / 2), atol=1e-15
    )
    rng = np.random.default_rng(8)
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        R = T.rotation_between(a, b)
        np.testing.assert_allclose(R @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-14)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        # smallest: the turn is the angle between the vectors
        cos = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
        assert T.rotation_error_deg(np.eye(3), R) == pytest.approx(np.degrees(np.arccos(cos)), abs=1e-6)


@pytest.mark.parametrize("a", [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.3, -0.2, 0.9], [0.0, 2.0, 0.0]])
def test_rotation_between_parallel_and_antiparallel(a: list[float]) -> None:
    v = np.asarray(a)
    np.testing.assert_array_equal(T.rotation_between(v, 3.0 * v), np.eye(3))
    R = T.rotation_between(v, -v)
    np.testing.assert_allclose(R @ v, -v, atol=1e-15)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-15)
    assert T.rotation_error_deg(np.eye(3), R) == pytest.approx(180.0)
    with pytest.raises(ValueError, match="zero vector"):
        T.rotation_between(v, [0.0, 0.0, 0.0])


def test_orthonormalize() -> None:
    # a reflection goes to the nearest proper rotation: flip the smallest singular direction
    np.testing.assert_allclose(T.orthonormalize(np.diag([3.0, 2.0, -1.0])), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(T.orthonormalize(np.diag([2.0, 3.0, 4.0])), np.eye(3), atol=1e-15)
    rng = np.random.default_rng(9)
    R0 = random_transform(10)[:3, :3]
    R = T.orthonormalize(R0 + 1e-4 * rng.normal(size=(3, 3)))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    assert T.rotation_error_deg(R0, R) < 0.02
    np.testing.assert_allclose(T.orthonormalize(R0), R0, atol=1e-15)
    stack = T.orthonormalize(np.stack([R0, np.diag([3.0, 2.0, -1.0])]))
    np.testing.assert_allclose(stack[1], np.eye(3), atol=1e-15)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\), got \(4, 4\)"):
        T.orthonormalize(np.eye(4))


def test_rpy_known_values_follow_urdf() -> None:
    # R = Rz(yaw) Ry(pitch) Rx(roll): roll first, about the fixed x axis
    roll, pitch, yaw = 0.1, -0.4, 2.5
    Rx, Ry = T.rotation_about_axis([1.0, 0.0, 0.0], roll), T.rotation_about_axis([0.0, 1.0, 0.0], pitch)
    np.testing.assert_allclose(T.matrix_from_rpy([roll, pitch, yaw]), T.rotation_about_z(yaw) @ Ry @ Rx, atol=1e-15)
    # a quarter roll turns y into z
    np.testing.assert_allclose(T.matrix_from_rpy([np.pi / 2, 0.0, 0.0]) @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(T.matrix_from_rpy([0.0, 0.0, np.pi / 2]), T.rotation_about_z(np.pi / 2), atol=1e-15)


def test_rpy_round_trip() -> None:
    rng = np.random.default_rng(11)
    rpy = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], (30, 3))
    R = T.matrix_from_rpy(rpy)
    assert R.shape == (30, 3, 3)
    np.testing.assert_allclose(T.rpy_from_matrix(R), rpy, atol=1e-12)
    np.testing.assert_allclose(T.matrix_from_rpy(T.rpy_from_matrix(R[0])), R[0], atol=1e-14)
    # gimbal lock: only roll - yaw is defined at pitch = +pi/2, the matrix still round-trips
    locked = T.matrix_from_rpy([0.3, np.pi / 2, 0.2])
    with pytest.warns(UserWarning, match="Gimbal lock"):
        back = T.rpy_from_matrix(locked)
    np.testing.assert_allclose(T.matrix_from_rpy(back), locked, atol=1e-12)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\) \(roll, pitch, yaw\), got \(2,\)"):
        T.matrix_from_rpy([0.0, 1.0])


def test_rotated_std() -> None:
    # a quarter turn about z swaps x and y; the variances add through a general rotation
    np.testing.assert_allclose(T.rotated_std(T.rotation_about_z(np.pi / 2), [1.0, 2.0, 3.0]), [2.0, 1.0, 3.0])
    R = T.rotation_about_axis([1.0, 0.0, 0.0], np.pi / 4)
    np.testing.assert_allclose(T.rotated_std(R, [0.0, 2.0, 2.0]), [0.0, 2.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(T.rotated_std(R, [0.0, 2.0, 0.0]), [0.0, np.sqrt(2.0), np.sqrt(2.0)])
    # an infinite std reaches only the axes it is rotated into, and nothing is NaN
    with np.errstate(all="raise"):
        np.testing.assert_array_equal(T.rotated_std(np.eye(3), [1.0, np.inf, 3.0]), [1.0, np.inf, 3.0])
        np.testing.assert_array_equal(T.rotated_std(R, [1.0, np.inf, 3.0]), [1.0, np.inf, np.inf])
