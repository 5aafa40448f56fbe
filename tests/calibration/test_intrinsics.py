"""Intrinsics from simulated captures, outlier flagging and the readable table."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.board import Chessboard
from calibration.corners import list_images
from calibration.errors import CalibrationError
from calibration.intrinsics import IntrinsicsConfig, calibrate_intrinsics, flag_outliers, format_table
from calibration.pipeline import detect_all
from tests.calibration.conftest import N_POSES, SimCapture


@pytest.fixture(scope="module")
def detections(sim_capture: SimCapture) -> dict[str, np.ndarray | None]:
    det = detect_all(list_images(sim_capture.out / "images"), sim_capture.config.board, progress=False)
    assert det.image_size == (640, 480)
    return det.corners


def test_intrinsics_recovered_from_simulated_captures(
    sim_capture: SimCapture, detections: dict[str, np.ndarray | None]
) -> None:
    r = calibrate_intrinsics(detections, sim_capture.config.board, (640, 480))
    K = sim_capture.config.camera.K()
    assert abs(r.K[0, 0] / K[0, 0] - 1) < 0.005 and abs(r.K[1, 1] / K[1, 1] - 1) < 0.005
    assert abs(r.K[0, 2] - K[0, 2]) < 3.0 and abs(r.K[1, 2] - K[1, 2]) < 3.0
    assert np.all(np.abs(r.dist) < 0.05)  # the renders have no distortion
    assert r.rms < 0.15 and len(r.used) == N_POSES and not r.rejected and not r.outliers
    table = format_table(r)
    assert "RMS" in table and "fx" in table and all(name in table for name in r.used)


def test_a_bad_view_is_flagged_and_dropped(sim_capture: SimCapture, detections: dict[str, np.ndarray | None]) -> None:
    bad = dict(detections)
    name = sorted(bad)[3]
    bad[name] = bad[name] + np.random.default_rng(0).normal(0.0, 1.5, bad[name].shape)  # type: ignore[operator]
    kept = calibrate_intrinsics(bad, sim_capture.config.board, (640, 480))
    assert kept.outliers == [name] and name in kept.used
    assert "OUTLIER" in format_table(kept)
    dropped = calibrate_intrinsics(bad, sim_capture.config.board, (640, 480), IntrinsicsConfig(drop_outliers=True))
    assert name not in dropped.used and dropped.rejected[name] == "outlier (dropped)" and dropped.dropped == [name]
    assert dropped.rms < kept.rms / 2


def test_flag_outliers_rule() -> None:
    e = [0.10, 0.12, 0.11, 0.09, 0.60, 0.30]
    np.testing.assert_array_equal(flag_outliers(e, 2.5, 0.25), [False, False, False, False, True, False])
    np.testing.assert_array_equal(flag_outliers([1.0, 1.1, 3.0], 2.5, 5.0), [False, False, False])  # not 5 px above


def test_too_few_views_and_wrong_board(detections: dict[str, np.ndarray | None]) -> None:
    two = dict(list(detections.items())[:2])
    with pytest.raises(CalibrationError, match="only 2 of 2 images"):
        calibrate_intrinsics(two, Chessboard(9, 6, 0.03), (640, 480))
    with pytest.raises(CalibrationError, match="rows|COLSxROWS"):
        calibrate_intrinsics({k: None for k in detections}, Chessboard(8, 6, 0.03), (640, 480))
