"""Tests of geometry.quaternions: round trips, sign invariance, continuity, agreement with scipy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from geometry import quaternions as Q


def random_quaternions(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_check_quaternions_normalises_and_rejects() -> None:
    q = Q.check_quaternions([[2e-4 + 1.0, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(q, [[1.0, 0.0, 0.0, 0.0]], atol=0)
    with pytest.raises(ValueError, match=r"got \(3,\)"):
        Q.check_quaternions([1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="NaN or inf"):
        Q.check_quaternions([np.nan, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="not unit length"):
        Q.check_quaternions([1.1, 0.0, 0.0, 0.0])


def test_product_matches_scipy_and_known_values() -> None:
    # i * j = k, j * i = -k
    np.testing.assert_array_equal(Q.multiply([0, 1, 0, 0], [0, 0, 1, 0]), [0, 0, 0, 1])
    np.testing.assert_array_equal(Q.multiply([0, 0, 1, 0], [0, 1, 0, 0]), [0, 0, 0, -1])
    a, b = random_quaternions(50, 1), random_quaternions(50, 2)
    ref = (Rotation.from_quat(a, scalar_first=True) * Rotation.from_quat(b, scalar_first=True)).as_quat(
        scalar_first=True
    )
    got = Q.multiply(a, b)
    # same rotation: equal up to the sign of the whole quaternion
    np.testing.assert_allclose(np.abs(np.sum(got * ref, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(Q.multiply(a, Q.conjugate(a)), np.tile([1.0, 0, 0, 0], (50, 1)), atol=1e-15)


def test_log_exp_round_trip_and_known_value() -> None:
    # 90 degrees about z
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(Q.log(q), [0.0, 0.0, np.pi / 2], atol=1e-15)
    u = np.random.default_rng(3).uniform(-1.0, 1.0, size=(200, 3))
    u *= (np.random.default_rng(4).uniform(0.0, np.pi * 0.999, size=200) / np.linalg.norm(u, axis=1))[:, None]
    np.testing.assert_allclose(Q.log(Q.exp(u)), u, atol=1e-12)
    q = random_quaternions(200, 5)
    back = Q.exp(Q.log(q))
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    # tiny angles use the series branch
    tiny = np.array([[1e-10, -2e-10, 3e-10]])
    np.testing.assert_allclose(Q.log(Q.exp(tiny)), tiny, rtol=1e-9)


def test_log_exp_at_base_point_round_trip() -> None:
    q_ref = random_quaternions(1, 6)[0]
    q = random_quaternions(100, 7)
    u = Q.log_at(q_ref, q)
    back = Q.exp_at(q_ref, u)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(Q.log_at(q_ref, q_ref), [0.0, 0.0, 0.0], atol=1e-15)
    # the tangent norm is the geodesic angle to the base point
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), Q.angle_between(q_ref, q), atol=1e-12)


def test_antipodal_invariance() -> None:
    a, b = random_quaternions(100, 8), random_quaternions(100, 9)
    np.testing.assert_allclose(Q.log(-a), Q.log(a), atol=1e-15)
    np.testing.assert_allclose(Q.log_at(-a, b), Q.log_at(a, b), atol=1e-12)
    np.testing.assert_allclose(Q.log_at(a, -b), Q.log_at(a, b), atol=1e-12)
    np.testing.assert_allclose(Q.angle_between(a, -b), Q.angle_between(a, b), atol=1e-15)
    np.testing.assert_allclose(Q.pairwise_angle(a, -b), Q.pairwise_angle(a, b), atol=0)
    np.testing.assert_allclose(Q.mean(-a), Q.mean(a), atol=1e-12)
    np.testing.assert_allclose(Q.matrix_from_quaternion(-a), Q.matrix_from_quaternion(a), atol=1e-15)


def test_angle_between_known_values() -> None:
    q = np.array([np.cos(0.3), np.sin(0.3), 0.0, 0.0])  # 0.6 rad about x
    assert Q.angle_between([1.0, 0, 0, 0], q) == pytest.approx(0.6, abs=1e-15)
    # 180 degrees: w = 0, either sign
    flip = np.array([0.0, 0.0, 1.0, 0.0])
    assert Q.angle_between([1.0, 0, 0, 0], flip) == pytest.approx(np.pi, abs=1e-15)
    assert Q.angle_between(flip, -flip) == 0.0


def test_pairwise_angle_matches_angle_between() -> None:
    a, b = random_quaternions(7, 10), random_quaternions(5, 11)
    expected = Q.angle_between(a[:, None, :], b[None, :, :])
    np.testing.assert_allclose(Q.pairwise_angle(a, b), expected, atol=1e-7)
    out = np.empty((7, 5))
    assert Q.pairwise_angle(a, b, out=out) is out
    with pytest.raises(ValueError, match=r"\(7, 3\)"):
        Q.pairwise_angle(a[:, :3], b)


def test_slerp_end_points_and_constant_speed() -> None:
    q0 = Q.exp([0.1, -0.2, 0.3])
    q1 = Q.exp([-0.4, 0.5, 0.2])
    s = np.linspace(0.0, 1.0, 11)
    path = Q.slerp(q0, q1, s)
    np.testing.assert_allclose(path[0], q0, atol=1e-15)
    np.testing.assert_allclose(path[-1], q1, atol=1e-12)
    steps = Q.angle_between(path[:-1], path[1:])
    np.testing.assert_allclose(steps, Q.angle_between(q0, q1) / 10, atol=1e-12)
    # the sign of the end point does not change the path
    np.testing.assert_allclose(Q.slerp(q0, -q1, s), path, atol=1e-12)


def test_make_continuous_near_w_zero() -> None:
    # a rotation about z sweeping through 180 degrees: w crosses 0 and log's w >= 0 rule flips the sign
    angles = np.linspace(np.pi - 0.3, np.pi + 0.3, 61)
    q = np.stack([np.cos(angles / 2), np.zeros(61), np.zeros(61), np.sin(angles / 2)], axis=1)
    canonical = np.where(q[:, :1] < 0, -q, q)
    jumps = np.linalg.norm(np.diff(canonical, axis=0), axis=1)
    assert np.sum(jumps > 1.0) == 1  # the canonical sign makes one jump of ~2 in R^4
    cont = Q.make_continuous(canonical)
    np.testing.assert_allclose(np.abs(cont), np.abs(q), atol=1e-15)
    assert np.all(np.sum(cont[1:] * cont[:-1], axis=1) > 0)
    assert np.max(np.linalg.norm(np.diff(cont, axis=0), axis=1)) < 0.01
    with pytest.raises(ValueError, match=r"got \(4,\)"):
        Q.make_continuous(q[0])


def test_align_to_picks_hemisphere() -> None:
    q = random_quaternions(50, 12)
    ref = random_quaternions(1, 13)[0]
    aligned = Q.align_to(q, ref)
    assert np.all(aligned @ ref >= 0)
    np.testing.assert_allclose(np.abs(aligned), np.abs(q), atol=0)


def test_matrix_round_trip_and_rotate() -> None:
    q = random_quaternions(30, 14)
    back = Q.quaternion_from_matrix(Q.matrix_from_quaternion(q))
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    assert np.all(back[:, 0] >= 0)
    v = np.random.default_rng(15).normal(size=(30, 3))
    np.testing.assert_allclose(Q.rotate(q, v), np.einsum("nij,nj->ni", Q.matrix_from_quaternion(q), v), atol=1e-12)


def test_mean_of_symmetric_set() -> None:
    # +-0.2 rad about x around a base rotation average to the base rotation
    base = Q.exp([0.0, 0.0, 1.0])
    pair = Q.exp_at(base, [[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0]])
    np.testing.assert_allclose(Q.angle_between(Q.mean(pair * np.array([[1.0], [-1.0]])), base), 0.0, atol=1e-7)
