"""What the robot knows of its table: a calibrated camera, the detector and the pose estimator.

The demo calibrates the workstation camera with the procedures behind the
toolkit's own CLI (:mod:`calibration.pipeline`: capture-sim, intrinsics,
handeye --refine-intrinsics), writing the files a user's run writes, and from
then on sees the table only through that calibration: detections from the
shipped detector, depth from the noisy sensor, clamp poses from :mod:`pose`.

A look may hand in what the look before it kept (:class:`Known`): a detection
whose box, with a margin around it, shows the same pixels as in that look's
picture keeps its earlier estimate instead of being fitted again (nothing
there moved; the fit costs 50-100 ms a box).
"""

from __future__ import annotations

import json
from copy import copy
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from calibration import load_handeye
from common.files import write_json_atomic
from geometry.transforms import invert_transform, transform_error, transform_points
from sim.world import Capture


@dataclass(frozen=True)
class Calibration:
    """The calibrated workstation camera."""

    K: np.ndarray  # (3, 3) intrinsics (refined with the hand-eye chain)
    T_base_camera: np.ndarray  # (4, 4)
    folder: Path

    def errors(self, T_base_camera_true: np.ndarray) -> dict[str, float]:
        """Rotation (deg) and translation (mm) error against the true camera pose."""
        rotation_deg, translation_mm = transform_error(T_base_camera_true, self.T_base_camera)
        return {"rotation_deg": round(rotation_deg, 4), "translation_mm": round(translation_mm, 3)}


INLIER_M = 0.003
"""A depth point within this distance of the fitted clamp surface is explained by the clamp (m)."""
REFIT_RESIDUAL = 0.0022
"""RMS residual (m) above which a pose is fitted again: clamps fit to 1.0-2.1 mm (5th-95th percentile)."""
REFIT_INLIERS = 0.75
"""Fraction of the depth points on the fitted surface below which a pose is fitted again: clamps 0.74-0.98."""
SPLIT_EXTENT_MM = 55.0
"""A badly fitting detection whose points span more than this (mm) may be two clamps: a clamp spans 45."""
CALIBRATION_SUPERSAMPLE = 2
"""Chessboard views are rendered at this multiple of the camera's size and area-averaged (anti-aliased corners)."""
CALIBRATION_BOARD = (9, 6, 0.03)
"""The chessboard on the gripper: inner corners (columns, rows) and square size (m), capture-sim's default."""
REUSE_IOU = 0.7
"""A detection whose box overlaps a known estimate's box this much (IoU) is the same object."""
UNCHANGED_MARGIN_PX = 6
"""Pixels around both boxes that must be unchanged as well before a known estimate is reused."""
CHANGED_LEVEL = 12
"""A pixel has changed when one of its colour channels differs by more than this (of 255)."""
CHANGED_FRACTION = 0.002
"""A region has changed when more than this fraction of its pixels have: a clamp moved by 2 mm changes
the pixels along its outline, several percent of its box."""
_CAPTURE_SCENES: dict[Any, Any] = {}


def capture_scene(config: Any) -> Any:
    """The calibration's SAPIEN scene for ``config``, built once per process (shaders compile once).

    The workcell's look is the workstation's own (material seed 0) whatever the
    capture's seed, so a scene built for one episode renders the next one's views
    exactly as a fresh one would.
    """
    from calibration.capture import CaptureScene

    key = (config.board, config.plate, config.camera, config.render)
    if key not in _CAPTURE_SCENES:
        _CAPTURE_SCENES[key] = CaptureScene(config.board, config.plate, config.camera, config=config.render, seed=0)
    return _CAPTURE_SCENES[key]


