"""Vision in the loop: the object frames of a demonstration, from the workstation camera at prepare.

Clamps: the demo's perception (:class:`demo.perception.Perception`: the
calibrated camera, the shipped detector, the pose estimator).  The bin: its
rim seen in depth (the points within :data:`RIM_BAND` of the rim height, in the
bin zone), a minimum-area rectangle over them gives its centre and yaw.  The
ground truth is matched to every estimate for the report only.

Frames of a saved demonstration (``T_base_<name>``): ``clamp`` (the estimated
clamp the demonstration grasped: nearest the TCP when the gripper closed, or at
the end), ``approach`` (the pick skill's frame, :func:`demo.teacher.approach_frame`
of that clamp's grasp), ``bin`` and ``carry`` (the place skill's frames) when
the bin was seen.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from common.types import FloatArray
from geometry.transforms import rotation_about_z, transform_error, transform_from, wrap_angle
from sim import workcell as wc

RIM_BAND = 0.012
"""Depth points within this height (m) of the bin's rim top are taken as rim."""
BIN_ZONE_MARGIN = 0.15
"""The bin is looked for in its zone grown by this margin (m), on either side of the robot."""


@dataclass(frozen=True)
class SeenClamp:
    """One clamp as estimated from the camera, and the truth matched to it (report only)."""

    T_base_clamp: FloatArray  # (4, 4) estimated
    score: float
    category_id: int
    truth_name: str  # nearest true clamp
    T_base_clamp_true: FloatArray  # (4, 4)


@dataclass(frozen=True)
class SceneFrames:
    """What the camera told at prepare."""

    clamps: list[SeenClamp] = field(default_factory=list)
    T_base_bin: FloatArray | None = None  # (4, 4) estimated, floor centre, z up
    T_base_bin_true: FloatArray | None = None  # (4, 4)
    time: float = 0.0  # simulated time of the capture, s

    def summary(self) -> dict[str, Any]:
        """JSON-ready: every estimate, its truth and its error (mm, deg)."""

        def pose(T: FloatArray | None) -> list[list[float]] | None:
            return None if T is None else np.round(T, 6).tolist()

        def error(a: FloatArray | None, b: FloatArray | None) -> dict[str, float] | None:
            if a is None or b is None:
                return None
            rot, trans = transform_error(a, b)
            return {"translation_mm": round(trans, 2), "rotation_deg": round(rot, 2)}

        return {
            "time": round(self.time, 4),
            "clamps": [
                {
                    "T_base_clamp": pose(c.T_base_clamp),
                    "score": round(c.score, 3),
                    "category_id": c.category_id,
                    "truth": c.truth_name,
                    "T_base_clamp_true": pose(c.T_base_clamp_true),
                    "error": error(c.T_base_clamp_true, c.T_base_clamp),
                }
                for c in self.clamps
            ],  # fmt: skip
            "T_base_bin": pose(self.T_base_bin),
            "T_base_bin_true": pose(self.T_base_bin_true),
            "bin_error": error(self.T_base_bin_true, self.T_base_bin),
        }


def rim_points(points: FloatArray, bin_size: tuple[float, float, float] = wc.BIN_SIZE) -> FloatArray:
    """The base-frame points (n, 3) that may lie on the bin's rim: near its height, in the bin zones grown."""
    rim_z = wc.TABLE_TOP_Z + bin_size[2]
    x0, x1 = wc.BIN_ZONE_X[0] - BIN_ZONE_MARGIN, wc.BIN_ZONE_X[1] + BIN_ZONE_MARGIN
    y0, y1 = wc.BIN_ZONE_Y[0] - BIN_ZONE_MARGIN, wc.BIN_ZONE_Y[1] + BIN_ZONE_MARGIN
    near = np.abs(points[:, 2] - rim_z) < RIM_BAND
    in_x = (points[:, 0] > x0) & (points[:, 0] < x1)
    in_y = (np.abs(points[:, 1]) > -y1) & (np.abs(points[:, 1]) < -y0)
    return points[near & in_x & in_y]


