"""Board pose per image: OpenCV's solvePnP, cross-checked with pycolmap.

``T_camera_board`` maps board coordinates into the OpenCV camera frame.
OpenCV solves the planar case with IPPE and polishes with Levenberg-Marquardt;
pycolmap solves it independently (P3P in LO-RANSAC, then its own refinement)
with a ``FULL_OPENCV`` camera, whose parameters are OpenCV's
``fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6``.  COLMAP puts the centre of
the top-left pixel at (0.5, 0.5), OpenCV at (0, 0): the principal point and
the observations are both shifted by +0.5 before they go to pycolmap.  A view
where the two disagree (a flipped planar solution, a bad detection, wrong
intrinsics) is rejected.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from calibration.errors import CalibrationError
from common.types import FloatArray
from geometry.camera import intrinsics_edge_from_centre, pixels_edge_from_centre
from geometry.transforms import transform_error, transform_from


@dataclass(frozen=True)
class BoardPoseConfig:
    """Agreement thresholds between OpenCV and pycolmap."""

    max_rotation_deg: float = 0.5  # views whose two rotations differ by more are rejected
    max_translation_frac: float = 0.005  # ... or whose positions differ by more than this fraction of the distance
    ransac_max_error_px: float = 4.0  # pycolmap's inlier threshold


@dataclass
class BoardPose:
    """One view's board pose and the agreement of the two solvers."""

    T_camera_board: FloatArray  # (4, 4) OpenCV's answer
    T_camera_board_colmap: FloatArray | None  # (4, 4) pycolmap's answer, None if it failed
    rms_px: float  # OpenCV pose reprojection RMS, px
    rotation_diff_deg: float
    translation_diff_mm: float
    agree: bool
    message: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "rms_px": self.rms_px,
            "rotation_diff_deg": self.rotation_diff_deg,
            "translation_diff_mm": self.translation_diff_mm,
            "agree": self.agree,
            "message": self.message,
        }


def colmap_camera(K: FloatArray, dist: FloatArray, image_size: tuple[int, int]) -> Any:
    """A pycolmap ``FULL_OPENCV`` camera equal to OpenCV's ``K``, ``dist`` (pixel centres shifted by 0.5)."""
    import pycolmap

    if abs(K[0, 1]) > 1e-9:
        raise CalibrationError(f"pycolmap cross-check: K has skew {K[0, 1]:g}; FULL_OPENCV has none")
    d = np.zeros(8)
    dd = np.asarray(dist, dtype=np.float64).ravel()
    if dd.size > 8 and np.any(dd[8:] != 0):
        raise CalibrationError("pycolmap cross-check: thin-prism/tilt distortion terms are not in FULL_OPENCV")
    d[: min(8, dd.size)] = dd[:8]
    Ke = intrinsics_edge_from_centre(K)  # COLMAP's principal point is in pixel-edge coordinates
    params = [Ke[0, 0], Ke[1, 1], Ke[0, 2], Ke[1, 2], *d.tolist()]
    return pycolmap.Camera(model="FULL_OPENCV", width=int(image_size[0]), height=int(image_size[1]), params=params)


def solve_pnp(
    corners: FloatArray, object_points: FloatArray, K: FloatArray, dist: FloatArray
) -> tuple[FloatArray, float]:
    """OpenCV planar PnP: T_camera_board (4, 4) and its reprojection RMS (px)."""
    obj = np.asarray(object_points, dtype=np.float64).reshape(-1, 1, 3)
    img = np.asarray(corners, dtype=np.float64).reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("solvePnP failed")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    uv, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((uv.reshape(-1, 2) - img.reshape(-1, 2)) ** 2, axis=1))))
    return transform_from(cv2.Rodrigues(rvec)[0], tvec.ravel()), rms


def solve_colmap(corners: FloatArray, object_points: FloatArray, camera: Any, max_error_px: float) -> FloatArray | None:
    """pycolmap's T_camera_board (4, 4), or None when it finds no pose."""
    import pycolmap

    est = pycolmap.AbsolutePoseEstimationOptions()
    est.ransac.max_error = float(max_error_px)
    est.ransac.random_seed = 0
    out = pycolmap.estimate_and_refine_absolute_pose(
        pixels_edge_from_centre(corners), np.asarray(object_points, dtype=np.float64), camera, est
    )
    if out is None:
        return None
    T = np.eye(4)
    T[:3, :] = np.asarray(out["cam_from_world"].matrix(), dtype=np.float64)
    return T


def board_pose(
    corners: FloatArray,
    object_points: FloatArray,
    K: FloatArray,
    dist: FloatArray,
    image_size: tuple[int, int],
    config: BoardPoseConfig = BoardPoseConfig(),
) -> BoardPose:
    """Board pose of one view from both solvers, with their agreement.

    Parameters
    ----------
    corners : ndarray, shape (m, 2)
        Detected corners, OpenCV pixels.
    object_points : ndarray, shape (m, 3)
        The same corners in the board frame, m.
    K, dist : intrinsics and OpenCV distortion.
    image_size : (width, height) in pixels.
    """
    T_cv, rms = solve_pnp(corners, object_points, K, dist)
    T_cm = solve_colmap(corners, object_points, colmap_camera(K, dist, image_size), config.ransac_max_error_px)
    if T_cm is None:
        return BoardPose(T_cv, None, rms, float("nan"), float("nan"), False, "pycolmap found no pose")
    drot, dt_mm = transform_error(T_cv, T_cm)
    dist_m = float(np.linalg.norm(T_cv[:3, 3]))
    agree = drot <= config.max_rotation_deg and dt_mm <= config.max_translation_frac * dist_m * 1000
    msg = (
        ""
        if agree
        else (
            f"OpenCV and pycolmap disagree by {drot:.3f} deg and {dt_mm:.2f} mm "
            f"(limits {config.max_rotation_deg:g} deg, {config.max_translation_frac * dist_m * 1000:.1f} mm)"
        )
    )
    return BoardPose(T_cv, T_cm, rms, drot, dt_mm, agree, msg)
