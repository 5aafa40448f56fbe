"""What the demo shows a person: a table of attempts, pictures and a rerun recording."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from common.images import write_png_atomic
from common.recording import log_camera_view, rerun_recording
from demo.records import LookFrame, Report


def format_report(report: Report) -> str:
    """A plain-text summary: calibration, every attempt, the count."""
    lines = [
        f"calibration: camera pose error {report.calibration.get('rotation_deg', float('nan')):.3f} deg, "
        f"{report.calibration.get('translation_mm', float('nan')):.2f} mm "
        f"(hand-eye from {report.calibration.get('poses', 0):.0f} chessboard views)",
        f"{'#':>2} {'clamp':<14} {'detected as':<15} {'score':>5} {'pos err mm':>10} {'yaw err deg':>11}  "
        f"{'plan':<24} outcome",
    ]
    for i, a in enumerate(report.attempts, 1):
        lines.append(
            f"{i:>2} {a.target:<14} {a.category:<15} {a.score:>5.2f} {a.position_error_mm:>10.1f} "
            f"{a.yaw_error_deg:>11.1f}  {a.plan or '-':<24} {a.outcome}"
        )
    if report.skill_files:
        lines.insert(1, "skills from files: " + ", ".join(f"{k} = {v}" for k, v in report.skill_files.items()))
    left = [f"{r.name} ({r.left})" for r in report.clamp_records if r.left]
    unreachable = [r.name for r in report.clamp_records if not r.reachable]
    if left:
        lines.append(f"left on the table: {', '.join(left)}")
    if unreachable:
        lines.append(f"out of the arm's reach: {', '.join(unreachable)}")
    lines.append(
        f"placed {report.placed} of {report.clamps} clamps in the bin in {len(report.attempts)} attempts "
        f"({report.sim_seconds:.0f} s simulated, {report.wall_seconds:.0f} s wall)"
    )
    return "\n".join(lines)


def stacked(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Two RGB images of the same width, one above the other, labelled 'before' and 'after'."""
    out = np.vstack([before, after]).copy()
    for y, text in ((22, "before: detections and estimated clamp frames"), (before.shape[0] + 22, "after")):
        cv2.putText(out, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    return out


def write_picture(path: Path, first: LookFrame, after: np.ndarray) -> Path:
    """Write the before/after PNG: the first look's capture with its detections and estimated frames drawn,
    then the table at the end (``after``: (H, W, 3) uint8 RGB)."""
    from pose.pictures import draw_overlay
    from pose.records import Detection

    dets = [Detection(p.bbox_xyxy, p.score, p.category_id) for p in first.poses]
    before = draw_overlay(first.rgb, first.K, first.T_base_camera, dets, first.poses)
    write_png_atomic(path, stacked(before, after))
    return path


def write_recording(path: Path, frames: list[LookFrame], trace: list[tuple[float, np.ndarray]]) -> Path:
    """A rerun recording: per look the camera view, depth points, estimated and true clamp frames and
    planned paths on the ``attempt`` timeline; the executed TCP path (``trace``: simulated time s, position
    (3,) m in the base frame) on the ``sim_time`` timeline."""
    import rerun as rr

    with rerun_recording(path, "tidybot-demo") as rec:
        for k, f in enumerate(frames):
            rec.set_time("attempt", sequence=k)
            log_camera_view(rec, f.rgb, f.depth, f.K, f.T_base_camera)
            rec.log("world/estimated", rr.Clear(recursive=True))
            for i, Te in enumerate(f.estimated):
                rec.log(
                    f"world/estimated/{i}",
                    rr.Transform3D(translation=Te[:3, 3], mat3x3=Te[:3, :3]),
                    rr.TransformAxes3D(0.04),
                )
            for name, Tt in f.truth.items():
                rec.log(
                    f"world/true/{name}",
                    rr.Transform3D(translation=Tt[:3, 3], mat3x3=Tt[:3, :3]),
                    rr.TransformAxes3D(0.025),
                )
            for name, positions in f.plans.items():
                rec.log(f"world/plan/{name}", rr.LineStrips3D([positions]))
        for t, p in trace:
            rec.set_time("sim_time", duration=float(t))
            rec.log("world/tcp", rr.Points3D([p], radii=0.004))
    return path