def fit_bin(
    rim: FloatArray, bin_size: tuple[float, float, float] = wc.BIN_SIZE, side: float = -1.0
) -> FloatArray | None:
    """T_base_bin (4, 4) from rim points (n, 3): the minimum-area rectangle of those on the robot's ``side``
    (sign of y); its x axis along the bin's x side (``bin_size[0]``), yaw nearest zero.  None: too few points."""
    pts = rim[np.sign(rim[:, 1]) == np.sign(side)]
    if len(pts) < 50:
        return None
    (cx, cy), (w, h), angle = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    yaw = np.radians(angle)
    # the rectangle's first side (length w) lies along yaw: make x the bin's x side
    if abs(w - bin_size[0]) > abs(h - bin_size[0]):
        yaw += np.pi / 2
    yaw = float(wrap_angle(yaw, np.pi))  # a box is symmetric under a half turn
    if yaw > np.pi / 2:
        yaw -= np.pi
    return transform_from(rotation_about_z(yaw), [cx, cy, wc.TABLE_TOP_Z])


def nearest(positions: FloatArray, p: FloatArray) -> int:
    """Index of the row of ``positions`` (n, 3) nearest ``p`` (3,) in the horizontal plane."""
    return int(np.argmin(np.linalg.norm(positions[:, :2] - np.asarray(p)[:2], axis=1)))


def demonstration_frames(frames: SceneFrames, anchor: FloatArray, start: FloatArray) -> dict[str, FloatArray]:
    """The object frames of a demonstration: the clamp nearest ``anchor`` (3,) (TCP position when the gripper
    closed, or at the end) and its approach frame; the bin and the carry frame from ``start`` (4, 4) (first
    sample) to the drop pose over the bin, when seen."""
    from demo import teacher
    from pose.grasp import grasp_of_transform
    from pose.support import known_support_height

    out: dict[str, FloatArray] = {}
    if frames.clamps:
        c = frames.clamps[nearest(np.array([s.T_base_clamp[:3, 3] for s in frames.clamps]), anchor)]
        support = float(known_support_height(c.T_base_clamp[None, :2, 3])[0])
        out["clamp"] = c.T_base_clamp
        out["approach"] = teacher.approach_frame(grasp_of_transform(c.T_base_clamp, support))
    if frames.T_base_bin is not None:
        out["bin"] = frames.T_base_bin
        out["carry"] = teacher.carry_frame(start, teacher.drop_pose(frames.T_base_bin))
    return out


class CameraFrames:
    """The estimator behind the calibrated workstation camera (built once: calibration, detector)."""

    def __init__(self, perception: Any) -> None:
        self.perception = perception

    def estimate(self, world: Any) -> SceneFrames:
        """Capture now and estimate every clamp and the bin; match each to the truth (report only)."""
        from demo.perception import pixel_points

        capture = world.capture()
        poses = self.perception.estimate(capture)
        truth = world.clamp_poses()
        names = list(truth)
        true_positions = np.array([truth[n][:3, 3] for n in names]) if names else np.zeros((0, 3))
        clamps = []
        for p in poses:
            i = nearest(true_positions, p.T_base_object[:3, 3]) if names else -1
            name = names[i] if names else ""
            clamps.append(
                SeenClamp(p.T_base_object, float(p.score), int(p.category_id), name, truth.get(name, np.eye(4)))
            )
        rows, cols = np.nonzero(capture.depth > 0)
        pts = pixel_points(np.column_stack([rows, cols]), capture.depth, self.perception.calib)
        rim = rim_points(pts)
        T_bin = fit_bin(rim, side=-1.0) if len(rim) else None
        if T_bin is None and len(rim):
            T_bin = fit_bin(rim, side=1.0)
        bin_true = world.pose_of("bin") if "bin" in world.bodies else None
        return SceneFrames(clamps, T_bin, bin_true, float(world.time))


def build_estimator(calibration_folder: Any, poses: int, seed: int) -> CameraFrames:
    """Calibrate the workstation camera into ``calibration_folder`` (reused when already done with the same
    settings, :func:`demo.perception.calibrate`) and load the detector."""
    from demo.perception import Perception, calibrate

    return CameraFrames(Perception(calibrate(calibration_folder, poses, seed)))
