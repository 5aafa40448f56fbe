"""What the robot knows of its table: a calibrated camera, the detector and the pose estimator.

The demo calibrates the workstation camera with the toolkit's own CLI
(capture-sim, intrinsics, handeye), exactly as a user would, and from then
on sees the table only through that calibration: detections from the shipped
detector, depth from the noisy sensor, clamp poses from :mod:`pose`.
"""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from calibration import load_handeye
from calibration.cli import main as calibration_cli
from datagen.io import write_json_atomic
from demo.world import Capture
from geometry.transforms import invert_transform, rotation_error_deg


@dataclass(frozen=True)
class Calibration:
    """The calibrated workstation camera."""

    K: np.ndarray  # (3, 3) intrinsics (refined with the hand-eye chain)
    T_base_camera: np.ndarray  # (4, 4)
    folder: Path

    def errors(self, T_base_camera_true: np.ndarray) -> dict[str, float]:
        """Rotation (deg) and translation (mm) error against the true camera pose."""
        d = invert_transform(T_base_camera_true) @ self.T_base_camera
        return {
            "rotation_deg": round(rotation_error_deg(np.eye(3), d[:3, :3]), 4),
            "translation_mm": round(float(np.linalg.norm(d[:3, 3])) * 1000, 3),
        }


def _cli(args: list[str]) -> None:
    """Run a calibration subcommand quietly; raise with its message if it fails."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        code = calibration_cli(args)
    if code != 0:
        raise RuntimeError(f"calibration {args[0]} failed: {buf.getvalue().strip().splitlines()[-1:]}")


def calibrate(folder: Path, poses: int, seed: int) -> Calibration:
    """Capture chessboard views in the simulated workcell and calibrate.

    A finished calibration in ``folder`` made with the same ``poses`` and ``seed`` is reused.
    """
    handeye = folder / "handeye.json"
    params = {"poses": poses, "seed": seed}
    stamp = folder / "params.json"
    if not (handeye.exists() and stamp.exists() and json.loads(stamp.read_text()) == params):
        cap = folder / "capture"
        board = ["--board", "9x6", "--square", "0.03"]
        _cli(["capture-sim", "--out", str(cap), "--poses", str(poses), "--seed", str(seed), "--quiet", "--overwrite"])
        _cli(["intrinsics", "--images", str(cap / "images"), *board, "--out", str(folder / "camera.json"),
              "--quiet", "--overwrite"])  # fmt: skip
        _cli(["handeye", "--images", str(cap / "images"), "--robot-poses", str(cap / "robot_poses.json"),
              "--camera", str(folder / "camera.json"), *board, "--refine-intrinsics", "--out", str(handeye),
              "--quiet", "--overwrite"])  # fmt: skip
        write_json_atomic(stamp, params)
    report = json.loads(handeye.read_text())
    K = np.asarray(report.get("camera_refined", report["camera"])["K"], dtype=np.float64)
    return Calibration(K, load_handeye(handeye), folder)


class Perception:
    """Detector + pose estimator behind the calibrated camera."""

    def __init__(self, calib: Calibration, weights: str = "", min_score: float = 0.5) -> None:
        from detector import Detector

        self.calib = calib
        self.detector = Detector.load(weights) if weights else Detector.load()
        self.min_score = min_score

    def detections(self, capture: Capture) -> list[Any]:
        """Detector output ``(bbox_xyxy, score, category_id)`` above the score threshold."""
        return [d for d in self.detector.detect(capture.rgb) if d[1] >= self.min_score]

    def estimate(self, capture: Capture) -> list[Any]:
        """Clamp poses (pose.ObjectPose) in the base frame from one capture."""
        from pose import estimate

        dets = self.detections(capture)
        if not dets:
            return []
        return list(estimate(dets, capture.depth, self.calib.K, self.calib.T_base_camera, method="robust"))