def calibrate_folder(folder: Path, poses: int, seed: int, pictures: bool = True) -> None:
    """Capture chessboard views in the simulated workcell and calibrate, into ``folder``.

    Writes what ``python -m calibration capture-sim``, ``intrinsics`` and ``handeye
    --refine-intrinsics`` write with the same settings (quiet, overwriting): ``capture/``,
    ``camera.json`` and ``camera_viz/``, ``handeye.json`` and ``handeye_viz/``; without
    ``pictures``, no ``camera_viz/`` and ``handeye_viz/`` (the same calibration, 2 s sooner).
    """
    from calibration.board import Chessboard
    from calibration.bundle import BundleConfig
    from calibration.capture import CaptureConfig, simulate, write_capture
    from calibration.io import write_json
    from calibration.pipeline import (
        intrinsics_report,
        run_handeye_images,
        run_intrinsics,
        write_handeye_viz,
        write_intrinsics_viz,
    )
    from calibration.render import RenderConfig

    board = Chessboard(*CALIBRATION_BOARD)
    cap, camera = folder / "capture", folder / "camera.json"
    config = CaptureConfig(
        n_poses=poses, seed=seed, board=board, render=RenderConfig(supersample=CALIBRATION_SUPERSAMPLE)
    )
    write_capture(simulate(config, capture_scene(config), progress=False), config, cap, overwrite=True)
    intrinsics, detections = run_intrinsics(cap / "images", board, progress=False)
    write_json(camera, intrinsics_report(intrinsics, board), overwrite=True)
    if pictures:
        write_intrinsics_viz(folder / "camera_viz", detections, board, intrinsics, overwrite=True)
    # the intrinsics refined with the hand-eye chain, the distortion model chosen by the corners
    run = run_handeye_images(
        cap / "images",
        cap / "robot_poses.json",
        camera,
        board,
        progress=False,
        bundle=BundleConfig(intrinsics=True),
        found=detections,
    )
    write_json(folder / "handeye.json", run.report, overwrite=True)
    if pictures:
        write_handeye_viz(folder / "handeye_viz", run, overwrite=True)


def calibrate(folder: Path, poses: int, seed: int, pictures: bool = True) -> Calibration:
    """Capture chessboard views in the simulated workcell and calibrate (:func:`calibrate_folder`).

    A finished calibration in ``folder`` made with the same ``poses`` and ``seed`` (and its pictures,
    when ``pictures``) is reused.
    """
    handeye = folder / "handeye.json"
    params = {"poses": poses, "seed": seed, "supersample": CALIBRATION_SUPERSAMPLE}
    stamp = folder / "params.json"
    missing_pictures = pictures and not (folder / "handeye_viz").is_dir()
    if missing_pictures or not (handeye.exists() and stamp.exists() and json.loads(stamp.read_text()) == params):
        calibrate_folder(folder, poses, seed, pictures)
        write_json_atomic(stamp, params)
    report = json.loads(handeye.read_text())
    K = np.asarray(report.get("camera_refined", report["camera"])["K"], dtype=np.float64)
    return Calibration(K, load_handeye(handeye), folder)


@dataclass(frozen=True)
class Known:
    """The estimates a look kept and the colour picture (H, W, 3) uint8 it saw them in."""

    rgb: np.ndarray
    poses: tuple[Any, ...]  # pose.records.ObjectPose

    def without(self, pose: Any) -> Known:
        """The same, less ``pose`` (the target of an attempt: a missed clamp is perceived again)."""
        return Known(self.rgb, tuple(p for p in self.poses if p is not pose))

    def still_there(self, rgb: np.ndarray, det: Any) -> list[Any]:
        """The known estimates of the object detection ``det`` (pose.records.Detection) boxes in ``rgb`` when
        nothing there changed (:func:`unchanged`), with the new score; [] when it is new or something moved."""
        from pose.evaluate import box_iou

        if not self.poses:
            return []
        iou = box_iou(det.bbox_xyxy, np.stack([p.bbox_xyxy for p in self.poses]))[0]
        same = [p for p, v in zip(self.poses, iou) if v >= REUSE_IOU]
        if not same or not all(unchanged(self.rgb, rgb, np.stack([det.bbox_xyxy, p.bbox_xyxy])) for p in same):
            return []
        return [replace(p, score=det.score, info={**p.info, "reused": True}) for p in same]


