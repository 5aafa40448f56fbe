"""demo.perception: the simulated calibration the demo and the bench see through."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demo.perception import calibrate, other_resting_poses
from pose.clamp_model import clamp_model


@pytest.mark.slow
def test_a_calibration_without_pictures_is_the_same_calibration(tmp_path: Path) -> None:
    quiet = calibrate(tmp_path / "quiet", poses=4, seed=5, pictures=False)
    assert (tmp_path / "quiet" / "handeye.json").is_file()
    assert not (tmp_path / "quiet" / "handeye_viz").exists() and not (tmp_path / "quiet" / "camera_viz").exists()
    # asked for the pictures, the folder is calibrated again and gets them, with the same result
    shown = calibrate(tmp_path / "quiet", poses=4, seed=5)
    assert any((tmp_path / "quiet" / "handeye_viz").iterdir()) and any((tmp_path / "quiet" / "camera_viz").iterdir())
    np.testing.assert_array_equal(shown.K, quiet.K)
    np.testing.assert_array_equal(shown.T_base_camera, quiet.T_base_camera)


def test_other_resting_poses_keep_the_model_order_without_the_excluded() -> None:
    names = tuple(r.name for r in clamp_model().resting)
    assert other_resting_poses(set()) == names
    assert other_resting_poses({names[0], names[2], "no such pose"}) == names[1:2] + names[3:]
