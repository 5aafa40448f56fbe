"""Evaluation against ground truth: matching, errors and the error table.

Errors of a pose against its ground-truth clamp (world frame = base frame):

- position: ``e = p_est - p_true`` (m), the clamp frame's origin; reported as ``|e|``
  and per axis ``|e_x|, |e_y|, |e_z|`` (mm): mean, median, 95th percentile;
- yaw: ``|wrap(yaw_est - yaw_true)|`` (degrees) for methods that measure it, over the
  clamps whose x axis is at least 30 degrees from vertical (a clamp standing on its end
  has no heading);
- rotation: the geodesic angle between the estimated and true rotations (degrees);
- uncertainty calibration: ``|e_x| / std_x`` and ``|e_y| / std_y`` pooled (median, share below 2).

Detector boxes are matched to ground-truth boxes of the same image greedily by
decreasing score at IoU >= 0.5 (one to one); ground-truth boxes are matched to
themselves.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from common.types import FloatArray
from dataset import Annotation
from geometry.transforms import rotation_error_deg, wrap_angle, yaw_of
from pose.records import ObjectPose, Skipped

IOU_THRESHOLD = 0.5
"""Least IoU of a detector box with a ground-truth box to count as that clamp."""
MAX_HEADING_TILT = np.cos(np.radians(30.0))
"""|R_20| above this: the clamp's x axis is within 30 degrees of vertical, its yaw is undefined."""


def box_iou(a: FloatArray, b: FloatArray) -> FloatArray:
    """IoU (n, m) of xyxy boxes a (n, 4) and b (m, 4)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0.0, None), axis=2)
    area_a = np.prod(a[:, 2:] - a[:, :2], axis=1)
    area_b = np.prod(b[:, 2:] - b[:, :2], axis=1)
    return np.asarray(inter / np.maximum(area_a[:, None] + area_b[None] - inter, 1e-12), dtype=np.float64)


def match_boxes(
    boxes: FloatArray, scores: FloatArray, truth: FloatArray, threshold: float = IOU_THRESHOLD
) -> list[int]:
    """For each box (n, 4) the index of its ground-truth box (m, 4), or -1; greedy by decreasing score."""
    out = [-1] * len(boxes)
    if len(boxes) == 0 or len(truth) == 0:
        return out
    iou = box_iou(boxes, truth)
    taken = np.zeros(len(truth), dtype=bool)
    for i in np.argsort(-np.asarray(scores), kind="stable"):
        cand = np.where(taken, -1.0, iou[i])
        j = int(np.argmax(cand))
        if cand[j] >= threshold:
            out[int(i)] = j
            taken[j] = True
    return out


@dataclass
class Tally:
    """Errors and counts gathered over a split for one (boxes, method) row."""

    position: list[FloatArray] = field(default_factory=list)  # (3,) m each
    yaw_deg: list[float] = field(default_factory=list)
    rotation_deg: list[float] = field(default_factory=list)
    normalised: list[float] = field(default_factory=list)  # |e_x| / std_x and |e_y| / std_y of poses with a yaw
    truths: int = 0  # labelled clamps
    detections: int = 0  # boxes given to the method
    unmatched: int = 0  # boxes with no ground-truth clamp (false positives)
    skipped: Counter[str] = field(default_factory=Counter)

    def add(self, pose: ObjectPose, truth: Annotation) -> None:
        """Record the errors of one pose against its clamp."""
        T, G = pose.T_base_object, truth.require_pose()
        self.position.append(T[:3, 3] - G[:3, 3])
        if pose.has_yaw:
            e = np.abs(T[:2, 3] - G[:2, 3]) / np.maximum(pose.position_std[:2], 1e-12)
            self.normalised.extend(float(v) for v in e)
            self.rotation_deg.append(rotation_error_deg(T[:3, :3], G[:3, :3]))
            if abs(G[2, 0]) <= MAX_HEADING_TILT:
                self.yaw_deg.append(float(np.degrees(abs(wrap_angle(yaw_of(T) - yaw_of(G))))))

    def skip(self, skipped: Skipped) -> None:
        """Count a skipped detection by its reason (numbers stripped, so reasons group)."""
        self.skipped["".join("#" if c.isdigit() else c for c in skipped.reason)] += 1


def stats(values: list[float] | FloatArray, scale: float = 1.0) -> dict[str, float | None]:
    """Mean, median and 95th percentile of ``values * scale``; None when there are none."""
    v = np.asarray(values, dtype=np.float64) * scale
    if v.size == 0:
        return {"mean": None, "median": None, "p95": None}
    return {"mean": float(v.mean()), "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def summarize(t: Tally) -> dict[str, Any]:
    """Plain-data summary of a tally: errors in mm and degrees, counts, skip reasons."""
    e = np.asarray(t.position, dtype=np.float64).reshape(-1, 3)
    return {
        "n": int(len(e)),
        "truths": t.truths,
        "detections": t.detections,
        "unmatched_detections": t.unmatched,
        "skipped": int(sum(t.skipped.values())),
        "skip_reasons": dict(t.skipped),
        "position_mm": stats(np.linalg.norm(e, axis=1), 1000.0),
        "axis_mm": {ax: stats(np.abs(e[:, k]), 1000.0) for k, ax in enumerate("xyz")},
        "yaw_deg": stats(t.yaw_deg),
        "n_yaw": len(t.yaw_deg),
        "rotation_deg": stats(t.rotation_deg),
        # how well position_std describes the errors: for a calibrated Gaussian, median 0.67, 95 % within 2 std
        "std_calibration": {
            "median_abs_error_over_std": float(np.median(t.normalised)) if t.normalised else None,
            "within_2_std": float(np.mean(np.asarray(t.normalised) < 2.0)) if t.normalised else None,
        },
    }


def _f(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def format_table(rows: list[dict[str, Any]]) -> str:
    """The error table: one line per (noise, boxes, method) row of :func:`summarize` output plus labels."""
    head = (
        f"{'noise':<7}{'boxes':<10}{'method':<15}{'n':>5}{'skip':>5}"
        f"{'pos mean':>10}{'median':>8}{'p95':>8}"
        f"{'|x| med/p95':>14}{'|y| med/p95':>14}{'|z| med/p95':>14}"
        f"{'yaw med':>9}{'p95':>8}{'rot med':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        p, ax = r["position_mm"], r["axis_mm"]
        axes = "".join(f"{_f(ax[k]['median']) + '/' + _f(ax[k]['p95']):>14}" for k in "xyz")
        lines.append(
            f"{r['noise']:<7}{r['boxes']:<10}{r['method']:<15}{r['n']:>5}{r['skipped']:>5}"
            f"{_f(p['mean']):>10}{_f(p['median']):>8}{_f(p['p95']):>8}{axes}"
            f"{_f(r['yaw_deg']['median']):>9}{_f(r['yaw_deg']['p95']):>8}{_f(r['rotation_deg']['median']):>9}"
        )
    lines.append("position errors in mm (origin of the clamp frame), yaw and rotation in degrees; '-': not measured")
    return "\n".join(lines)
