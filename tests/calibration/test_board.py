"""The chessboard model: corner order, square colours, parsing."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.board import Chessboard, parse_board
from calibration.errors import CalibrationError


def test_object_points_follow_opencv_row_major_order() -> None:
    b = Chessboard(3, 2, 0.05)
    expected = [[0, 0, 0], [0.05, 0, 0], [0.1, 0, 0], [0, 0.05, 0], [0.05, 0.05, 0], [0.1, 0.05, 0]]
    np.testing.assert_allclose(b.object_points(), expected)
    np.testing.assert_allclose(b.centre(), [0.05, 0.025, 0.0])
    assert b.pattern_size == (3, 2) and b.n_corners == 6


def test_black_squares_start_at_the_outer_square_of_corner_zero() -> None:
    b = Chessboard(9, 6, 0.03)
    black = {tuple(x) for x in b.black_squares().tolist()}
    assert (-1, -1) in black and (0, 0) in black and (0, -1) not in black
    assert (8, 5) not in black  # 9 + 6 odd: the opposite outer square is white
    assert len(black) == 35  # half of the 10 x 7 squares
    assert b.disambiguates_180 and not Chessboard(8, 6, 0.03).disambiguates_180


def test_parse_board_reads_cols_x_rows() -> None:
    assert parse_board("9x6", 0.025) == Chessboard(9, 6, 0.025)
    assert parse_board(" 7X5 ", 0.02) == Chessboard(7, 5, 0.02)


@pytest.mark.parametrize("text", ["9-6", "9x", "x6", "nine by six", "9x6x2"])
def test_parse_board_rejects_other_shapes(text: str) -> None:
    with pytest.raises(CalibrationError, match="COLSxROWS"):
        parse_board(text, 0.03)


def test_board_rejects_degenerate_sizes() -> None:
    with pytest.raises(CalibrationError, match="2x2"):
        Chessboard(1, 6, 0.03)
    with pytest.raises(CalibrationError, match="positive"):
        Chessboard(9, 6, 0.0)
