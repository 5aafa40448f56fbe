"""Camera intrinsics from chessboard views: ``cv2.calibrateCamera`` with per-view errors and outlier flagging.

A view is flagged as an outlier when its RMS reprojection error is far above
the rest: above ``outlier_factor`` times the median of all views and at least
``outlier_min_px`` above it.  With ``drop_outliers`` the flagged views are
removed and the camera recalibrated, repeatedly, until none is flagged (or
fewer than 3 views would be left).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from calibration.board import Chessboard
from calibration.errors import CalibrationError
from common.types import FloatArray

DISTORTION_MODELS = {
    "none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "k1k2": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "k1k2p1p2": cv2.CALIB_FIX_K3,
    "k1k2p1p2k3": 0,
}
"""Which of OpenCV's five coefficients (k1 k2 p1 p2 k3) are estimated; the others stay 0."""
MIN_VIEWS = 3
"""Fewest views a calibration accepts."""


@dataclass(frozen=True)
class IntrinsicsConfig:
    """Settings of the intrinsic calibration."""

    distortion: str = "k1k2p1p2"  # a key of DISTORTION_MODELS
    outlier_factor: float = 2.5  # flag views above this multiple of the median view RMS ...
    outlier_min_px: float = 0.25  # ... that are also this many pixels above the median
    drop_outliers: bool = False  # recalibrate without flagged views


@dataclass
class IntrinsicsResult:
    """Calibrated camera and the bookkeeping of which views were used."""

    K: FloatArray  # (3, 3)
    dist: FloatArray  # (5,) k1 k2 p1 p2 k3
    image_size: tuple[int, int]  # (width, height) px
    rms: float  # overall RMS reprojection error, px
    per_view_rms: dict[str, float]  # file -> px, for the views of the final calibration
    used: list[str]
    rejected: dict[str, str]  # file -> reason
    outliers: list[str] = field(default_factory=list)  # flagged in the final calibration (kept unless dropped)
    dropped: list[str] = field(default_factory=list)  # removed by drop_outliers

    def as_dict(self) -> dict[str, Any]:
        """The camera.json layout."""
        return {
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "image_size": list(self.image_size),
            "rms": self.rms,
            "per_view_rms": self.per_view_rms,
            "used": self.used,
            "rejected": sorted(self.rejected),
            "rejected_reasons": self.rejected,
            "outliers": self.outliers,
            "dist_order": "k1 k2 p1 p2 k3 (OpenCV)",
        }


def flag_outliers(errors: Sequence[float] | FloatArray, factor: float, min_px: float) -> NDArray[np.bool_]:
    """Views far above the rest: ``e > factor * median and e > median + min_px``, shape (n,) bool."""
    e = np.asarray(errors, dtype=np.float64)
    med = float(np.median(e))
    return (e > factor * med) & (e > med + min_px)


def calibrate_views(
    corners: Sequence[FloatArray], board: Chessboard, image_size: tuple[int, int], distortion: str
) -> tuple[float, FloatArray, FloatArray, FloatArray, list[FloatArray], list[FloatArray]]:
    """One ``cv2.calibrateCameraExtended`` run: rms, K, dist (5,), per-view RMS (n,), rvecs, tvecs."""
    if distortion not in DISTORTION_MODELS:
        raise CalibrationError(f"--distortion: expected one of {sorted(DISTORTION_MODELS)}, got {distortion!r}")
    obj = board.object_points().astype(np.float32)
    objs = [obj.reshape(-1, 1, 3)] * len(corners)
    imgs = [np.asarray(c, dtype=np.float32).reshape(-1, 1, 2) for c in corners]
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rms, K, dist, rvecs, tvecs, _, _, per_view = cv2.calibrateCameraExtended(
        objs,
        imgs,
        image_size,
        None,  # type: ignore[call-overload]
        None,
        flags=DISTORTION_MODELS[distortion],
        criteria=criteria,
    )
    d = np.zeros(5)
    flat = np.asarray(dist, dtype=np.float64).ravel()
    d[: min(5, flat.size)] = flat[:5]
    return (
        float(rms),
        np.asarray(K, dtype=np.float64),
        d,
        np.asarray(per_view, dtype=np.float64).ravel(),
        list(rvecs),
        list(tvecs),
    )


def calibrate_intrinsics(
    detections: dict[str, FloatArray | None],
    board: Chessboard,
    image_size: tuple[int, int],
    config: IntrinsicsConfig = IntrinsicsConfig(),
) -> IntrinsicsResult:
    """Calibrate from per-file detections (None = board not found).

    Parameters
    ----------
    detections : dict
        File name -> corners, shape (cols * rows, 2) px, or None.
    board : Chessboard
    image_size : (width, height) px, the same for every image.

    Raises
    ------
    CalibrationError
        If the board is found in no image (wrong board size?) or in fewer than 3.
    """
    found = {f: c for f, c in detections.items() if c is not None}
    rejected = {f: "board not found" for f, c in detections.items() if c is None}
    if not found:
        raise CalibrationError(
            f"the {board.cols}x{board.rows} board was found in none of the {len(detections)} images; "
            "check --board: it must count the INNER corners, columns x rows (a board of 10x7 squares is 9x6)"
        )
    if len(found) < MIN_VIEWS:
        raise CalibrationError(
            f"the board was found in only {len(found)} of {len(detections)} images; at least {MIN_VIEWS} usable "
            "views are needed (10-20 recommended)"
        )
    names = list(found)
    dropped: list[str] = []
    while True:
        rms, K, dist, per_view, _, _ = calibrate_views([found[n] for n in names], board, image_size, config.distortion)
        flags = flag_outliers(per_view, config.outlier_factor, config.outlier_min_px)
        if not (config.drop_outliers and flags.any() and len(names) - int(flags.sum()) >= MIN_VIEWS):
            break
        for n, f in zip(list(names), flags):
            if f:
                names.remove(n)
                dropped.append(n)
                rejected[n] = "outlier (dropped)"
    return IntrinsicsResult(
        K=K,
        dist=dist,
        image_size=image_size,
        rms=rms,
        per_view_rms={n: float(e) for n, e in zip(names, per_view)},
        used=names,
        rejected=rejected,
        outliers=[n for n, f in zip(names, flags) if f],
        dropped=dropped,
    )


def format_table(result: IntrinsicsResult) -> str:
    """A short table a person can read: camera, then one line per view."""
    K, d = result.K, result.dist
    lines = [
        f"camera  {result.image_size[0]}x{result.image_size[1]} px   RMS {result.rms:.3f} px   "
        f"views used {len(result.used)}, rejected {len(result.rejected)}",
        f"  fx {K[0, 0]:.2f}  fy {K[1, 1]:.2f}  cx {K[0, 2]:.2f}  cy {K[1, 2]:.2f}",
        f"  dist k1 {d[0]:+.5f}  k2 {d[1]:+.5f}  p1 {d[2]:+.5f}  p2 {d[3]:+.5f}  k3 {d[4]:+.5f}",
        f"  {'view':<32} {'RMS px':>8}  note",
    ]
    outliers = set(result.outliers)
    for name, e in result.per_view_rms.items():
        lines.append(f"  {name:<32} {e:8.3f}  {'OUTLIER (far above the rest)' if name in outliers else ''}".rstrip())
    for name, why in result.rejected.items():
        lines.append(f"  {name:<32} {'-':>8}  rejected: {why}")
    return "\n".join(lines)