def unchanged(before: np.ndarray, after: np.ndarray, boxes: np.ndarray, margin: int = UNCHANGED_MARGIN_PX) -> bool:
    """True when two colour pictures (H, W, 3) agree inside the boxes' (n, 4) xyxy pixel hull grown by
    ``margin``: at most :data:`CHANGED_FRACTION` of its pixels differ by more than :data:`CHANGED_LEVEL`."""
    h, w = before.shape[:2]
    x0, y0 = (int(max(np.floor(boxes[:, k].min()) - margin, 0)) for k in (0, 1))
    x1, y1 = (int(min(np.ceil(boxes[:, k].max()) + margin, n)) for k, n in ((2, w), (3, h)))
    if x1 <= x0 or y1 <= y0:
        return False
    a = before[y0:y1, x0:x1].astype(np.int16)
    b = after[y0:y1, x0:x1].astype(np.int16)
    return bool(np.mean(np.abs(a - b).max(axis=2) > CHANGED_LEVEL) <= CHANGED_FRACTION)


_DETECTORS: dict[str, Any] = {}


def detector(weights: str = "") -> Any:
    """The detector of ``weights`` (empty: the shipped ones), loaded once per process."""
    if weights not in _DETECTORS:
        from detector import Detector

        _DETECTORS[weights] = Detector.load(weights) if weights else Detector.load()
    return _DETECTORS[weights]


