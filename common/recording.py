"""Rerun recordings: saved atomically (a ``.rrd`` file appears complete under its name or not at all), and the
workstation camera's view logged the same way by every package (world frame = robot base, z up, metres)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from common.files import atomic_path
from geometry.camera import depth_to_points
from geometry.transforms import transform_points


@contextmanager
def rerun_recording(
    path: str | os.PathLike[str], application_id: str, root: str = "world", overwrite: bool = True
) -> Iterator[Any]:
    """A rerun ``RecordingStream`` saving to ``path``, with the entity ``root`` declared right-handed z up.

    The stream writes to a temporary file beside ``path`` that is moved onto it when the block ends
    without an error, and removed otherwise.  ``overwrite=False`` refuses an existing ``path`` before
    anything is recorded.
    """
    import rerun as rr

    with atomic_path(Path(path), overwrite) as tmp:
        rec = rr.RecordingStream(application_id)
        rec.save(str(tmp))
        try:
            rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
            yield rec
            rec.flush()
        finally:
            rec.disconnect()


def log_camera_view(
    rec: Any, rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_camera: np.ndarray, max_points: int = 40000
) -> None:
    """Log a camera view: ``world/camera`` (pose, pinhole, image) and ``world/points`` (its depth in the world).

    ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) m along the optical axis (0 = no
    reading), ``K`` (3, 3), ``T_world_camera`` (4, 4); at most ``max_points``
    evenly spaced points, coloured from the image.
    """
    import rerun as rr

    T = np.asarray(T_world_camera, dtype=np.float64)
    h, w = rgb.shape[:2]
    rec.log("world/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
    rec.log("world/camera/image", rr.Pinhole(image_from_camera=K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF))
    rec.log("world/camera/image", rr.Image(rgb))
    pts, pix = depth_to_points(depth, K)
    if len(pts) > max_points:
        keep = np.linspace(0, len(pts) - 1, max_points).astype(int)
        pts, pix = pts[keep], pix[keep]
    rec.log("world/points", rr.Points3D(transform_points(T, pts), colors=rgb[pix[:, 0], pix[:, 1]], radii=0.0015))
