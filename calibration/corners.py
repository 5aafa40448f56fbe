"""Images in, chessboard inner corners out, in one canonical order.

Detection tries OpenCV's classic detector (``findChessboardCorners``) and
falls back to the sector-based one (``findChessboardCornersSB``), which finds
boards the classic one misses on difficult photographs; either way the corners
are refined with ``cornerSubPix`` at full resolution (on renders this is 2-4
times more accurate than SB's own sub-pixel estimate, whose corners lean
towards the black squares on tilted boards).  Large photographs are searched
at reduced size.  Corners are pixel coordinates, shape (cols * rows, 2),
with the OpenCV convention (centre of the top-left pixel = (0, 0)).

OpenCV may return a board's corners in either of two orders (starting at one
end of the grid or the other), and for a 180-degree rotation of the board the
choice can change between views; hand-eye calibration needs the same physical
corner to carry the same index in every view.  :func:`canonical_order` fixes
the order from the image itself: the board seen from its printed side and
the squares that must be black darker than those that must be white.
"""

from __future__ import annotations

import glob
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from calibration.board import Chessboard
from calibration.errors import CalibrationError
from common.types import FloatArray
from geometry.camera import rescale_pixels

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
"""File name endings treated as images when a directory is given."""


@dataclass(frozen=True)
class DetectorConfig:
    """How corners are searched for."""

    detector: str = "auto"  # "auto" (classic, then SB), "classic" or "sb" (exhaustive search)
    max_search_side: int = 1600  # longer images are searched at this size, then refined at full size
    subpix_window: int = 5  # half-size of cornerSubPix's search window at 640x480 (scaled with image size)


def list_images(spec: str | os.PathLike[str]) -> list[Path]:
    """Image files named by a directory (its images, sorted) or a glob pattern (sorted matches).

    Raises
    ------
    CalibrationError
        If nothing matches.
    """
    text = str(spec)
    p = Path(text)
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise CalibrationError(f"--images: no image files ({', '.join(IMAGE_SUFFIXES)}) in directory {text}")
        return files
    if any(ch in text for ch in "*?["):
        files = sorted(Path(f) for f in glob.glob(text) if Path(f).is_file())
        if not files:
            raise CalibrationError(f"--images: the pattern {text!r} matches no file")
        return files
    if p.is_file():
        return [p]
    raise CalibrationError(f"--images: {text} is neither a directory, an image file nor a glob pattern that matches")


