"""The library call: detections + depth + camera -> clamp poses in the robot base frame.

    >>> poses = estimate(detector.detect(rgb), depth_m, K, T_base_camera, method="robust")

Inputs are checked once here; a problem with the whole image raises
:class:`~pose.errors.PoseError`, a problem with one detection skips it with a
stated reason (:func:`estimate_detailed` returns the reasons).  No method ever
returns a pose with a NaN in it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray
from geometry.camera import check_intrinsics, depth_to_points
from geometry.transforms import check_transform, invert_transform, rotated_std, transform_points
from pose.baseline import estimate_center
from pose.config import RobustConfig
from pose.errors import PoseError
from pose.points import box_problem
from pose.records import DepthView, ObjectPose, Skipped, as_detection
from pose.robust import estimate_robust
from pose.support import fit_table, levelling

METHODS = ("center", "center_table", "robust_noicp", "robust")
"""``center``: the thesis baseline; ``center_table``: the same with z from the known support height;
``robust_noicp``: the robust method without ICP (centre + near-surface correction + PCA yaw);
``robust``: the robust method with ICP against the clamp mesh."""

MAX_DEPTH_M = 20.0
"""A median depth beyond this is not metres (millimetres passed by mistake?)."""


def check_depth(depth_m: ArrayLike, image_size: tuple[int, int] | None = None) -> FloatArray:
    """Metric depth (H, W) as float64 with every invalid reading (NaN, inf, <= 0) set to 0.

    Parameters
    ----------
    depth_m : array-like, shape (H, W)
        Depth Z along the optical axis, metres.
    image_size : (width, height), optional
        Size of the colour image the detections come from; must match the depth image.

    Raises
    ------
    PoseError
        For another shape, a size that differs from ``image_size``, or values that look like millimetres.
    """
    d = np.asarray(depth_m)
    if d.ndim != 2 or d.size == 0:
        raise PoseError(f"depth_m: expected a 2-D (H, W) depth image in metres, got shape {d.shape}")
    if not (np.issubdtype(d.dtype, np.floating) or np.issubdtype(d.dtype, np.integer)):
        raise PoseError(f"depth_m: expected numbers, got dtype {d.dtype}")
    if image_size is not None:
        w, h = (int(v) for v in image_size)
        if (d.shape[1], d.shape[0]) != (w, h):
            raise PoseError(
                f"depth_m is {d.shape[1]}x{d.shape[0]} but the colour image is {w}x{h}: "
                "expected a depth image registered to the colour image"
            )
    out = d.astype(np.float64)
    out[~np.isfinite(out) | (out <= 0)] = 0.0
    valid = out[out > 0]
    if valid.size and float(np.median(valid)) > MAX_DEPTH_M:
        raise PoseError(
            f"depth_m: median depth {float(np.median(valid)):.1f} is not metres (millimetres? divide by 1000)"
        )
    return out


def make_view(
    depth_m: ArrayLike, K: ArrayLike, T_base_camera: ArrayLike, image_size: tuple[int, int] | None = None
) -> DepthView:
    """Check depth, intrinsics and camera pose; raise :class:`PoseError` naming what is wrong."""
    depth = check_depth(depth_m, image_size)
    try:
        k = check_intrinsics(K)
        T = check_transform(T_base_camera, "T_base_camera")
    except ValueError as exc:
        raise PoseError(str(exc)) from None
    return DepthView(depth, k, T, invert_transform(T))


def _unlevel(pose: ObjectPose, T_base_level: FloatArray) -> ObjectPose:
    """A pose estimated in the levelled frame, expressed in the base frame again."""
    R = T_base_level[:3, :3]
    # the support surface's height under the clamp
    under = np.array([*pose.T_base_object[:2, 3], pose.info.get("support_z", 0.0), 1.0])
    info = {**pose.info, "support_z": float((T_base_level @ under)[2])}
    std = rotated_std(R, pose.position_std)
    return replace(pose, T_base_object=T_base_level @ pose.T_base_object, position_std=std, info=info)


def _finite(pose: ObjectPose) -> bool:
    return bool(np.all(np.isfinite(pose.T_base_object)) and np.all(np.isfinite(pose.position_std)))


def estimate_detailed(
    detections: Sequence[Any],
    depth_m: ArrayLike,
    K: ArrayLike,
    T_base_camera: ArrayLike,
    method: str = "robust",
    config: RobustConfig | None = None,
    image_size: tuple[int, int] | None = None,
) -> tuple[list[ObjectPose], list[Skipped]]:
    """Poses of the detections that gave one, and the skipped detections with their reasons.

    Parameters
    ----------
    detections : sequence of Detection or (bbox_xyxy (4,), score, category_id[, mask (H, W)]) tuples
        Boxes in pixels of the depth image (pixel-edge convention, like COCO), e.g.
        ``detector.Detector.detect`` output; ``category_id`` 1 = on rail, 2 = off rail.
    depth_m : (H, W) metric depth registered to the colour image, metres; 0 / NaN = no reading.
    K : (3, 3) intrinsics.  T_base_camera : (4, 4) rigid camera pose in the robot base frame.
    method : one of :data:`METHODS`.
    config : the robust method's configuration (defaults: :class:`~pose.config.RobustConfig`).
    image_size : (width, height) of the colour image, checked against the depth image.
    """
    if method not in METHODS:
        raise PoseError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    view = make_view(depth_m, K, T_base_camera, image_size)
    cfg = config or RobustConfig()
    if method == "robust_noicp":
        cfg = replace(cfg, fit=replace(cfg.fit, icp=False))
    if cfg.support.table not in ("known", "ransac"):
        raise PoseError(f"support table {cfg.support.table!r}: expected 'known' (workcell model) or 'ransac'")
    dets = []
    for i, item in enumerate(detections):
        try:
            dets.append(as_detection(item, i))
        except ValueError as exc:
            raise PoseError(str(exc)) from None
    poses: list[ObjectPose] = []
    skipped: list[Skipped] = []
    T_level_base: FloatArray | None = None
    if cfg.support.table == "ransac" and method.startswith("robust"):
        # the table height is not trusted: fit it, and work in a frame where it is z = TABLE_TOP_Z again
        pts, _ = depth_to_points(view.depth, view.K)
        plane = fit_table(transform_points(view.T_base_camera, pts), cfg.support)
        if plane is None:
            reason = f"no near-horizontal table plane found in the depth image (RANSAC, {len(pts)} points)"
            return [], [Skipped(i, reason) for i in range(len(dets))]
        T_level_base = levelling(plane)
        view = DepthView(
            view.depth, view.K, T_level_base @ view.T_base_camera, view.T_camera_base @ invert_transform(T_level_base)
        )
    for i, det in enumerate(dets):
        problem = box_problem(det.bbox_xyxy, view.width, view.height)
        if problem is None and det.mask is not None and det.mask.shape != view.depth.shape:
            problem = f"mask shape {det.mask.shape} differs from the depth image's {view.depth.shape}"
        if problem is not None:
            skipped.append(Skipped(i, problem))
            continue
        if method in ("center", "center_table"):
            res = estimate_center(det, i, view, table_height=method == "center_table", method=method)
        else:
            res = estimate_robust(det, i, view, cfg, method)
        if isinstance(res, ObjectPose) and T_level_base is not None:
            res = _unlevel(res, invert_transform(T_level_base))
        if isinstance(res, ObjectPose) and not _finite(res):
            res = Skipped(i, "the fit did not give a finite pose")
        (poses if isinstance(res, ObjectPose) else skipped).append(res)  # type: ignore[arg-type]
    return poses, skipped


def estimate(
    detections: Sequence[Any],
    depth_m: ArrayLike,
    K: ArrayLike,
    T_base_camera: ArrayLike,
    method: str = "robust",
    config: RobustConfig | None = None,
    image_size: tuple[int, int] | None = None,
) -> list[ObjectPose]:
    """Clamp poses in the robot base frame, one per usable detection; see :func:`estimate_detailed`."""
    return estimate_detailed(detections, depth_m, K, T_base_camera, method, config, image_size)[0]
