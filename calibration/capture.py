"""``capture-sim``: the robot shows the chessboard to the workstation camera in N poses.

Output directory layout::

    DIR/images/000.png ...      the camera images (PNG, RGB, lossless)
    DIR/robot_poses.json        T_base_gripper per image (the TCP pose the robot reports)
    DIR/ground_truth.json       K, zero distortion, T_base_camera, T_gripper_board, qpos per image
                                (for tests and benchmarks only; a real capture has none)

The directory is assembled under a temporary name beside DIR and renamed
into place when complete; an existing DIR is only replaced with
``overwrite``.  Optional image degradations, applied in this order to the
anti-aliased render: Gaussian blur (``blur_sigma`` px) then Gaussian pixel
noise (``noise_std`` grey levels out of 255).
"""

from __future__ import annotations

import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from calibration.board import Chessboard
from calibration.errors import CalibrationError
from calibration.handeye import motion_summary
from calibration.io import write_json
from calibration.poses import PlateConfig, PoseConfig, PoseSampler
from calibration.render import CaptureScene, RenderConfig
from common.files import check_writable, replace_dir, temporary_dir_beside
from common.types import FloatArray
from sim import robot as rb
from sim.workcell import CameraModel


@dataclass(frozen=True)
class CaptureConfig:
    """A simulated capture."""

    n_poses: int = 20  # number of images
    seed: int = 0  # seeds pose sampling, workcell materials and noise
    board: Chessboard = Chessboard(9, 6, 0.03)  # the chessboard on the plate
    noise_std: float = 0.0  # Gaussian pixel noise, grey levels (0-255); 0 = none
    blur_sigma: float = 0.0  # Gaussian blur, pixels; 0 = none
    camera: CameraModel = CameraModel()  # the workstation camera
    plate: PlateConfig = PlateConfig()
    poses: PoseConfig = PoseConfig()
    render: RenderConfig = RenderConfig()
    max_occluded: int = 200  # renders rejected for occlusion before giving up


@dataclass
class Capture:
    """In-memory result of a capture."""

    images: list[NDArray[np.uint8]]  # (H, W, 3) RGB
    T_base_gripper: FloatArray  # (n, 4, 4)
    qpos: FloatArray  # (n, 9)
    K: FloatArray  # (3, 3)
    T_base_camera: FloatArray  # (4, 4)
    T_gripper_board: FloatArray  # (4, 4)
    stats: dict[str, Any] = field(default_factory=dict)


def degrade(img: NDArray[np.uint8], rng: np.random.Generator, noise_std: float, blur_sigma: float) -> NDArray[np.uint8]:
    """Blur then add Gaussian noise to an RGB uint8 image."""
    out = img.astype(np.float32)
    if blur_sigma > 0:
        out = np.asarray(cv2.GaussianBlur(out, (0, 0), blur_sigma), dtype=np.float32)
    if noise_std > 0:
        out = out + rng.normal(0.0, noise_std, out.shape).astype(np.float32)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def simulate(config: CaptureConfig, scene: CaptureScene | None = None, progress: bool = True) -> Capture:
    """Sample poses, render them and return the capture (nothing is written).

    ``scene`` may be passed to reuse one SAPIEN scene (and its compiled
    shaders) across captures; its board, plate and camera must match ``config``.
    """
    if config.n_poses < 1:
        raise CalibrationError(f"--poses: expected at least 1 pose, got {config.n_poses}")
    if config.noise_std < 0 or config.blur_sigma < 0:
        raise CalibrationError("--noise and --blur must be >= 0")
    rng = np.random.default_rng(config.seed)
    if scene is None:
        scene = CaptureScene(config.board, config.plate, config.camera, config=config.render, seed=config.seed)
    size = (config.camera.width, config.camera.height)
    sampler = PoseSampler(rng, config.board, scene.K, size, scene.T_world_camera, scene.ik, config.plate, config.poses)
    images: list[NDArray[np.uint8]] = []
    grippers: list[FloatArray] = []
    qs: list[FloatArray] = []
    occluded = 0
    bar = tqdm(total=config.n_poses, desc="capture-sim", unit="pose", disable=not progress)
    while len(images) < config.n_poses:
        try:
            T_wb, q = sampler.next()
        except RuntimeError as exc:
            raise CalibrationError(f"capture-sim: {exc}") from exc
        T_wb_scene = scene.set_qpos(q)
        picture = scene.render(T_wb_scene)
        if not scene.board_unoccluded(picture, T_wb_scene):
            sampler.kept.pop()
            occluded += 1
            if occluded > config.max_occluded:
                raise CalibrationError(f"capture-sim: {occluded} poses were occluded by the arm; relax PoseConfig")
            continue
        images.append(degrade(picture.rgb, rng, config.noise_std, config.blur_sigma))
        grippers.append(rb.tcp_pose(q))
        qs.append(q)
        bar.update(1)
    bar.close()
    T_bg = np.stack(grippers)
    stats = {"rejections": dict(sampler.rejections, occluded=occluded), **motion_summary(T_bg)}
    return Capture(images, T_bg, np.stack(qs), scene.K, scene.T_world_camera.copy(), scene.T_tcp_board.copy(), stats)


def write_capture(capture: Capture, config: CaptureConfig, out: Path, overwrite: bool = False) -> Path:
    """Write images, robot_poses.json and ground_truth.json into ``out`` atomically (as a whole directory)."""
    out = check_writable(out, overwrite)
    tmp = temporary_dir_beside(out)
    try:
        (tmp / "images").mkdir()
        names = []
        for i, img in enumerate(capture.images):
            name = f"{i:03d}.png"
            if not cv2.imwrite(str(tmp / "images" / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
                raise CalibrationError(f"cannot write {tmp / 'images' / name}")
            names.append(name)
        write_json(
            tmp / "robot_poses.json",
            {
                "description": "T_base_gripper per image: the TCP pose (gripper -> robot base), metres",
                "gripper_link": rb.TCP_LINK,
                "poses": [{"image": n, "T_base_gripper": T} for n, T in zip(names, capture.T_base_gripper)],
            },
        )
        b = config.board
        write_json(
            tmp / "ground_truth.json",
            {
                "description": "simulation ground truth, for tests and benchmarks only",
                "K": capture.K,
                "dist": [0.0] * 5,
                "image_size": [config.camera.width, config.camera.height],
                "T_base_camera": capture.T_base_camera,
                "T_gripper_board": capture.T_gripper_board,
                "board": {"cols": b.cols, "rows": b.rows, "square": b.square},
                "images": names,
                "qpos": capture.qpos,
                "seed": config.seed,
                "noise_std": config.noise_std,
                "blur_sigma": config.blur_sigma,
                "render": asdict(config.render),
                "stats": capture.stats,
            },
        )
        replace_dir(tmp, out, overwrite)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return out