class Perception:
    """Detector + pose estimator behind the calibrated camera."""

    def __init__(self, calib: Calibration, weights: str = "", min_score: float = 0.5) -> None:
        self.calib = calib
        self.detector = detector(weights)
        self.min_score = min_score

    def through(self, K: np.ndarray, T_base_camera: np.ndarray) -> Perception:
        """The same detector and pose estimator behind another camera: intrinsics ``K`` (3, 3) and pose
        ``T_base_camera`` (4, 4) (the camera on the hand, where it took its picture)."""
        other = copy(self)
        other.calib = Calibration(K, T_base_camera, self.calib.folder)
        return other

    def detections(self, capture: Capture, min_score: float | None = None, zoomed: bool = False) -> list[Any]:
        """Detector output ``(bbox_xyxy, score, category_id)`` at or above ``min_score`` (default: the configured);
        ``zoomed`` adds the detections of zoomed windows (``Detector.detect_zoomed``)."""
        threshold = self.min_score if min_score is None else min_score
        detect = self.detector.detect_zoomed if zoomed else self.detector.detect
        return [d for d in detect(capture.rgb, conf=min(threshold, 0.25)) if d[1] >= threshold]

    def estimate(self, capture: Capture, min_score: float | None = None) -> list[Any]:
        """Clamp poses (pose.ObjectPose) in the base frame from one capture, detections from ``min_score`` up.

        A pose that fits badly (:func:`fits_badly`) is estimated again from the detection's dark pixels
        only (:func:`pose.masks.dark_mask`: a neighbour whose depth continues the clamp's drops out) and
        with every resting pose of the clamp, not only those of the detected class (a clamp lying beside
        a rail is sometimes called "on rail"); the better fit is kept.  One that still fits badly and
        spans more than one clamp is split in two (two clamps touching each other get one box) and each
        half is estimated on its own.
        """
        return self.estimate_detailed(capture, min_score)[0]

    def estimate_detailed(
        self, capture: Capture, min_score: float | None = None, zoomed: bool = False, known: Known | None = None
    ) -> tuple[list[Any], list[Any]]:
        """:meth:`estimate`, and the detections that gave no pose (``pose.records.Skipped``, with the reason);
        ``zoomed``: from the detections of zoomed windows too; ``known``: estimates an earlier look kept,
        reused for the detections where nothing changed since (:meth:`Known.still_there`)."""
        from pose.records import as_detection

        dets = [as_detection(d, i) for i, d in enumerate(self.detections(capture, min_score, zoomed))]
        reused = {i: found for i, d in enumerate(dets) if known and (found := known.still_there(capture.rgb, d))}
        if not reused:
            return self.fitted(dets, capture)
        fresh = [i for i in range(len(dets)) if i not in reused]
        poses, skipped = self.fitted([dets[i] for i in fresh], capture)
        poses = [replace(p, detection_index=fresh[p.detection_index]) for p in poses]
        poses += [replace(p, detection_index=i) for i, found in reused.items() for p in found]
        skipped = [replace(s, detection_index=fresh[s.detection_index]) for s in skipped]
        return sorted(poses, key=lambda p: p.detection_index), skipped

    def fitted(self, dets: list[Any], capture: Capture) -> tuple[list[Any], list[Any]]:
        """Poses of ``dets`` (pose.records.Detection) fitted to the capture's depth, refitted and split
        where they fit badly (:meth:`estimate`), and the detections that gave none; indices into ``dets``."""
        from pose import estimate_detailed

        if not dets:
            return [], []
        poses, skipped = estimate_detailed(dets, capture.depth, self.calib.K, self.calib.T_base_camera)
        poses = [with_inliers(p, capture.depth, self.calib) for p in poses]
        bad = [i for i, p in enumerate(poses) if fits_badly(p)]
        again = self.on_dark_pixels([(poses[i], dets[poses[i].detection_index]) for i in bad], capture)
        for i, p in zip(bad, again):
            poses[i] = p
        out = []
        for p in poses:
            halves = self.split(p, capture) if fits_badly(p) and max(p.info["extent_mm"][:2]) > SPLIT_EXTENT_MM else []
            out += halves or [p]
        return out, list(skipped)

    def on_dark_pixels(self, pairs: list[tuple[Any, Any]], capture: Capture) -> list[Any]:
        """Each (pose, its detection) fitted again on the detection's dark pixels alone, within any mask it
        has (:func:`pose.masks.with_dark_mask`: a neighbour whose depth continues the clamp's drops out),
        with every resting pose; the :func:`better` of the two fits, in order, with the pose's detection index."""
        from pose.masks import with_dark_mask

        again = self.refit([with_dark_mask(capture.rgb, d) for _, d in pairs], capture)
        return [
            replace(r, detection_index=p.detection_index) if r is not None and better(r, p) else p
            for (p, _), r in zip(pairs, again)
        ]

    def refit(self, dets: list[Any], capture: Capture, fit: Any = None) -> list[Any]:
        """Poses of ``dets`` with every resting pose tried, or those ``fit`` (pose.config.FitConfig) names
        (None where a detection gave none), in order."""
        from pose import estimate_detailed
        from pose.config import FitConfig, RobustConfig

        if not dets:
            return []
        config = RobustConfig(fit=fit or FitConfig(trust_category=False))
        view = (capture.depth, self.calib.K, self.calib.T_base_camera)
        found = {p.detection_index: p for p in estimate_detailed(dets, *view, config=config)[0]}
        return [with_inliers(found[i], capture.depth, self.calib) if i in found else None for i in range(len(dets))]

    def refit_as(self, pose: Any, capture: Capture, resting: tuple[str, ...]) -> Any | None:
        """``pose``'s detection estimated again in the named resting poses of the clamp only, or None.

        An earlier look fitted the clamp at this place in one pose: from look to look the depth noise
        sometimes lets another resting pose win a small or leaning clamp, and its fit is then refused.
        Or a grasp planned on one pose missed: the other poses get their turn.
        """
        from pose.config import FitConfig
        from pose.records import Detection

        det = Detection(pose.bbox_xyxy, pose.score, pose.category_id)
        found = self.refit([det], capture, FitConfig(resting_poses=resting))[0]
        return None if found is None else replace(found, detection_index=pose.detection_index)

    def refit_without(self, pose: Any, capture: Capture, excluded: set[str]) -> Any | None:
        """:meth:`refit_as` in every resting pose of the clamp but those ``excluded`` (names)."""
        return self.refit_as(pose, capture, other_resting_poses(excluded))

    def split(self, pose: Any, capture: Capture) -> list[Any]:
        """The pose's depth pixels cut in two (2-means on their base-frame xy), each half estimated on its own;
        the halves that fit well, or nothing."""
        from pose.records import Detection

        pts = pixel_points(pose.pixels, capture.depth, self.calib)
        side = two_means(pts[:, :2])
        dets = []
        for k in (0, 1):
            mask = np.zeros(capture.depth.shape, np.uint8)
            mask[pose.pixels[side == k, 0], pose.pixels[side == k, 1]] = 1
            dets.append(Detection(pose.bbox_xyxy, pose.score, pose.category_id, cv2.dilate(mask, np.ones((3, 3))) > 0))
        halves = [h for h in self.refit(dets, capture) if h is not None and not fits_badly(h)]
        return [replace(h, detection_index=pose.detection_index) for h in halves]


