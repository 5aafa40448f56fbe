"""Board poses: OpenCV's solvePnP and pycolmap agree on clean views and disagree on corrupted ones."""

from __future__ import annotations

import numpy as np
import pycolmap

from calibration.board import Chessboard
from calibration.board_pose import board_pose, colmap_camera, solve_pnp
from calibration.refine import project_views
from geometry.camera import project
from tests.calibration.synthetic import T_BASE_CAMERA, T_GRIPPER_BOARD, K, pose_pairs

BOARD = Chessboard(9, 6, 0.03)
DIST = np.array([-0.05, 0.02, 0.001, -0.0005, 0.0])


def views(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    g, c = pose_pairs(np.random.default_rng(seed), n)
    return c, project_views(T_BASE_CAMERA, T_GRIPPER_BOARD, g, BOARD.object_points(), K, DIST)


def test_colmap_camera_uses_opencv_parameters_with_the_half_pixel_shift() -> None:
    cam = colmap_camera(K, DIST, (640, 480))
    assert cam.model == pycolmap.CameraModelId.FULL_OPENCV
    p = np.array([[0.05, -0.03, 1.0]])
    # without distortion, COLMAP's pixel = OpenCV's pixel + 0.5
    plain = colmap_camera(K, np.zeros(5), (640, 480))
    np.testing.assert_allclose(plain.img_from_cam(p), project(p, K) + 0.5, atol=1e-9)


def test_solvers_agree_on_clean_views() -> None:
    truth, corners = views(4, 0)
    for T, uv in zip(truth, corners):
        bp = board_pose(uv, BOARD.object_points(), K, DIST, (640, 480))
        assert bp.agree and bp.rms_px < 1e-6
        assert bp.rotation_diff_deg < 1e-3 and bp.translation_diff_mm < 1e-2
        np.testing.assert_allclose(bp.T_camera_board, T, atol=1e-7)


def test_a_view_with_bad_corners_is_rejected() -> None:
    _, corners = views(1, 1)
    uv = corners[0].copy()
    uv[:6] += np.array([25.0, -18.0])  # a mis-detected first row: OpenCV's least squares follows it, RANSAC not
    bp = board_pose(uv, BOARD.object_points(), K, DIST, (640, 480))
    assert not bp.agree and "disagree" in bp.message
    T, rms = solve_pnp(corners[0], BOARD.object_points(), K, DIST)
    assert rms < 1e-6
