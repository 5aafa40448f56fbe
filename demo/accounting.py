"""Failure accounting: what happened in an attempt, told from the simulator's ground truth.

The robot never reads anything here; the report does.  An attempt is watched
through :class:`Watch` snapshots of the true clamp poses at the moments that
decide its fate (before acting, after the fingers closed, after the lift, just
before letting go, at the end), and :func:`classify` gives it exactly one
outcome of :data:`OUTCOMES`, checked in the order a person would look for the
cause:

``false_detection``
    the estimate lies farther than :data:`FALSE_DETECTION_M` from every clamp on
    the table: the arm acted on something that is not a clamp;
``path_unreachable``
    no plan of the pick or the place could be executed (IK failed along it), so
    the arm did not move;
``placed``
    a clamp that was on the table is now in the bin;
``pose_error``
    the target was not placed and its estimate was off by more than
    :data:`POSE_TOLERANCE_MM` or :data:`YAW_TOLERANCE_DEG` (yaw modulo the
    hand's half turn);
``grasp_missed``
    nothing rose with the hand;
``slipped``
    a clamp rose with the hand but was no longer in it above the bin;
``dropped_outside_bin``
    the clamp was in the hand above the bin and ended outside it;
``timeout``
    the attempt ran past its simulated-time budget.

Two per-clamp outcomes complete the list at the end of an episode:
``not_detected`` (a reachable clamp left on the table that was never targeted)
and ``timeout`` (targeted but still on the table when the attempts ran out).
A clamp never targeted because the hand's check took it for something else
(:meth:`demo.cleanup.Cleanup.checked`) is left ``refused``.
``disturbed`` is counted per attempt that moved another clamp by more than
:data:`DISTURB_MM` without picking it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from common.types import FloatArray
from geometry.transforms import wrap_angle

OUTCOMES = (
    "placed",
    "not_detected",
    "false_detection",
    "pose_error",
    "path_unreachable",
    "grasp_missed",
    "slipped",
    "dropped_outside_bin",
    "disturbed",
    "timeout",
)
"""Every outcome the bench counts, in the order of the issue's list."""
FALSE_DETECTION_M = 0.03
"""An estimate farther than this from every clamp on the table is a false detection (m)."""
POSE_TOLERANCE_MM = 5.0
"""Position error beyond which a failed attempt is blamed on the pose estimate (mm)."""
YAW_TOLERANCE_DEG = 10.0
"""Yaw error (modulo a half turn) beyond which a failed attempt is blamed on the pose estimate (deg)."""
DISTURB_MM = 5.0
"""A clamp that moved more than this during an attempt that did not pick it was disturbed (mm)."""
LIFTED_M = 0.03
"""A clamp at least this much higher than it started rose with the hand (m)."""
IN_HAND_M = 0.06
"""A clamp within this distance of the TCP is in the hand (m)."""
HIDDEN_VISIBLE = 0.15
"""A clamp less visible than this to the camera at the start (fraction of its unoccluded pixels) is hidden."""
LEFT_CAUSES = ("hidden", "not_detected", "refused", "given_up", "timeout", "lost")
"""Why a reachable clamp is not in the bin at the end (:func:`left_cause`)."""


Poses = dict[str, FloatArray]
"""True clamp poses at one moment: name -> T_base_clamp (4, 4)."""


@dataclass
class Watch:
    """Ground-truth snapshots of one attempt (filled in as the attempt proceeds)."""

    before: Poses
    on_table: set[str]  # clamps that were neither in the bin nor out of play when the attempt began
    closed: Poses | None = None  # after the fingers closed
    lifted: Poses | None = None  # after the straight lift
    tcp_at_release: FloatArray | None = None  # (3,) TCP position just before the fingers open, m
    at_release: Poses | None = None
    after: Poses | None = None
    in_bin_after: set[str] = field(default_factory=set)
    sim_seconds: float = 0.0


def grasp_heading(T: FloatArray) -> float:
    """Heading (rad) of the clamp axis a top-down grasp aligns with: x, or y for a clamp standing on its end."""
    axis = T[:2, 0] if np.linalg.norm(T[:2, 0]) > 0.5 else T[:2, 1]
    return float(np.arctan2(axis[1], axis[0]))


def pose_errors(T_estimate: FloatArray, T_true: FloatArray) -> tuple[float, float]:
    """Position error (mm) and heading error modulo a half turn (deg) of an estimate against the truth."""
    position = float(np.linalg.norm(T_estimate[:3, 3] - T_true[:3, 3])) * 1000.0
    yaw = float(np.degrees(np.abs(wrap_angle(grasp_heading(T_estimate) - grasp_heading(T_true), np.pi))))
    return position, yaw


def nearest(position: FloatArray, poses: Poses, names: set[str]) -> tuple[str, float]:
    """The clamp of ``names`` nearest to ``position`` (3,) and its distance (m); ("none", inf) without one."""
    best, dist = "none", float("inf")
    for name in sorted(names):
        d = float(np.linalg.norm(poses[name][:3, 3] - position))
        if d < dist:
            best, dist = name, d
    return best, dist


