"""The chessboard: inner-corner grid, square size and which squares are black.

Board frame: origin at the first inner corner, x along a row of ``cols`` inner
corners, y along a column of ``rows`` inner corners, z = x cross y (into the
board, away from the printed face).  Inner corner ``k = j * cols + i`` sits at
``(i * square, j * square, 0)``, the order OpenCV's detectors use.

Squares are indexed by the inner-corner coordinates ``(a, b)`` of their corner
nearest the origin, ``a`` in ``[-1, cols - 1]``, ``b`` in ``[-1, rows - 1]``;
square ``(a, b)`` is black when ``a + b`` is even, so the outer square diagonal
to corner 0, ``(-1, -1)``, is black.  When ``cols + rows`` is odd (a 9x6 board)
the opposite outer square is white and the 180-degree ambiguity of the corner
order can be resolved from the image (:func:`calibration.corners.canonical_order`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from calibration.errors import CalibrationError
from common.types import FloatArray


@dataclass(frozen=True)
class Chessboard:
    """A planar chessboard target.

    ``cols`` x ``rows`` inner corners (OpenCV's ``patternSize``), squares of
    ``square`` metres.
    """

    cols: int  # inner corners along the board x axis (one row)
    rows: int  # inner corners along the board y axis (one column)
    square: float  # edge length of one square, m

    def __post_init__(self) -> None:
        if self.cols < 2 or self.rows < 2:
            raise CalibrationError(f"board: need at least 2x2 inner corners, got {self.cols}x{self.rows}")
        if not (np.isfinite(self.square) and self.square > 0):
            raise CalibrationError(f"board: square size must be a positive length in metres, got {self.square}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """OpenCV's ``patternSize``: (inner corners per row, per column)."""
        return (self.cols, self.rows)

    @property
    def n_corners(self) -> int:
        """Number of inner corners."""
        return self.cols * self.rows

    @property
    def disambiguates_180(self) -> bool:
        """True when the square colours fix the corner order (``cols + rows`` odd)."""
        return (self.cols + self.rows) % 2 == 1

    def object_points(self) -> FloatArray:
        """Inner corners in the board frame, shape (cols * rows, 3), metres, OpenCV order."""
        j, i = np.mgrid[0 : self.rows, 0 : self.cols]
        return np.stack([i.ravel() * self.square, j.ravel() * self.square, np.zeros(self.n_corners)], axis=1)

    def centre(self) -> FloatArray:
        """Centre of the inner-corner grid in the board frame, shape (3,), metres."""
        return np.array([(self.cols - 1) * self.square / 2.0, (self.rows - 1) * self.square / 2.0, 0.0])

    def black_squares(self) -> NDArray[np.int64]:
        """Indices ``(a, b)`` of the black squares, shape (n, 2); see the module docstring."""
        b, a = np.mgrid[-1 : self.rows, -1 : self.cols]
        keep = (a + b) % 2 == 0
        return np.stack([a[keep], b[keep]], axis=1).astype(np.int64)

    def describe(self) -> str:
        """``"9x6 inner corners, 30.0 mm squares"``."""
        return f"{self.cols}x{self.rows} inner corners, {self.square * 1000:.1f} mm squares"


def parse_board(text: str, square: float) -> Chessboard:
    """Chessboard from ``"COLSxROWS"`` (inner corners, e.g. ``"9x6"``) and the square size in metres."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if m is None:
        raise CalibrationError(f"--board: expected COLSxROWS of inner corners such as 9x6, got {text!r}")
    return Chessboard(int(m.group(1)), int(m.group(2)), float(square))
