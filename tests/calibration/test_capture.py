"""Simulated capture: real SAPIEN renders whose corners land where OpenCV's K and the ground truth put them."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from calibration.capture import CaptureConfig, degrade, simulate
from calibration.cli import main
from calibration.corners import detect_corners
from calibration.handeye import motion_summary
from calibration.poses import PoseConfig, collision_free
from calibration.render import WINDOW_MARGIN_PX, WINDOW_STEP_PX
from geometry.camera import project
from geometry.transforms import invert_transform, rotation_error_deg, transform_points
from sim import robot as rb
from tests.calibration.conftest import N_POSES, SimCapture


def test_rendered_corners_match_the_projection_to_sub_pixel(sim_capture: SimCapture) -> None:
    cap, board = sim_capture.capture, sim_capture.config.board
    gt = sim_capture.ground_truth
    K, X, Y = np.asarray(gt["K"]), np.asarray(gt["T_base_camera"]), np.asarray(gt["T_gripper_board"])
    np.testing.assert_allclose(K, sim_capture.config.camera.K())
    errs = []
    for img, T_bg in zip(cap.images, cap.T_base_gripper):
        found = detect_corners(img, board)
        assert found is not None
        uv = project(transform_points(invert_transform(X) @ T_bg @ Y, board.object_points()), K)
        errs.append(np.linalg.norm(found - uv, axis=1))
    e = np.concatenate(errs)
    assert e.mean() < 0.1 and e.max() < 0.5  # render + detector error, pixels


def test_the_supersampled_window_locates_corners_as_a_wholly_supersampled_picture(sim_capture: SimCapture) -> None:
    scene, board = sim_capture.scene, sim_capture.config.board
    W, H = sim_capture.config.camera.width, sim_capture.config.camera.height
    gaps = []
    for q in sim_capture.capture.qpos[:4]:
        T_world_board = scene.set_qpos(q)
        u0, v0, w, h = scene.window(T_world_board)
        uv = scene.corner_pixels(T_world_board)
        assert w % WINDOW_STEP_PX == 0 and h % WINDOW_STEP_PX == 0 and w * h < W * H / 2
        assert np.all(uv - [u0, v0] >= WINDOW_MARGIN_PX - 0.5) and np.all([u0 + w, v0 + h] - uv >= WINDOW_MARGIN_PX)
        windowed, whole = scene.render(T_world_board), scene.render(T_world_board, (0, 0, W, H))
        assert scene.board_unoccluded(windowed, T_world_board) and scene.board_unoccluded(whole, T_world_board)
        outside = np.ones((H, W), bool)
        outside[v0 : v0 + h, u0 : u0 + w] = False
        assert np.abs(windowed.rgb.astype(int) - whole.rgb)[outside].mean() < 8.0  # the same scene, aliased
        found, reference = detect_corners(windowed.rgb, board), detect_corners(whole.rgb, board)
        assert found is not None and reference is not None
        gaps.append(np.linalg.norm(found - reference, axis=1))
    # a rasterised edge pixel may flip between the two cameras' projections: hundredths of a pixel
    assert np.median(np.concatenate(gaps)) < 0.01 and np.max(np.concatenate(gaps)) < 0.2


def test_capture_files_agree_with_the_robot_model(sim_capture: SimCapture) -> None:
    out = sim_capture.out
    images = sorted((out / "images").glob("*.png"))
    assert len(images) == N_POSES and cv2.imread(str(images[0])).shape == (480, 640, 3)
    poses = json.loads((out / "robot_poses.json").read_text())["poses"]
    gt = sim_capture.ground_truth
    assert [p["image"] for p in poses] == [f.name for f in images] == gt["images"]
    for p, q in zip(poses, gt["qpos"]):
        np.testing.assert_allclose(p["T_base_gripper"], rb.tcp_pose(np.asarray(q)), atol=1e-12)
    assert gt["dist"] == [0.0] * 5 and gt["board"] == {"cols": 9, "rows": 6, "square": 0.03}


def test_poses_are_diverse_reachable_and_collision_free(sim_capture: SimCapture) -> None:
    cap, cfg = sim_capture.capture, sim_capture.config
    s = motion_summary(cap.T_base_gripper)
    assert s["median_rotation_deg"] > 20.0 and s["axis_spread"] > 0.3  # tens of degrees, several axes
    R = cap.T_base_gripper[:, :3, :3]
    closest = min(rotation_error_deg(R[i], R[j]) for i in range(len(R)) for j in range(i + 1, len(R)))
    assert closest >= PoseConfig().min_separation_deg - 1e-6
    lim = rb.joint_limits()
    for q, T_bg in zip(cap.qpos, cap.T_base_gripper):
        assert np.all(q >= lim[:, 0] - 1e-6) and np.all(q <= lim[:, 1] + 1e-6)
        assert collision_free(q, T_bg @ cap.T_gripper_board, cfg.board, cfg.plate, cfg.poses)


def test_degrade_blurs_then_adds_noise() -> None:
    img = np.zeros((40, 40, 3), np.uint8)
    img[:, 20:] = 200
    rng = np.random.default_rng(0)
    assert np.array_equal(degrade(img, rng, 0.0, 0.0), img)
    blurred = degrade(img, rng, 0.0, 2.0)
    assert 0 < blurred[20, 19, 0] < 200 and blurred[20, 0, 0] == 0
    noisy = degrade(img, np.random.default_rng(1), 3.0, 0.0).astype(float) - img
    assert 2.5 < noisy[:, 20:].std() < 3.5


def test_noise_and_blur_keep_the_board_detectable(sim_capture: SimCapture) -> None:
    cfg = CaptureConfig(n_poses=2, seed=11, noise_std=4.0, blur_sigma=0.8)
    cap = simulate(cfg, scene=sim_capture.scene, progress=False)
    for img in cap.images:
        assert detect_corners(img, cfg.board) is not None


def test_capture_sim_cli_writes_atomically_and_refuses_to_overwrite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cap"
    args = ["capture-sim", "--out", str(out), "--poses", "2", "--seed", "4", "--supersample", "1", "--quiet"]
    assert main(args) == 0
    assert sorted(p.name for p in (out / "images").iterdir()) == ["000.png", "001.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cap"]  # no temporary left behind
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "already exists" in err and "--overwrite" in err
