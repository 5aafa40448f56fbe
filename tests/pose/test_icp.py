"""ICP on the support plane: exact convergence on exact data."""

from __future__ import annotations

import numpy as np

from geometry.camera import intrinsics_from_fov, look_at, project
from geometry.transforms import invert_transform, rotation_about_z
from pose.clamp_model import clamp_model
from pose.icp import (
    Camera,
    evaluate_fit,
    gauss_newton_step,
    gauss_newton_steps,
    icp,
    icp_many,
    match,
    nearest_visible,
    pose_matrix,
    quantile,
    robust_weights,
    visible_samples,
    visible_samples_batch,
)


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


def test_gauss_newton_steps_are_the_single_steps_row_by_row() -> None:
    rng = np.random.default_rng(16)
    p = rng.uniform(-0.02, 0.02, (150, 3))
    q = p[None] + rng.normal(0.0, 1e-3, (4, 150, 3))
    n = rng.normal(size=(4, 150, 3))
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    w = robust_weights(np.linalg.norm(p[None] - q, axis=2), 0.0015, 0.9)
    steps, pivots, As, s2s = gauss_newton_steps(p, q, n, w, 0.1)
    for k in range(4):
        step, pivot, A, s2 = gauss_newton_step(p, q[k], n[k], w[k], 0.1)
        np.testing.assert_array_equal(steps[k], step)
        np.testing.assert_array_equal(pivots[k], pivot)
        np.testing.assert_array_equal(As[k], A)
        assert s2s[k] == s2


def test_robust_weights() -> None:
    d = np.array([0.0005, 0.001, 0.003, 0.006, 0.02])
    np.testing.assert_allclose(robust_weights(d, 0.0015, 1.0), [1.0, 1.0, 0.5, 0.25, 0.075])
    np.testing.assert_allclose(robust_weights(d, 0.0015, 0.8), [1.0, 1.0, 0.5, 0.25, 0.0])
    # row by row: each row trimmed at its own quantile
    rows = np.stack([d, d[::-1] * 2.0])
    np.testing.assert_array_equal(robust_weights(rows, 0.0015, 0.8)[1], robust_weights(d[::-1] * 2.0, 0.0015, 0.8))


def test_covariance_grows_with_noise() -> None:
    m, cam = clamp_model(), _camera()
    r = m.resting[0]
    T = pose_matrix(r, 0.3, np.zeros(2))
    vis, _ = visible_samples(m, T, cam, None, 0.006)
    pts = m.points[vis] @ T[:3, :3].T
    rng = np.random.default_rng(7)
    fits = [evaluate_fit(pts + rng.normal(0, s, pts.shape), m, r, 0.3, np.zeros(2), cam, None) for s in (1e-4, 1e-3)]
    assert np.all(np.diag(fits[1].covariance) > 10 * np.diag(fits[0].covariance))


def _random_pose(seed: int) -> tuple[np.ndarray, Camera]:
    """A seeded resting pose, yaw and origin on the plane, seen by a camera looking at it."""
    rng = np.random.default_rng(seed)
    m = clamp_model()
    T = pose_matrix(
        m.resting[int(rng.integers(len(m.resting)))], float(rng.uniform(-np.pi, np.pi)), rng.uniform(-0.02, 0.02, 2)
    )
    eye = (*rng.uniform(-0.5, 0.5, 2), float(rng.uniform(0.3, 0.8)))
    return T, Camera(intrinsics_from_fov(640, 480, 45.0), 640, 480, invert_transform(look_at(eye, (0.0, 0.0, 0.0))))


def test_nearest_visible_is_the_brute_force_nearest_visible_sample() -> None:
    m = clamp_model()
    rng = np.random.default_rng(12)
    for seed in range(4):
        T, cam = _random_pose(seed)
        vis = visible_samples(m, T, cam, None, 0.006)[0] if seed % 2 else rng.random(len(m.points)) < 0.3
        pts = m.points[rng.integers(0, len(m.points), 300)] @ T[:3, :3].T + T[:3, 3] + rng.normal(0, 0.004, (300, 3))
        local = (pts - T[:3, 3]) @ T[:3, :3]
        d_all = np.sqrt(((local[:, None, :] - m.points[None, vis]) ** 2).sum(axis=2))
        j = np.flatnonzero(vis)[np.argmin(d_all, axis=1)]
        dist, k = nearest_visible(m, local, vis)
        np.testing.assert_array_equal(k, j)
        np.testing.assert_array_equal(dist, d_all.min(axis=1))
        q, n, d = match(pts, m, T, vis)
        np.testing.assert_array_equal(d, dist)
        np.testing.assert_allclose(q, m.points[j] @ T[:3, :3].T + T[:3, 3], atol=1e-15)
        np.testing.assert_allclose(n, m.normals[j] @ T[:3, :3].T, atol=1e-15)
        # bounded: the nearest visible sample if it is within the bound, else inf and index m
        dist_b, k_b = nearest_visible(m, local, vis, 0.003)
        near = d_all.min(axis=1) < 0.003
        assert 0 < near.sum() < len(near)
        np.testing.assert_array_equal(k_b[near], j[near])
        assert np.all(np.isinf(dist_b[~near])) and np.all(k_b[~near] == len(m.points))
    # fewer than 3 visible: every sample counts
    none = np.zeros(len(m.points), dtype=bool)
    np.testing.assert_array_equal(nearest_visible(m, m.points[:5] + 1e-4, none)[1], np.arange(5))


