"""Pictures of the estimates: a PNG overlay and a rerun recording.

The PNG draws, on the colour image, each detection's box (orange: on rail, cyan: off
rail), the depth pixels the method used (yellow dots), the estimated clamp frame
(x red, y green, z blue, 25 mm axes, projected with ``K`` and ``T_camera_base``) and,
when the labels are known, the true frame (thin white axes) with the position error;
under the image, a strip of 4x magnified tiles, one per detection, shows the same.

The rerun recording (``rerun FILE.rrd``) logs per image, in the base frame (z up):
``world/camera`` (pinhole and image), ``world/points`` (the back-projected depth,
coloured), ``world/used`` (the used points, highlighted), ``world/estimated/<i>`` and
``world/truth/<i>`` (clamp frames as axes).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from common.images import write_png_atomic
from common.recording import log_camera_view, rerun_recording
from common.types import FloatArray
from dataset import Annotation
from geometry.camera import depth_to_points, project, rescale_pixels
from geometry.transforms import invert_transform, transform_points
from pose.records import Detection, ObjectPose

BOX_COLORS = {1: (255, 150, 0), 2: (0, 200, 255)}
"""RGB box colour per category (1 on rail, 2 off rail); others white."""
AXIS_COLORS = ((255, 40, 40), (40, 220, 40), (60, 110, 255))
"""RGB colours of the x, y, z axes."""
AXIS_LENGTH = 0.025
"""Drawn axis length (m)."""


def _axes_px(T_base_object: FloatArray, K: FloatArray, T_camera_base: FloatArray) -> FloatArray | None:
    """Pixels (4, 2) of a frame's origin and axis tips, or None when behind the camera."""
    pts = np.vstack([np.zeros(3), np.eye(3) * AXIS_LENGTH])
    cam = transform_points(T_camera_base @ T_base_object, pts)
    if np.any(cam[:, 2] <= 1e-3):
        return None
    return project(cam, K)


def _draw_axes(img: NDArray[np.uint8], uv: FloatArray, thickness: int, colors: Sequence[tuple[int, int, int]]) -> None:
    o = tuple(int(round(v)) for v in uv[0])
    for k in range(3):
        tip = tuple(int(round(v)) for v in uv[k + 1])
        cv2.line(img, o, tip, colors[k], thickness, cv2.LINE_AA)  # type: ignore[call-overload]


