"""Local frames: projection into an object frame and back, covariances into the base frame."""

from __future__ import annotations

import numpy as np
import pytest

from geometry.quaternions import angle_between, exp, exp_at, mean, multiply
from geometry.transforms import invert_transform, transform_from_pose
from learning.demonstrations import Demonstration
from learning.frames import covariance_to_base, demonstration_in_frame, to_base, to_frame
from tests.learning.helpers import object_pose, random_quaternions


def test_to_frame_matches_matrix_product_and_round_trips() -> None:
    T_bo = object_pose(1)
    rng = np.random.default_rng(2)
    p = rng.normal(size=(20, 3))
    q = random_quaternions(20, 3)
    p_loc, q_loc = to_frame(p, q, T_bo)
    for i in range(20):
        # T_object_tcp = inv(T_base_object) T_base_tcp
        expected = invert_transform(T_bo) @ transform_from_pose(p[i], q[i])
        np.testing.assert_allclose(transform_from_pose(p_loc[i], q_loc[i]), expected, atol=1e-12)
    p_back, q_back = to_base(p_loc, q_loc, T_bo)
    np.testing.assert_allclose(p_back, p, atol=1e-12)
    np.testing.assert_allclose(q_back, q, atol=1e-12)  # same signs: the product keeps them


def test_known_projection() -> None:
    # object at (1, 0, 0) turned 90 degrees about z; a TCP at (1, 1, 0) is at (1, 0, 0) in the object frame
    q_bo = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    T_bo = transform_from_pose([1.0, 0.0, 0.0], q_bo)
    p_loc, q_loc = to_frame([[1.0, 1.0, 0.0]], [q_bo], T_bo)
    np.testing.assert_allclose(p_loc, [[1.0, 0.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(q_loc, [[1.0, 0.0, 0.0, 0.0]], atol=1e-15)


def test_projection_keeps_sign_continuity() -> None:
    u = np.linspace(-0.3, 0.3, 50)[:, None] * np.array([[1.0, 0.5, 0.0]])
    q = exp_at([0.0, 0.0, 1.0, 0.0], u)  # near w = 0
    _, q_loc = to_frame(np.zeros((50, 3)), q, object_pose(4))
    assert np.all(np.sum(q_loc[1:] * q_loc[:-1], axis=1) > 0.99)


def test_covariance_to_base_is_exact_for_the_rotation_vector() -> None:
    T_bo = object_pose(5)
    q_bo = multiply([1.0, 0, 0, 0], exp([0, 0, np.arctan2(T_bo[1, 0], T_bo[0, 0])]))
    q_aux = exp([0.3, -0.2, 0.1])
    u = np.array([0.05, 0.02, -0.04])
    # q_base = q_bo q_aux exp(u) = exp(d) q_bo q_aux with d the rotational part of J [0, u]
    rng = np.random.default_rng(6)
    A = rng.normal(size=(6, 6))
    cov = A @ A.T
    out = covariance_to_base(cov, T_bo, q_aux)
    J = np.zeros((6, 6))
    J[:3, :3] = T_bo[:3, :3]
    from geometry.quaternions import matrix_from_quaternion

    J[3:, 3:] = matrix_from_quaternion(multiply(q_bo, q_aux))
    np.testing.assert_allclose(out, J @ cov @ J.T, atol=1e-12)
    d = J[3:, 3:] @ u
    lhs = multiply(multiply(q_bo, q_aux), exp(u))
    rhs = multiply(exp(d), multiply(q_bo, q_aux))
    assert angle_between(lhs, rhs) < 1e-12
    with pytest.raises(ValueError, match=r"\(\.\.\., 6, 6\), got \(3, 3\)"):
        covariance_to_base(np.eye(3), T_bo, q_aux)


def test_demonstration_in_frame() -> None:
    T_bo = object_pose(7)
    T_bp = object_pose(8)
    t = np.linspace(0, 1, 4)
    demo = Demonstration(t, np.ones((4, 3)), np.tile([1.0, 0, 0, 0], (4, 1)), {"object": T_bo, "place": T_bp})
    loc = demonstration_in_frame(demo, "object")
    assert loc.frame == "object"
    np.testing.assert_allclose(loc.frames["object"], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(loc.frames["place"], invert_transform(T_bo) @ T_bp, atol=1e-12)
    assert demonstration_in_frame(demo, "base") is demo
    with pytest.raises(ValueError, match="no frame 'bin' in its metadata .has: object, place"):
        demonstration_in_frame(demo, "bin")


def test_real_place_frame_collapses_final_orientation_spread(dlr_demos: list[Demonstration]) -> None:
    def spread(qs: np.ndarray) -> float:
        return float(np.max(angle_between(qs[:, None, :], qs[None, :, :])))

    base = np.array([d.quaternions[-1] for d in dlr_demos])
    local = np.array([demonstration_in_frame(d, "place").quaternions[-1] for d in dlr_demos])
    # README: about 1.25 rad in the base frame, about 0.05 rad in the place frame
    assert 1.15 < spread(base) < 1.35
    assert spread(local) < 0.07
    assert angle_between(mean(local), [1.0, 0, 0, 0]) < 0.1  # the TCP ends aligned with the place frame
