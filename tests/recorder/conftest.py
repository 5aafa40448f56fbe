"""One calibrated camera estimator and one live world for the whole recorder suite (each costs seconds)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

CALIBRATION_POSES = 6
"""Fewer chessboard poses than the demo's 12: the suite's calibration costs less, the frames stay within mm."""


@pytest.fixture(scope="session")
def calibration_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("calibration")


@pytest.fixture(scope="session")
def estimator(calibration_dir: Path) -> Any:
    from recorder.vision import build_estimator

    return build_estimator(calibration_dir, CALIBRATION_POSES, 0)


@pytest.fixture(scope="session")
def world() -> Any:
    from recorder.session import build_world

    return build_world(3, "kinect")