def other_resting_poses(excluded: set[str]) -> tuple[str, ...]:
    """The names of the clamp's resting poses (``pose.clamp_model``) not in ``excluded``."""
    from pose.clamp_model import clamp_model

    return tuple(r.name for r in clamp_model().resting if r.name not in excluded)


def fits_badly(pose: Any) -> bool:
    """True when a pose's depth points fit the clamp worse than a clamp's do (:data:`REFIT_RESIDUAL`,
    :data:`REFIT_INLIERS`)."""
    return bool(pose.residual > REFIT_RESIDUAL or pose.info["inliers"] < REFIT_INLIERS)


def better(a: Any, b: Any) -> bool:
    """True when pose ``a`` explains more of its points than ``b`` (then the smaller residual)."""
    return bool((a.info["inliers"], -a.residual) > (b.info["inliers"], -b.residual))


def two_means(xy: np.ndarray, iterations: int = 10) -> np.ndarray:
    """Labels (n,) 0 / 1 of points (n, 2) by 2-means, started from the extremes along the principal axis."""
    centred = xy - xy.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    s = centred @ axis
    c = np.stack([xy[int(np.argmin(s))], xy[int(np.argmax(s))]])
    labels = np.zeros(len(xy), dtype=np.intp)
    for _ in range(iterations):
        labels = np.argmin(np.linalg.norm(xy[:, None, :] - c[None], axis=2), axis=1)
        if labels.min() == labels.max():
            break
        c = np.stack([xy[labels == k].mean(axis=0) for k in (0, 1)])
    return labels


def pixel_points(pixels: np.ndarray, depth: np.ndarray, calib: Calibration) -> np.ndarray:
    """Base-frame points (n, 3) of depth pixels (n, 2) (row, col), through the calibrated camera."""
    from geometry.camera import backproject

    rows, cols = pixels[:, 0], pixels[:, 1]
    p_cam = backproject(np.column_stack([cols, rows]).astype(np.float64), depth[rows, cols], calib.K)
    return transform_points(calib.T_base_camera, p_cam)


def with_inliers(pose: Any, depth: np.ndarray, calib: Calibration) -> Any:
    """The pose with ``info["inliers"]``: the fraction of its depth points within :data:`INLIER_M` of the
    fitted clamp surface, and ``info["extent_mm"]``: the points' extent along the clamp's axes.

    A dark distractor the detector takes for a clamp fits the clamp model with a residual like a clamp's,
    but its points spill beyond the clamp: fewer of them lie on the fitted surface.
    """
    from pose.clamp_model import clamp_model

    p_obj = transform_points(invert_transform(pose.T_base_object), pixel_points(pose.pixels, depth, calib))
    dist, _ = clamp_model().tree.query(p_obj)
    info = {**pose.info, "inliers": round(float(np.mean(dist < INLIER_M)), 3),
            "extent_mm": [round(float(v) * 1000.0, 1) for v in np.ptp(p_obj, axis=0)]}  # fmt: skip
    return replace(pose, info=info)
