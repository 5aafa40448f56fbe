"""The procedures behind the CLI, called as a library (as the demo does): the same files as the CLI's."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from calibration.board import Chessboard
from calibration.bundle import BundleConfig
from calibration.cli import main
from calibration.errors import CalibrationError
from calibration.io import write_json
from calibration.pipeline import (
    Detections,
    intrinsics_report,
    run_handeye_images,
    run_intrinsics,
    write_handeye_viz,
    write_intrinsics_viz,
)
from tests.calibration.conftest import N_POSES, SimCapture


def test_the_library_writes_byte_for_byte_what_the_cli_writes(sim_capture: SimCapture, tmp_path: Path) -> None:
    images, poses = sim_capture.out / "images", sim_capture.out / "robot_poses.json"
    cli, lib = tmp_path / "cli", tmp_path / "lib"
    lib.mkdir()
    camera = cli / "camera.json"
    board_args = ["--board", "9x6", "--square", "0.03", "--quiet"]
    assert main(["intrinsics", "--images", str(images), "--out", str(camera), "--no-viz", *board_args]) == 0
    args = ["handeye", "--images", str(images), "--robot-poses", str(poses), "--camera", str(camera)]
    assert main([*args, "--refine-intrinsics", "--out", str(cli / "handeye.json"), *board_args]) == 0

    board = Chessboard(9, 6, 0.03)
    intrinsics, detections = run_intrinsics(images, board, progress=False)
    write_json(lib / "camera.json", intrinsics_report(intrinsics, board))
    write_intrinsics_viz(lib / "camera_viz", detections, board, intrinsics, overwrite=False)
    # the CLI's camera.json: its path is recorded in handeye.json as the camera's source; the corners
    # found by the intrinsics are not detected again (as in the demo), and nothing changes
    run = run_handeye_images(
        images, poses, camera, board, progress=False, bundle=BundleConfig(intrinsics=True), found=detections
    )
    write_json(lib / "handeye.json", run.report)
    assert write_handeye_viz(lib / "handeye_viz", run, overwrite=False) == N_POSES

    assert (lib / "camera.json").read_bytes() == camera.read_bytes()
    assert (lib / "handeye.json").read_bytes() == (cli / "handeye.json").read_bytes()
    assert sorted(p.name for p in (lib / "camera_viz").iterdir()) == [f"{i:03d}_overlay.png" for i in range(N_POSES)]
    pictures = sorted(p.name for p in (lib / "handeye_viz").iterdir())
    assert pictures == [f"{i:03d}_reprojection.png" for i in range(N_POSES)] + ["handeye.rrd"]
    assert run.K is not None and run.K.shape == (3, 3) and run.T_base_gripper.shape == (N_POSES, 4, 4)


def test_corners_found_in_other_images_are_refused(sim_capture: SimCapture, tmp_path: Path) -> None:
    images, poses = sim_capture.out / "images", sim_capture.out / "robot_poses.json"
    board = Chessboard(9, 6, 0.03)
    intrinsics, detections = run_intrinsics(images, board, progress=False)
    write_json(tmp_path / "camera.json", intrinsics_report(intrinsics, board))
    fewer: Detections = replace(detections, files=detections.files[1:])
    with pytest.raises(CalibrationError, match="other images"):
        run_handeye_images(images, poses, tmp_path / "camera.json", board, progress=False, found=fewer)