def _visible_by_loop(m, T: np.ndarray, cam: Camera, depth: np.ndarray | None, tol: float) -> tuple[np.ndarray, float]:
    """The z-buffer written out sample by sample: what visible_samples must equal."""
    Tc = cam.T_camera_support @ T
    pts = m.points @ Tc[:3, :3].T + Tc[:3, 3]
    nrm = m.normals @ Tc[:3, :3].T
    zmin: dict[tuple[int, int], float] = {}
    pix: dict[int, tuple[int, int]] = {}
    for i in range(len(pts)):
        if float(nrm[i] @ -pts[i]) > 0 and pts[i, 2] > 1e-3:
            u, v = (int(c) for c in np.round(project(pts[i], cam.K)))
            if 0 <= u < cam.width and 0 <= v < cam.height:
                pix[i] = (v, u)
                zmin[(v, u)] = min(zmin.get((v, u), np.inf), float(pts[i, 2]))
    vis = np.zeros(len(pts), dtype=bool)
    for i, key in pix.items():
        vis[i] = pts[i, 2] <= zmin[key] + 0.002
    if not pix:
        return vis, 1.0
    if depth is None:
        return vis, 0.0
    seen = [depth[key] > z + tol for key, z in zmin.items() if depth[key] > 0]
    return vis, float(np.mean(seen)) if seen else 0.0


def test_zbuffer_equals_a_sample_by_sample_loop() -> None:
    m = clamp_model()
    rng = np.random.default_rng(13)
    depth = rng.uniform(0.2, 1.2, (480, 640))
    depth[rng.random((480, 640)) < 0.2] = 0.0
    Ts, cams = zip(*(_random_pose(seed) for seed in range(6)))
    for T, cam in zip(Ts, cams):
        for d in (None, depth):
            vis, frac = visible_samples(m, T, cam, d, 0.006)
            ref_vis, ref_frac = _visible_by_loop(m, T, cam, d, 0.006)
            np.testing.assert_array_equal(vis, ref_vis)
            assert frac == ref_frac
    # several poses at once, one camera; a pose out of view sees nothing (fraction 1)
    cam = cams[0]
    batch = np.stack([*Ts, pose_matrix(m.resting[0], 0.0, np.array([30.0, 0.0]))])
    vis_b, frac_b = visible_samples_batch(m, batch, cam, depth, 0.006)
    for i, T in enumerate(batch):
        vis, frac = visible_samples(m, T, cam, depth, 0.006)
        np.testing.assert_array_equal(vis_b[i], vis)
        assert frac_b[i] == frac
    assert not vis_b[-1].any() and frac_b[-1] == 1.0


def test_icp_side_by_side_follows_each_path_exactly() -> None:
    m, cam = clamp_model(), _camera()
    r = m.resting[1]
    T_true = pose_matrix(r, 0.4, np.array([0.005, 0.01]))
    vis, _ = visible_samples(m, T_true, cam, None, 0.006)
    rng = np.random.default_rng(14)
    pts = m.points[vis] @ T_true[:3, :3].T + T_true[:3, 3] + rng.normal(0, 5e-4, (int(vis.sum()), 3))
    starts = [(r, 0.4 + dth, np.array([0.005, 0.01]) + dt) for dth, dt in ((0.1, 0.002), (-0.2, -0.003), (2.0, 0.0))]
    together = icp_many(pts, m, starts, cam, None, 12)
    # the visibility at the start poses, when the caller has it already, changes nothing
    known = [visible_samples(m, pose_matrix(rest, th, t), cam, None, 0.006)[0] for rest, th, t in starts]
    told = icp_many(pts, m, starts, cam, None, 12, visible=[known[0], None, known[2]])
    for (rest, th, t), fit, fit_told in zip(starts, together, told):
        alone = icp(pts, m, rest, th, t, cam, None, 12)
        for f in (fit, fit_told):
            assert f.theta == alone.theta and f.iterations == alone.iterations
            np.testing.assert_array_equal(f.t, alone.t)
            np.testing.assert_array_equal(f.covariance, alone.covariance)
            np.testing.assert_array_equal(f.visible, alone.visible)
    assert together[2].theta != together[0].theta  # the far start found another pose: the fits are not one


def test_quantile_is_numpys() -> None:
    rng = np.random.default_rng(15)
    for n in (5, 6, 7, 191, 1000):
        x = rng.exponential(0.002, n)
        for q in (0.0, 0.1, 0.5, 0.9, 0.95, 1.0):
            assert quantile(x, q) == float(np.quantile(x, q))
    x = rng.exponential(0.002, (3, 191))
    np.testing.assert_array_equal(quantile(x, 0.9), np.quantile(x, 0.9, axis=1))
