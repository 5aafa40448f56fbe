"""The real MoveIt Calibration eye-to-hand samples reproduce their published answer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.cli import main
from calibration.errors import CalibrationError
from calibration.handeye import calibrate_hand_eye
from calibration.io import load_handeye, load_samples
from calibration.pipeline import run_handeye_samples
from geometry.transforms import invert_transform, transform_error, transform_from
from tests.conftest import shared_data

# published with the data: translation (m) and Eigen's R.eulerAngles(0, 1, 2) = R = Rx(a) Ry(b) Rz(c) (rad)
REFERENCE = transform_from(Rotation.from_euler("XYZ", [0.230, -2.540, 1.950]).as_matrix(), [0.659, -0.249, 0.830])


@pytest.fixture(scope="module")
def samples() -> Path:
    return shared_data("handeye_moveit") / "pose_samples.json"


def within_reference(T: np.ndarray) -> tuple[float, float]:
    return transform_error(T, REFERENCE)


def test_moveit_samples_reproduce_the_reference(samples: Path) -> None:
    run = run_handeye_samples(samples, refine_poses_too=True)
    assert run.report["refined"] and run.refined is not None and run.refined.rms <= run.refined.initial_rms
    rot, trans = within_reference(np.asarray(run.report["T_base_camera"]))
    assert rot < 0.5 and trans < 5.0
    assert run.report["pairs_used"] == 50
    # every method that succeeds lands on the reference too
    for name, r in run.report["methods"].items():
        assert r["ok"], name
        rot, trans = within_reference(np.asarray(r["T_base_camera"]))
        assert rot < 0.5 and trans < 5.0, name


def test_moveit_samples_passed_as_is_to_opencv_are_wrong_and_caught(samples: Path) -> None:
    g, c = load_samples(samples)
    with pytest.raises(CalibrationError, match="look inverted"):
        calibrate_hand_eye(invert_transform(g), c)


def test_moveit_samples_through_the_cli(samples: Path, tmp_path: Path) -> None:
    out = tmp_path / "handeye.json"
    assert main(["handeye", "--samples", str(samples), "--out", str(out), "--quiet"]) == 0
    rot, trans = within_reference(load_handeye(out))
    assert rot < 0.5 and trans < 5.0
    report = json.loads(out.read_text())
    assert not report["refined"] and report["method"] == min(
        (n for n, r in report["methods"].items() if r["ok"]), key=lambda n: report["methods"][n]["residual_mm"]
    )
    assert report["residuals"]["point_mm"] < 6.0  # real data: a few mm of robot and board-pose noise
    assert (tmp_path / "handeye_viz" / "handeye.rrd").stat().st_size > 1000
