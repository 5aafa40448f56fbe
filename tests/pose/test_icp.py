"""ICP on the support plane: exact convergence on exact data."""

from __future__ import annotations

import numpy as np

from geometry.camera import intrinsics_from_fov, look_at
from geometry.transforms import invert_transform, rotation_about_z
from pose.clamp_model import clamp_model
from pose.icp import Camera, evaluate_fit, gauss_newton_step, icp, pose_matrix, robust_weights, visible_samples


def _camera() -> Camera:
    T_base_camera = look_at((0.3, 0.4, 0.5), (0.0, 0.0, 0.0))
    return Camera(intrinsics_from_fov(640, 480, 45.0), 640, 480, invert_transform(T_base_camera))


def test_pose_matrix() -> None:
    r = clamp_model().resting[2]
    T = pose_matrix(r, 0.5, np.array([0.1, -0.2]))
    np.testing.assert_allclose(T[:3, :3], rotation_about_z(0.5) @ r.R, atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], [0.1, -0.2, r.z], atol=1e-15)


def test_visibility_keeps_the_near_side() -> None:
    m, cam = clamp_model(), _camera()
    T = pose_matrix(m.resting[0], 0.0, np.zeros(2))
    vis, frac = visible_samples(m, T, cam, None, 0.006)
    assert 0.2 * len(vis) < vis.sum() < 0.6 * len(vis) and frac == 0.0
    bottom = (m.normals[:, 2] < -0.99) & (m.points[:, 2] < 1e-9)  # the peg's end and the base's underside
    assert bottom.sum() > 50 and not np.any(vis & bottom)
    # a depth image that sees the table 5 cm behind the clamp everywhere: all of it is see-through
    far = np.full((480, 640), 10.0)
    assert visible_samples(m, T, cam, far, 0.006)[1] == 1.0


def test_icp_converges_exactly_from_a_perturbed_start() -> None:
    m, cam = clamp_model(), _camera()
    for k in (0, 1, 3):
        r = m.resting[k]
        T_true = pose_matrix(r, 0.8, np.array([0.01, -0.02]))
        vis, _ = visible_samples(m, T_true, cam, None, 0.006)
        pts = m.points[vis] @ T_true[:3, :3].T + T_true[:3, 3]
        fit = icp(pts, m, r, 0.8 + 0.15, np.array([0.014, -0.023]), cam, None, 60, huber=0.0015, trim=1.0)
        assert abs(fit.theta - 0.8) < 1e-6 and np.linalg.norm(fit.t - [0.01, -0.02]) < 1e-7
        assert np.max(fit.distances) < 1e-9 and fit.iterations < 60


def test_gauss_newton_step_recovers_a_small_motion() -> None:
    rng = np.random.default_rng(6)
    q = rng.uniform(-0.02, 0.02, (200, 3))
    n = rng.normal(size=(200, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = q[:, :2].mean(axis=0)
    d_theta, d_t = 1e-4, np.array([2e-5, -1e-5])
    R = rotation_about_z(d_theta)
    p = q.copy()
    p[:, :2] = (q[:, :2] - c) @ R[:2, :2].T + c + d_t
    step, pivot, A, s2 = gauss_newton_step(p, q, n, np.ones(200), 0.1)
    np.testing.assert_allclose(pivot, c, atol=1e-15)
    np.testing.assert_allclose(step, [*d_t, d_theta], rtol=1e-3, atol=1e-9)
    assert A.shape == (3, 3) and 0.0 < s2 < 1e-9  # residual variance before the step: micrometres


def test_robust_weights() -> None:
    d = np.array([0.0005, 0.001, 0.003, 0.006, 0.02])
    np.testing.assert_allclose(robust_weights(d, 0.0015, 1.0), [1.0, 1.0, 0.5, 0.25, 0.075])
    np.testing.assert_allclose(robust_weights(d, 0.0015, 0.8), [1.0, 1.0, 0.5, 0.25, 0.0])


def test_covariance_grows_with_noise() -> None:
    m, cam = clamp_model(), _camera()
    r = m.resting[0]
    T = pose_matrix(r, 0.3, np.zeros(2))
    vis, _ = visible_samples(m, T, cam, None, 0.006)
    pts = m.points[vis] @ T[:3, :3].T
    rng = np.random.default_rng(7)
    fits = [evaluate_fit(pts + rng.normal(0, s, pts.shape), m, r, 0.3, np.zeros(2), cam, None) for s in (1e-4, 1e-3)]
    assert np.all(np.diag(fits[1].covariance) > 10 * np.diag(fits[0].covariance))
