"""Joint bundle adjustment: exact on exact corners, the distortion model the data need, bad corners left out,
and the Monte Carlo noise floor."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.board import Chessboard
from calibration.bundle import (
    DISTORTION_TERMS,
    BundleConfig,
    bundle_adjust,
    candidate_models,
    corner_noise,
    distortion_model_of,
    noise_floor,
)
from calibration.errors import CalibrationError
from calibration.intrinsics import DISTORTION_MODELS
from calibration.refine import RefineConfig, project_views, refine_reprojection
from tests.calibration.synthetic import T_BASE_CAMERA, T_GRIPPER_BOARD, K, pose_pairs, rotation_angle_deg
from tests.calibration.synthetic import perturb as jitter

P = Chessboard(9, 6, 0.03).object_points()
LENS = np.array([-0.15, 0.05, 3e-3, -2e-3, 0.0])
"""A lens with the distortion of a wide webcam: corners move by up to ~1 px at the edge of the views."""


def err(T: np.ndarray, ref: np.ndarray = T_BASE_CAMERA) -> tuple[float, float]:
    return rotation_angle_deg(T[:3, :3], ref[:3, :3]), 1000.0 * float(np.linalg.norm(T[:3, 3] - ref[:3, 3]))


def wrong_k() -> np.ndarray:
    Kw = K.copy()
    Kw[0, 0] *= 1.004
    Kw[1, 1] *= 1.004
    Kw[0, 2] += 1.5
    Kw[1, 2] -= 1.0
    return Kw


def test_distortion_models_match_the_intrinsics_models() -> None:
    assert list(DISTORTION_TERMS) == list(DISTORTION_MODELS)
    assert distortion_model_of(np.zeros(5)) == "none"
    assert distortion_model_of(np.array([0.1, 0.0, 0.0, 0.0, 0.0])) == "k1k2"
    assert distortion_model_of(np.array([0.1, 0.0, 0.0, 1e-4, 0.0])) == "k1k2p1p2"
    assert distortion_model_of(np.array([0.0, 0.0, 0.0, 0.0, 1e-3])) == "k1k2p1p2k3"
    assert candidate_models(np.zeros(5), "auto") == ["none", "k1k2", "k1k2p1p2"]
    assert candidate_models(np.array([0, 0, 0, 0, 1e-3]), "auto") == list(DISTORTION_TERMS)
    assert candidate_models(np.zeros(5), "k1k2") == ["k1k2"]
    with pytest.raises(CalibrationError, match="distortion"):
        candidate_models(np.zeros(5), "k1")


@pytest.mark.parametrize("intrinsics", [True, False])
def test_bundle_adjustment_recovers_the_truth_from_noise_free_corners(intrinsics: bool) -> None:
    rng = np.random.default_rng(0)
    g, _ = pose_pairs(rng, 12)
    corners = project_views(T_BASE_CAMERA, T_GRIPPER_BOARD, g, P, K, LENS)
    X0, Y0 = jitter(T_BASE_CAMERA, rng, 0.5, 10.0), jitter(T_GRIPPER_BOARD, rng, 0.5, 10.0)
    K0, d0 = (wrong_k(), np.zeros(5)) if intrinsics else (K, LENS)
    r = bundle_adjust(g, corners, P, K0, d0, X0, Y0, BundleConfig(intrinsics=intrinsics))
    assert r.initial_rms > 5.0 and r.rms < 1e-6 and r.unit == "px" and r.success
    rot, trans = err(r.T_base_camera)
    assert rot < 1e-8 and trans < 1e-6  # measured ~4e-14 deg and ~3e-13 mm
    assert err(r.T_gripper_board, T_GRIPPER_BOARD)[0] < 1e-8 and err(r.T_gripper_board, T_GRIPPER_BOARD)[1] < 1e-6
    assert r.K is not None and r.dist is not None
    np.testing.assert_allclose(r.K, K, atol=1e-6)
    np.testing.assert_allclose(r.dist, LENS, atol=1e-9)
    assert r.distortion == ("k1k2p1p2" if intrinsics else "held")
    assert r.inliers.shape == (12, len(P)) and r.inliers.all() and r.dropped_views == []
    assert r.per_view_rms.shape == (12,) and np.all(r.per_view_rms < 1e-6)


def noisy_views(seed: int, dist: np.ndarray, n: int = 20, sigma: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    g, _ = pose_pairs(rng, n)
    return g, project_views(T_BASE_CAMERA, T_GRIPPER_BOARD, g, P, K, dist) + rng.normal(0.0, sigma, (n, len(P), 2))


def test_a_lens_without_distortion_is_fitted_without_and_halves_the_rotation_error() -> None:
    """The existing refinement fits k1 k2 p1 p2 that the corners do not need; they trade against the camera's tilt."""
    old, new = [], []
    for seed in range(5):
        g, c = noisy_views(100 + seed, np.zeros(5))
        X0 = jitter(T_BASE_CAMERA, np.random.default_rng(seed), 0.2, 3.0)
        ref = refine_reprojection(g, c, P, wrong_k(), np.zeros(5), X0, T_GRIPPER_BOARD, RefineConfig(intrinsics=True))
        ba = bundle_adjust(g, c, P, wrong_k(), np.zeros(5), X0, T_GRIPPER_BOARD)
        assert ba.distortion == "none" and np.all(ba.dist == 0.0)
        assert set(ba.bic) == {"none", "k1k2", "k1k2p1p2"} and min(ba.bic, key=ba.bic.get) == "none"  # type: ignore[arg-type]
        old.append(err(ref.T_base_camera))
        new.append(err(ba.T_base_camera))
    rot_old, trans_old = np.mean(old, axis=0)
    rot_new, trans_new = np.mean(new, axis=0)
    assert rot_new < 0.6 * rot_old  # measured 0.05 against 0.19 deg (0.2 px noise)
    assert trans_new < 1.1 * trans_old  # limited by the focal length: measured 0.90 against 0.95 mm


