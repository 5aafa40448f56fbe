"""Corner detection on drawn boards: sub-pixel accuracy and one canonical corner order."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.board import Chessboard
from calibration.corners import DetectorConfig, canonical_order, detect_corners, list_images
from calibration.errors import CalibrationError
from common.images import UnreadableImage, read_rgb

BOARD = Chessboard(9, 6, 0.03)
PX = 24  # pixels per square in the flat drawing
MARGIN = 2  # squares of white border


def flat_board() -> tuple[np.ndarray, np.ndarray]:
    """The board drawn flat, 8x supersampled then reduced, and its inner corners (px) in OpenCV order."""
    s = 8
    w, h = (BOARD.cols + 1 + 2 * MARGIN) * PX, (BOARD.rows + 1 + 2 * MARGIN) * PX
    big = np.full((h * s, w * s), 255, np.uint8)
    for a, b in BOARD.black_squares():
        x0, y0 = (a + 1 + MARGIN) * PX * s, (b + 1 + MARGIN) * PX * s
        big[y0 : y0 + PX * s, x0 : x0 + PX * s] = 0
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    j, i = np.mgrid[0 : BOARD.rows, 0 : BOARD.cols]
    # corner (i, j) sits at the edge between pixels: (i + 1 + margin) * PX in edge coordinates, -0.5 in centre ones
    corners = np.stack([(i.ravel() + 1 + MARGIN) * PX - 0.5, (j.ravel() + 1 + MARGIN) * PX - 0.5], axis=1)
    return img, corners.astype(np.float64)


def warp(img: np.ndarray, pts: np.ndarray, H: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    out = cv2.warpPerspective(img, H, size, flags=cv2.INTER_LINEAR, borderValue=255)
    moved = cv2.perspectiveTransform(pts.reshape(-1, 1, 2), H).reshape(-1, 2)
    return out, moved


PERSPECTIVE = np.array([[0.9, 0.15, 60.0], [-0.08, 0.95, 50.0], [2e-4, -1e-4, 1.0]])


def test_detection_is_sub_pixel_and_starts_at_corner_zero() -> None:
    img, pts = flat_board()
    view, truth = warp(img, pts, PERSPECTIVE, (640, 480))
    for detector in ("classic", "sb"):
        found = detect_corners(view, BOARD, DetectorConfig(detector=detector))
        assert found is not None
        err = np.linalg.norm(found - truth, axis=1)
        assert err.mean() < 0.1 and err.max() < 0.3, detector


def test_a_board_turned_upside_down_keeps_its_corner_numbers() -> None:
    img, pts = flat_board()
    turn = np.array([[-1.0, 0.0, img.shape[1] - 1.0], [0.0, -1.0, img.shape[0] - 1.0], [0.0, 0.0, 1.0]])
    view, truth = warp(img, pts, PERSPECTIVE @ turn, (640, 480))
    found = detect_corners(view, BOARD)
    assert found is not None
    assert np.linalg.norm(found - truth, axis=1).max() < 0.3  # index k is the same physical corner


def test_canonical_order_undoes_mirrored_and_reversed_orders() -> None:
    img, pts = flat_board()
    view, truth = warp(img, pts, PERSPECTIVE, (640, 480))
    grid = truth.reshape(BOARD.rows, BOARD.cols, 2)
    for variant in (grid[:, ::-1], grid[::-1, :], grid[::-1, ::-1]):
        np.testing.assert_allclose(canonical_order(view, variant.reshape(-1, 2), BOARD), truth)


def test_wrong_board_size_is_not_found() -> None:
    img, pts = flat_board()
    view, _ = warp(img, pts, PERSPECTIVE, (640, 480))
    assert detect_corners(view, Chessboard(7, 6, 0.03)) is None


def test_large_photographs_are_searched_small_and_refined_full_size() -> None:
    img, pts = flat_board()
    H = np.diag([4.0, 4.0, 1.0]) @ PERSPECTIVE
    view, truth = warp(img, pts, H, (2560, 1920))
    found = detect_corners(view, BOARD, DetectorConfig(max_search_side=800))
    assert found is not None and np.linalg.norm(found - truth, axis=1).mean() < 0.2


def test_list_images_and_read_image_errors(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="no image files"):
        list_images(tmp_path)
    with pytest.raises(CalibrationError, match="matches no file"):
        list_images(str(tmp_path / "*.png"))
    with pytest.raises(CalibrationError, match="neither"):
        list_images(tmp_path / "missing")
    bad = tmp_path / "b.png"
    bad.write_bytes(b"not a png")
    (tmp_path / "notes.txt").write_text("ignored")
    assert list_images(tmp_path) == [bad]
    with pytest.raises(UnreadableImage, match="cannot read image"):
        read_rgb(bad)


def test_a_photograph_like_image_is_handled() -> None:
    """8 MP, uneven light, sensor noise, slight defocus and JPEG compression, as an ordinary camera makes them."""
    img, pts = flat_board()
    H = np.diag([7.5, 7.5, 1.0]) @ PERSPECTIVE
    view, truth = warp(img, pts, H, (3264, 2448))
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:2448, 0:3264]
    light = 0.55 + 0.45 * np.exp(-(((xx - 1500) / 2500.0) ** 2 + ((yy - 900) / 2000.0) ** 2))
    photo = cv2.GaussianBlur(view.astype(np.float32), (0, 0), 2.0) * light + rng.normal(0.0, 4.0, view.shape)
    photo = np.clip(photo, 0, 255).astype(np.uint8)
    ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(photo, cv2.COLOR_GRAY2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80])
    assert ok
    found = detect_corners(cv2.cvtColor(cv2.imdecode(jpg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB), BOARD)
    assert found is not None
    assert np.linalg.norm(found - truth, axis=1).mean() < 0.5  # half a pixel at 8 MP