def to_gray(img: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Grey-level copy of an RGB or grey image, (H, W) uint8."""
    if img.ndim == 2:
        return img
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), dtype=np.uint8)


def _find_sb(gray: NDArray[np.uint8], board: Chessboard, exhaustive: bool) -> FloatArray | None:
    # EXHAUSTIVE finds more difficult boards but doubles the time spent on images without one
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY | (cv2.CALIB_CB_EXHAUSTIVE if exhaustive else 0)
    found, corners = cv2.findChessboardCornersSB(gray, board.pattern_size, flags=flags)
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2) if found else None


def _find_classic(gray: NDArray[np.uint8], board: Chessboard) -> FloatArray | None:
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=flags)
    return np.asarray(corners, dtype=np.float64).reshape(-1, 2) if found else None


def _subpix(gray: NDArray[np.uint8], corners: FloatArray, half: int) -> FloatArray:
    # keep the window inside a square: at most a third of the smallest corner spacing
    c = corners.astype(np.float32).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 60, 1e-4)
    out = cv2.cornerSubPix(gray, c, (half, half), (-1, -1), criteria)
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def _min_spacing(corners: FloatArray, board: Chessboard) -> float:
    grid = corners.reshape(board.rows, board.cols, 2)
    dx = np.linalg.norm(np.diff(grid, axis=1), axis=-1)
    dy = np.linalg.norm(np.diff(grid, axis=0), axis=-1)
    return float(min(dx.min(), dy.min()))


def detect_corners(
    image: NDArray[np.uint8], board: Chessboard, config: DetectorConfig = DetectorConfig()
) -> FloatArray | None:
    """Inner corners of ``board`` in an image, canonical order, or None when the board is not found.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
        Grey or RGB image (``common.images.read_rgb`` reads one).
    board : Chessboard
        The expected board; its ``cols x rows`` must match the printed board.

    Returns
    -------
    ndarray, shape (cols * rows, 2), float64, pixels; or None.
    """
    if config.detector not in ("auto", "sb", "classic"):
        raise CalibrationError(f"detector: expected auto, sb or classic, got {config.detector!r}")
    gray = to_gray(image)
    scale = min(1.0, config.max_search_side / float(max(gray.shape)))
    small = gray
    if scale < 1.0:
        small = np.asarray(cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA), dtype=np.uint8)
    corners: FloatArray | None = None
    if config.detector in ("auto", "classic"):
        corners = _find_classic(small, board)
    if corners is None and config.detector in ("auto", "sb"):
        corners = _find_sb(small, board, exhaustive=config.detector == "sb")
    if corners is None:
        return None
    if scale != 1.0:
        corners = rescale_pixels(corners, 1.0 / scale)
    half = int(max(2, min(config.subpix_window * max(gray.shape) / 640.0, _min_spacing(corners, board) / 3.0)))
    return canonical_order(gray, _subpix(gray, corners, half), board)


def _reorder(corners: FloatArray, board: Chessboard, flip_i: bool, flip_j: bool) -> FloatArray:
    grid: FloatArray = corners.reshape(board.rows, board.cols, 2)
    if flip_i:
        grid = grid[:, ::-1]
    if flip_j:
        grid = grid[::-1, :]
    return np.ascontiguousarray(grid.reshape(-1, 2))


def _square_contrast(gray: NDArray[np.uint8], corners: FloatArray, board: Chessboard) -> float:
    """Mean grey level of the squares that should be white minus those that should be black."""
    grid = corners.reshape(board.rows, board.cols, 2)
    # interior squares (a, b), a in [0, cols-2], b in [0, rows-2]: centre = mean of its 4 corners
    centres = 0.25 * (grid[:-1, :-1] + grid[:-1, 1:] + grid[1:, :-1] + grid[1:, 1:])
    b, a = np.mgrid[0 : board.rows - 1, 0 : board.cols - 1]
    u = np.clip(np.rint(centres[..., 0]).astype(int), 0, gray.shape[1] - 1)
    v = np.clip(np.rint(centres[..., 1]).astype(int), 0, gray.shape[0] - 1)
    level = gray[v, u].astype(np.float64)
    black = (a + b) % 2 == 0
    return float(level[~black].mean() - level[black].mean())


def canonical_order(gray: NDArray[np.uint8], corners: FloatArray, board: Chessboard) -> FloatArray:
    """Reorder detected corners so that index k is always the same physical corner.

    1. Handedness: seen from its printed face the board's x and y axes turn
       clockwise in the image (u right, v down), i.e. ``cross(e_x, e_y) > 0``;
       otherwise the rows are mirrored.
    2. Colour: the squares that must be black (see :mod:`calibration.board`)
       are darker than those that must be white; otherwise the order is turned
       by 180 degrees.  Boards with ``cols + rows`` even are symmetric and keep
       OpenCV's order.
    """
    pts = np.asarray(corners, dtype=np.float64).reshape(board.rows, board.cols, 2)
    ex = pts[:, -1].mean(axis=0) - pts[:, 0].mean(axis=0)
    ey = pts[-1, :].mean(axis=0) - pts[0, :].mean(axis=0)
    out: FloatArray = pts.reshape(-1, 2)
    if ex[0] * ey[1] - ex[1] * ey[0] < 0:
        out = _reorder(out, board, flip_i=True, flip_j=False)
    if board.disambiguates_180 and _square_contrast(gray, out, board) < 0:
        out = _reorder(out, board, flip_i=True, flip_j=True)
    return out