def test_a_lens_with_distortion_keeps_it() -> None:
    for seed in range(3):
        g, c = noisy_views(200 + seed, LENS)
        X0 = jitter(T_BASE_CAMERA, np.random.default_rng(seed), 0.2, 3.0)
        ref = refine_reprojection(g, c, P, wrong_k(), np.zeros(5), X0, T_GRIPPER_BOARD, RefineConfig(intrinsics=True))
        ba = bundle_adjust(g, c, P, wrong_k(), np.zeros(5), X0, T_GRIPPER_BOARD)
        assert ba.distortion == "k1k2p1p2" and ba.dist is not None
        # k1 trades against k2 and the focal length on these views (measured within 0.02); p1, p2 within 1e-3
        assert abs(ba.dist[0] - LENS[0]) < 0.05 and np.all(np.abs(ba.dist[2:4] - LENS[2:4]) < 2e-3)
        # the same model as the existing refinement, which it then matches (without the lens model: 0.8 deg, 10 mm)
        assert np.allclose(err(ba.T_base_camera), err(ref.T_base_camera), rtol=0.01, atol=1e-3)
    # only radial distortion: the tangential terms are left out
    g, c = noisy_views(300, np.array([-0.15, 0.05, 0.0, 0.0, 0.0]), sigma=0.1)
    ba = bundle_adjust(g, c, P, wrong_k(), np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD)
    assert ba.distortion == "k1k2" and ba.dist is not None and np.all(ba.dist[2:] == 0.0)


def test_a_named_distortion_model_is_fitted_as_it_is() -> None:
    g, c = noisy_views(400, np.zeros(5))
    ba = bundle_adjust(g, c, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, BundleConfig(distortion="k1k2p1p2"))
    assert ba.distortion == "k1k2p1p2" and ba.bic == {} and ba.dist is not None and np.all(ba.dist[:4] != 0.0)


