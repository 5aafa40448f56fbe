"""Tests of geometry.transforms: validation, inverse and pose round trips, composition."""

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