def risen(start: Poses, now: Poses | None, names: set[str]) -> set[str]:
    """Clamps of ``names`` at least :data:`LIFTED_M` higher in ``now`` than in ``start``."""
    if now is None:
        return set()
    return {n for n in names if now[n][2, 3] - start[n][2, 3] >= LIFTED_M}


def moved(start: Poses, end: Poses, names: set[str], tolerance_mm: float = DISTURB_MM) -> list[str]:
    """Clamps of ``names`` whose position changed by more than ``tolerance_mm`` between two snapshots."""
    return sorted(n for n in names if np.linalg.norm(end[n][:3, 3] - start[n][:3, 3]) * 1000.0 > tolerance_mm)


def classify(
    watch: Watch,
    T_estimate: FloatArray,
    plan_failed: bool,
    time_budget: float,
) -> tuple[str, str, list[str]]:
    """The outcome of one attempt, the true clamp it aimed at ("none" for a false detection), and the
    clamps it disturbed; see the module docstring for the order of the checks."""
    target, dist = nearest(T_estimate[:3, 3], watch.before, watch.on_table)
    after = watch.after if watch.after is not None else watch.before
    new_in_bin = watch.on_table & watch.in_bin_after
    held = risen(watch.before, watch.lifted, watch.on_table)
    disturbed = moved(watch.before, after, watch.on_table - held - new_in_bin - {target})
    if dist > FALSE_DETECTION_M:
        return "false_detection", "none", disturbed
    if plan_failed:
        return "path_unreachable", target, disturbed
    if new_in_bin:
        return "placed", target, disturbed
    position, yaw = pose_errors(T_estimate, watch.before[target])
    if position > POSE_TOLERANCE_MM or yaw > YAW_TOLERANCE_DEG:
        return "pose_error", target, disturbed
    if not held:
        return "grasp_missed", target, disturbed
    in_hand = set()
    if watch.at_release is not None and watch.tcp_at_release is not None:
        in_hand = {n for n in held if np.linalg.norm(watch.at_release[n][:3, 3] - watch.tcp_at_release) < IN_HAND_M}
    if not in_hand:
        return "slipped", target, disturbed
    if watch.sim_seconds > time_budget:
        return "timeout", target, disturbed
    return "dropped_outside_bin", target, disturbed


def left_cause(clamp: dict[str, Any]) -> str | None:
    """Why a report's reachable clamp (a ``clamp_records`` entry) is not in the bin, one of :data:`LEFT_CAUSES`:
    its ``left`` reason with ``not_detected`` split by what the camera saw at the start (``hidden``: less
    than :data:`HIDDEN_VISIBLE`), or ``lost`` when it is neither on the table nor in the bin; None when it
    was placed or is out of reach."""
    if clamp["placed"] or not clamp["reachable"]:
        return None
    if clamp["left"] == "not_detected" and (clamp["visible"] or 0.0) < HIDDEN_VISIBLE:
        return "hidden"
    return str(clamp["left"]) if clamp["left"] else "lost"


def look_summary(poses: list[Any], kept: list[bool], skipped: list[Any], world: Any) -> dict[str, Any]:
    """One look against the truth: every estimate (score, fit, kept or refused, nearest true clamp and its
    distance), every detection that gave no pose and why, and the clamps on the table that no estimate
    came within :data:`FALSE_DETECTION_M` of."""
    truth = world.clamp_poses()
    on_table = set(world.on_table())
    seen: list[dict[str, Any]] = []
    for pose, keep in zip(poses, kept):
        name, dist = nearest(pose.T_base_object[:3, 3], truth, on_table)
        anywhere, dist_any = nearest(pose.T_base_object[:3, 3], truth, set(truth))
        seen.append(
            {
                "position": [round(float(v), 4) for v in pose.T_base_object[:3, 3]],
                "in_bin": bool(dist_any <= FALSE_DETECTION_M and anywhere not in on_table),
                "score": round(float(pose.score), 3),
                "category_id": int(pose.category_id),
                "residual_mm": round(float(pose.residual) * 1000.0, 3),
                "points": int(pose.n_points),
                "inliers": pose.info.get("inliers"),
                "extent_mm": pose.info.get("extent_mm"),
                "fit_score": round(float(pose.info.get("fit_score", float("nan"))), 5),
                "reused": bool(pose.info.get("reused", False)),
                "kept": bool(keep),
                "nearest": name,
                "distance_mm": round(dist * 1000.0, 1),
            }
        )
    found = {d["nearest"] for d in seen if d["distance_mm"] <= FALSE_DETECTION_M * 1000.0}
    return {
        "estimates": seen,
        "skipped": [{"detection": int(s.detection_index), "reason": s.reason} for s in skipped],
        "unseen": sorted(on_table - found),
    }