def corrupted_views(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """20 views with 0.1 px noise, 3 % of the corners off by 1.5-4 px and one view whose corners are reversed."""
    rng = np.random.default_rng(seed)
    g, c = noisy_views(seed, np.zeros(5), sigma=0.1)
    bad = rng.random(c.shape[:2]) < 0.03
    flipped = 7
    bad[flipped] = False
    angle = rng.uniform(0.0, 2.0 * np.pi, bad.sum())
    c[bad] += np.stack([np.cos(angle), np.sin(angle)], axis=-1) * rng.uniform(1.5, 4.0, bad.sum())[:, None]
    c[flipped] = c[flipped][::-1]  # detected the other way round (a symmetric board read from the far end)
    return g, c, bad, flipped


@pytest.mark.parametrize("intrinsics", [True, False])
def test_bad_corners_and_a_wrong_view_are_left_out(intrinsics: bool) -> None:
    old, new = [], []
    for seed in range(4):
        g, c, bad, flipped = corrupted_views(500 + seed)
        K0 = wrong_k() if intrinsics else K
        X0 = jitter(T_BASE_CAMERA, np.random.default_rng(seed), 0.2, 3.0)
        cfg = RefineConfig(intrinsics=intrinsics)
        ref = refine_reprojection(g, c, P, K0, np.zeros(5), X0, T_GRIPPER_BOARD, cfg)
        ba = bundle_adjust(g, c, P, K0, np.zeros(5), X0, T_GRIPPER_BOARD, BundleConfig(intrinsics=intrinsics))
        expected = ~bad
        expected[flipped] = False
        assert np.array_equal(ba.inliers, expected) and ba.dropped_views == [flipped]
        assert 0.09 < ba.noise_px < 0.11  # the Gaussian part, 0.1 px per coordinate
        assert ba.rms < 0.17 < ba.rms_all  # 0.1 px per axis = 0.14 px over the kept corners
        old.append(err(ref.T_base_camera))
        new.append(err(ba.T_base_camera))
    rot_old, trans_old = np.mean(old, axis=0)
    rot_new, trans_new = np.mean(new, axis=0)
    # measured: K refined 0.29 deg, 7.9 mm -> 0.034 deg, 0.23 mm; K held 0.041 deg, 0.79 mm -> 0.006 deg, 0.09 mm
    assert rot_new < rot_old / 3 and trans_new < trans_old / 3


def test_without_rejection_every_corner_is_kept() -> None:
    g, c, _, _ = corrupted_views(600)
    ba = bundle_adjust(g, c, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, BundleConfig(reject_sigma=0.0))
    assert ba.inliers.all() and ba.dropped_views == [] and ba.rounds == 1


# ---------------------------------------------------------------- noise floor
def test_corner_noise_is_the_rms_per_coordinate() -> None:
    true = np.zeros((2, 3, 2))
    det = true.copy()
    det[0, 0] = [0.3, -0.4]
    assert corner_noise(det, true) == pytest.approx(np.sqrt(0.25 / 12))


def test_noise_floor_is_zero_without_noise_and_grows_linearly_with_it() -> None:
    g, _ = pose_pairs(np.random.default_rng(7), 12)
    exact = noise_floor(g, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, 0.0, draws=2)
    assert np.all(exact.rotation_deg < 1e-8) and np.all(exact.translation_mm < 1e-6)
    f1 = noise_floor(g, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, 0.02, draws=10, seed=3)
    f2 = noise_floor(g, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, 0.04, draws=10, seed=3)
    assert f1.distortion == "k1k2p1p2" and f1.rotation_deg.shape == (10,) and f1.noise_px == 0.02
    # the same draws, scaled: the estimator is linear in the noise to first order (measured within 3.2 %)
    np.testing.assert_allclose(f2.rotation_deg / f1.rotation_deg, 2.0, rtol=0.1)
    np.testing.assert_allclose(f2.translation_mm / f1.translation_mm, 2.0, rtol=0.1)


def test_noise_floor_grows_with_the_unknowns() -> None:
    g, _ = pose_pairs(np.random.default_rng(8), 12)
    rot = {
        d: noise_floor(g, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, 0.2, 10, seed=1, distortion=d).median[0]
        for d in (None, "none", "k1k2p1p2")
    }
    # K known, K estimated, K and k1 k2 p1 p2 estimated: measured 0.025, 0.12, 0.23 deg
    assert rot[None] < 0.5 * rot["none"] and rot["none"] < 0.8 * rot["k1k2p1p2"]


def test_noise_floor_scatter_is_the_one_the_covariance_predicts() -> None:
    """The ideal estimator reaches the Cramer-Rao bound: E |error|^2 = trace of its covariance, sigma^2 (J^T J)^-1."""
    g, _ = pose_pairs(np.random.default_rng(8), 12)
    sigma = 0.05
    f = noise_floor(g, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, sigma, draws=30, seed=2)
    truth = project_views(T_BASE_CAMERA, T_GRIPPER_BOARD, g, P, K, np.zeros(5))
    c = truth + np.random.default_rng(3).normal(0.0, sigma, truth.shape)
    cfg = BundleConfig(distortion="k1k2p1p2", loss="linear", reject_sigma=0.0)
    fit = bundle_adjust(g, c, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, cfg)
    # 30 draws: the RMS is within ~13 % (one dominant axis: the depth) of its expectation, one sigma;
    # measured 1.04 and 0.88 (with other seeds 1.04-1.10 and 0.88-1.09; the depth axis over 200 draws: 0.98)
    for errors, sd in ((f.rotation_deg, fit.sigma_rotation_deg), (f.translation_mm, fit.sigma_translation_mm)):
        ratio = float(np.sqrt(np.mean(errors**2)) / np.linalg.norm(sd))
        assert 0.65 < ratio < 1.35, ratio


def test_the_bundle_adjustment_is_the_ideal_estimator_from_a_rough_start() -> None:
    """From the closed-form-like start it reaches the optimum that the floor's solver reaches from the truth."""
    g, c = noisy_views(700, np.zeros(5))
    rng = np.random.default_rng(9)
    cfg = BundleConfig(distortion="k1k2p1p2", loss="linear", reject_sigma=0.0)
    at_truth = bundle_adjust(g, c, P, K, np.zeros(5), T_BASE_CAMERA, T_GRIPPER_BOARD, cfg)
    X0, Y0 = jitter(T_BASE_CAMERA, rng, 0.5, 10.0), jitter(T_GRIPPER_BOARD, rng, 0.5, 10.0)
    rough = bundle_adjust(g, c, P, wrong_k(), np.zeros(5), X0, Y0, cfg)
    # the same cost, and the same answer to within the flatness of the minimum (measured 2e-5 deg, 1e-5 mm, 2e-4 px;
    # the errors themselves are 0.05-0.4 deg and 0.4-1 mm)
    assert abs(rough.rms - at_truth.rms) < 1e-9
    assert err(rough.T_base_camera, at_truth.T_base_camera)[0] < 5e-4
    assert err(rough.T_base_camera, at_truth.T_base_camera)[1] < 5e-4
    assert rough.K is not None and at_truth.K is not None
    np.testing.assert_allclose(rough.K, at_truth.K, atol=5e-3)