def draw_overlay(
    rgb: NDArray[np.uint8],
    K: FloatArray,
    T_base_camera: FloatArray,
    detections: Sequence[Detection],
    poses: Sequence[ObjectPose],
    truths: Sequence[Annotation] = (),
    matches: dict[int, int] | None = None,
) -> NDArray[np.uint8]:
    """The colour image (H, W, 3) with boxes, used pixels, estimated and true frames drawn.

    ``matches`` maps a detection index to the index of its true clamp in ``truths``.
    """
    img = np.ascontiguousarray(rgb.copy())
    T_camera_base = invert_transform(T_base_camera)
    for det in detections:
        x1, y1, x2, y2 = (int(round(v)) for v in det.bbox_xyxy)
        cv2.rectangle(img, (x1, y1), (x2, y2), BOX_COLORS.get(det.category_id, (255, 255, 255)), 1)
    for g in truths:
        uv = _axes_px(g.require_pose(), K, T_camera_base)
        if uv is not None:
            _draw_axes(img, uv, 1, [(255, 255, 255)] * 3)
    for pose in poses:
        if pose.pixels is not None and len(pose.pixels):
            img[pose.pixels[:, 0], pose.pixels[:, 1]] = (255, 255, 0)
        uv = _axes_px(pose.T_base_object, K, T_camera_base)
        if uv is None:
            continue
        if pose.has_yaw:
            _draw_axes(img, uv, 2, AXIS_COLORS)
        else:
            cv2.drawMarker(img, tuple(int(round(v)) for v in uv[0]), (255, 0, 255), cv2.MARKER_CROSS, 8, 2)
        if matches and pose.detection_index in matches and truths:
            g = truths[matches[pose.detection_index]]
            err = 1000.0 * float(np.linalg.norm(pose.position - g.require_pose()[:3, 3]))
            x1, y1 = (int(round(v)) for v in pose.bbox_xyxy[:2])
            cv2.putText(img, f"{err:.1f}mm", (x1, max(8, y1 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (255, 255, 255), 1)
    if not detections:
        return img
    # magnified tiles, one per detection (up to a row's worth), under the image
    by_det = {p.detection_index: p for p in poses}
    tiles = []
    for i, det in enumerate(detections[: max(1, img.shape[1] // (TILE * ZOOM))]):
        b = det.bbox_xyxy
        truth = truths[matches[i]] if matches and i in matches and truths else None
        tiles.append(_tile(rgb, ((b[0] + b[2]) / 2, (b[1] + b[3]) / 2), K, T_camera_base, by_det.get(i), truth))
    strip = np.zeros((TILE * ZOOM, img.shape[1], 3), dtype=np.uint8)
    for k, t in enumerate(tiles):
        strip[: t.shape[0], k * TILE * ZOOM : k * TILE * ZOOM + t.shape[1]] = t
    return np.vstack([img, strip])


ZOOM = 4
"""Magnification of the per-detection tiles under the overlay."""
TILE = 40
"""Side of the image window (pixels) shown in a tile, before magnification."""


def _tile(
    rgb: NDArray[np.uint8],
    centre: tuple[float, float],
    K: FloatArray,
    T_camera_base: FloatArray,
    pose: ObjectPose | None,
    truth: Annotation | None,
) -> NDArray[np.uint8]:
    """A ``ZOOM``-times magnified window around ``centre`` (u, v) with the used pixels and frames drawn."""
    h, w = rgb.shape[:2]
    u0 = int(np.clip(round(centre[0]) - TILE // 2, 0, max(0, w - TILE)))
    v0 = int(np.clip(round(centre[1]) - TILE // 2, 0, max(0, h - TILE)))
    crop = rgb[v0 : v0 + TILE, u0 : u0 + TILE]
    big: NDArray[np.uint8] = np.ascontiguousarray(
        cv2.resize(crop, None, fx=ZOOM, fy=ZOOM, interpolation=cv2.INTER_NEAREST), dtype=np.uint8
    )

    def scaled(uv: FloatArray) -> FloatArray:
        return rescale_pixels(uv - np.array([u0, v0]), ZOOM)

    if pose is not None and pose.pixels is not None:
        for r, c in pose.pixels:
            if v0 <= r < v0 + TILE and u0 <= c < u0 + TILE:
                y, x = (r - v0) * ZOOM + ZOOM // 2, (c - u0) * ZOOM + ZOOM // 2
                cv2.circle(big, (int(x), int(y)), 1, (255, 255, 0), -1)
    if truth is not None:
        uv = _axes_px(truth.require_pose(), K, T_camera_base)
        if uv is not None:
            _draw_axes(big, scaled(uv), 1, [(255, 255, 255)] * 3)
    if pose is not None:
        uv = _axes_px(pose.T_base_object, K, T_camera_base)
        if uv is not None and pose.has_yaw:
            _draw_axes(big, scaled(uv), 2, AXIS_COLORS)
        elif uv is not None:
            o = tuple(int(round(v)) for v in scaled(uv)[0])
            cv2.drawMarker(big, o, (255, 0, 255), cv2.MARKER_CROSS, 12, 2)  # type: ignore[call-overload]
    return big


def write_overlay(path: str | os.PathLike[str], image: NDArray[np.uint8]) -> Path:
    """Write an overlay PNG atomically and return its path."""
    p = Path(path)
    write_png_atomic(p, image)
    return p


class Recording:
    """A rerun recording written to a temporary file and moved into place by :meth:`close`."""

    def __init__(self, path: str | os.PathLike[str], max_points: int = 40000) -> None:
        import rerun as rr

        self.rr = rr
        self.path = Path(path)
        self.max_points = max_points
        self._saving = rerun_recording(self.path, "tidybot-pose")
        self.rec = self._saving.__enter__()
        self.step = 0

    def log_image(
        self,
        rgb: NDArray[np.uint8],
        depth: FloatArray,
        K: FloatArray,
        T_base_camera: FloatArray,
        poses: Sequence[ObjectPose],
        truths: Sequence[Annotation] = (),
    ) -> None:
        """Log one image: camera, point cloud, used points, estimated and true frames."""
        rr, rec = self.rr, self.rec
        rec.set_time("image", sequence=self.step)
        self.step += 1
        log_camera_view(rec, rgb, depth, K, T_base_camera, self.max_points)
        T = T_base_camera
        used = [p.pixels for p in poses if p.pixels is not None and len(p.pixels)]
        if used:
            uv = np.concatenate(used)
            used_pts, _ = depth_to_points(depth, K, _mask(depth.shape, uv))
            rec.log("world/used", rr.Points3D(transform_points(T, used_pts), colors=(255, 255, 0), radii=0.0015))
        else:
            rec.log("world/used", rr.Clear(recursive=False))
        for name in ("world/estimated", "world/truth"):
            rec.log(name, rr.Clear(recursive=True))
        for i, p in enumerate(poses):
            To = p.T_base_object
            rec.log(f"world/estimated/{i}", rr.Transform3D(translation=To[:3, 3], mat3x3=To[:3, :3]))
            rec.log(f"world/estimated/{i}", rr.TransformAxes3D(0.03 if p.has_yaw else 0.01))
        for i, g in enumerate(truths):
            Tg = g.require_pose()
            rec.log(f"world/truth/{i}", rr.Transform3D(translation=Tg[:3, 3], mat3x3=Tg[:3, :3]))
            rec.log(f"world/truth/{i}", rr.TransformAxes3D(0.02))

    def close(self) -> Path:
        """Flush and move the recording into place; returns its path."""
        self._saving.__exit__(None, None, None)
        return self.path


def _mask(shape: tuple[int, ...], pixels: NDArray[np.intp]) -> NDArray[np.bool_]:
    m = np.zeros(shape[:2], dtype=bool)
    m[pixels[:, 0], pixels[:, 1]] = True
    return m
