"""Pictures of a calibration: reprojection overlays (PNG) and a rerun recording (.rrd).

Overlay colours: detected corners are green circles, corners reprojected
through the calibration are red crosses; the first corner (the board
origin) is marked with a larger circle, so an order flip shows at once.

The rerun recording holds, in the robot base frame (entity ``base``): the
camera (pose, pinhole, the image of each view on the ``view`` timeline), the
board seen through the camera and through the robot for each view, and the
robot's TCP frames.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from common.files import replace_dir, temporary_dir_beside
from common.recording import rerun_recording
from common.types import FloatArray
from geometry.transforms import transform_points

GREEN, RED, ORANGE = (60, 200, 60), (230, 40, 40), (255, 140, 0)  # RGB


def draw_overlay(
    image: NDArray[np.uint8],
    detected: FloatArray | None,
    reprojected: FloatArray | None,
    caption: str,
    ok: bool = True,
) -> NDArray[np.uint8]:
    """An RGB copy of ``image`` (RGB or grey) with detected (m, 2) and reprojected (m, 2) corners and a caption."""
    out = image.copy() if image.ndim == 3 else np.asarray(cv2.cvtColor(image, cv2.COLOR_GRAY2RGB), dtype=np.uint8)
    scale = max(1, int(round(max(out.shape[:2]) / 640)))
    if detected is not None:
        for k, (u, v) in enumerate(detected):
            cv2.circle(out, (int(round(u)), int(round(v))), (6 if k == 0 else 3) * scale, GREEN, scale, cv2.LINE_AA)
    if reprojected is not None:
        for u, v in reprojected:
            if np.isfinite(u) and np.isfinite(v):
                cv2.drawMarker(out, (int(round(u)), int(round(v))), RED, cv2.MARKER_CROSS, 6 * scale, scale)
    cv2.putText(out, caption, (8, 20 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (0, 0, 0), 3 * scale, cv2.LINE_AA)
    color = (255, 255, 255) if ok else ORANGE
    cv2.putText(out, caption, (8, 20 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, color, scale, cv2.LINE_AA)
    return out


def write_picture_dir(path: Path, overwrite: bool, fill: Callable[[Path], None]) -> None:
    """Build a folder of pictures with ``fill(tmp)`` under a temporary name beside ``path``, then move it
    into place: ``path`` is at every moment the old folder, the new one or absent; an existing one is
    replaced only with ``overwrite``."""
    tmp = temporary_dir_beside(path)
    try:
        fill(tmp)
        replace_dir(tmp, path, overwrite)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _axes(rec: object, path: str, T: FloatArray, length: float) -> None:
    import rerun as rr

    origins = np.repeat(T[None, :3, 3], 3, axis=0)
    rec.log(  # type: ignore[attr-defined]
        path,
        rr.Arrows3D(origins=origins, vectors=(T[:3, :3] * length).T, colors=[[255, 0, 0], [0, 255, 0], [0, 0, 255]]),
    )


def write_recording(
    path: Path,
    T_base_camera: FloatArray,
    K: FloatArray | None,
    image_size: tuple[int, int] | None,
    T_base_gripper: FloatArray,
    T_gripper_board: FloatArray,
    T_camera_board: FloatArray,
    board_points: FloatArray,
    images: Sequence[NDArray[np.uint8]] | None = None,
    names: Sequence[str] | None = None,
) -> None:
    """Save a rerun recording (see the module docstring) to ``path``, atomically.

    Parameters
    ----------
    T_base_camera : (4, 4)
    K : (3, 3) and image_size : (w, h), or None when unknown (pose pairs only: no pinhole is drawn)
    T_base_gripper : (n, 4, 4) robot poses; T_gripper_board : (4, 4)
    T_camera_board : (n, 4, 4) board poses measured by the camera
    board_points : (m, 3) board-frame points drawn for each view
    images : optional RGB images (H, W, 3) of the views, shown in the camera
    """
    import rerun as rr

    with rerun_recording(path, "tidybot_calibration", root="base") as rec:
        _axes(rec, "base/origin", np.eye(4), 0.2)
        rec.log(
            "base/camera",
            rr.Transform3D(translation=T_base_camera[:3, 3], mat3x3=T_base_camera[:3, :3]),
            static=True,
        )
        _axes(rec, "base/camera_axes", T_base_camera, 0.1)
        if K is not None and image_size is not None:
            rec.log(
                "base/camera/image",
                rr.Pinhole(image_from_camera=K, resolution=list(image_size), camera_xyz=rr.ViewCoordinates.RDF),
                static=True,
            )
        tcp = T_base_gripper[:, :3, 3]
        rec.log("base/tcp_path", rr.LineStrips3D([tcp], colors=[[200, 200, 200]]), static=True)
        for i in range(len(T_base_gripper)):
            rec.set_time("view", sequence=i)
            _axes(rec, "base/tcp", T_base_gripper[i], 0.08)
            via_cam = transform_points(T_base_camera @ T_camera_board[i], board_points)
            via_robot = transform_points(T_base_gripper[i] @ T_gripper_board, board_points)
            rec.log("base/board_via_camera", rr.Points3D(via_cam, colors=[[60, 200, 60]], radii=0.003))
            rec.log("base/board_via_robot", rr.Points3D(via_robot, colors=[[230, 40, 40]], radii=0.002))
            if images is not None and K is not None:
                rec.log("base/camera/image", rr.Image(np.ascontiguousarray(images[i])).compress(jpeg_quality=85))
            if names is not None:
                rec.log("view_name", rr.TextLog(str(names[i])))
