"""Joint refinement: from a perturbed start back to the truth, on reprojections and on pose pairs."""

from __future__ import annotations

import numpy as np

from calibration.board import Chessboard
from calibration.handeye import virtual_points
from calibration.refine import RefineConfig, perturb, project_views, refine_poses, refine_reprojection
from tests.calibration.synthetic import T_BASE_CAMERA, T_GRIPPER_BOARD, K, pose_pairs, rotation_angle_deg
from tests.calibration.synthetic import perturb as jitter

BOARD = Chessboard(9, 6, 0.03)


def err(T: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    return rotation_angle_deg(T[:3, :3], ref[:3, :3]), 1000.0 * float(np.linalg.norm(T[:3, 3] - ref[:3, 3]))


def test_perturb_is_a_right_update_and_zero_is_identity() -> None:
    np.testing.assert_allclose(perturb(T_BASE_CAMERA, np.zeros(6)), T_BASE_CAMERA)
    d = np.array([0.0, 0.0, np.pi / 2, 0.1, 0.0, 0.0])
    T = perturb(np.eye(4), d)
    np.testing.assert_allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.1, 0.0, 0.0])


def test_reprojection_refinement_recovers_the_truth_from_noise_free_corners() -> None:
    rng = np.random.default_rng(0)
    g, _ = pose_pairs(rng, 10)
    P = BOARD.object_points()
    dist = np.zeros(5)
    corners = project_views(T_BASE_CAMERA, T_GRIPPER_BOARD, g, P, K, dist)
    X0, Y0 = jitter(T_BASE_CAMERA, rng, 0.5, 10.0), jitter(T_GRIPPER_BOARD, rng, 0.5, 10.0)
    r = refine_reprojection(g, corners, P, K, dist, X0, Y0)
    assert r.initial_rms > 5.0 and r.rms < 1e-6 and r.unit == "px"
    assert err(r.T_base_camera, T_BASE_CAMERA)[0] < 1e-8 and err(r.T_base_camera, T_BASE_CAMERA)[1] < 1e-5
    assert err(r.T_gripper_board, T_GRIPPER_BOARD)[1] < 1e-5
    assert r.per_view_rms.shape == (10,)


def test_reprojection_refinement_with_noise_and_intrinsics() -> None:
    rng = np.random.default_rng(1)
    g, _ = pose_pairs(rng, 20)
    P = BOARD.object_points()
    dist = np.array([0.02, -0.01, 0.0005, -0.0003, 0.0])
    corners = project_views(T_BASE_CAMERA, T_GRIPPER_BOARD, g, P, K, dist) + rng.normal(0.0, 0.2, (20, len(P), 2))
    K_wrong = K.copy()
    K_wrong[0, 0] *= 1.004
    K_wrong[1, 1] *= 1.004
    K_wrong[0, 2] += 1.5
    X0 = jitter(T_BASE_CAMERA, rng, 0.2, 3.0)
    fixed = refine_reprojection(g, corners, P, K_wrong, dist, X0, T_GRIPPER_BOARD)
    joint = refine_reprojection(g, corners, P, K_wrong, dist, X0, T_GRIPPER_BOARD, RefineConfig(intrinsics=True))
    assert joint.rms <= fixed.rms and 0.26 < joint.rms < 0.31  # down to the noise: 0.2 px per axis = 0.28 px
    assert abs(joint.K[0, 0] - K[0, 0]) < abs(K_wrong[0, 0] - K[0, 0]) / 3  # type: ignore[index]
    assert err(joint.T_base_camera, T_BASE_CAMERA)[1] < err(fixed.T_base_camera, T_BASE_CAMERA)[1]
    # the principal point trades against the camera's tilt: freeing it widens the rotation uncertainty about x, y
    assert np.all(joint.sigma_rotation_deg[:2] > 3.0 * fixed.sigma_rotation_deg[:2])
    assert np.all(fixed.sigma_rotation_deg < 0.05) and np.all(fixed.sigma_translation_mm > 0)


def test_pose_refinement_reduces_the_residual() -> None:
    rng = np.random.default_rng(2)
    g, c = pose_pairs(rng, 15, noise_deg=0.05, noise_mm=0.5)
    pts = virtual_points(0.1)
    X0, Y0 = jitter(T_BASE_CAMERA, rng, 0.3, 5.0), jitter(T_GRIPPER_BOARD, rng, 0.3, 5.0)
    r = refine_poses(g, c, pts, X0, Y0)
    assert r.unit == "mm" and r.rms < r.initial_rms / 5
    rot, trans = err(r.T_base_camera, T_BASE_CAMERA)
    assert rot < 0.1 and trans < 1.5
