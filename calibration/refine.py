"""Joint non-linear refinement of T_base_camera and T_gripper_board.

With images, the residual is the corner reprojection error: corner k of view i
is predicted at ``project(K, dist, T_camera_base T_base_gripper_i T_gripper_board p_k)``
and compared with its detection (pixels).  Without images (pose pairs only)
the residual is the disagreement of board points mapped into the base frame
through the camera and through the robot (mm), the same quantity that
:mod:`calibration.handeye` uses to choose a method.

Both unknowns are updated on the right, ``X = X0 exp(dx)``, ``Y = Y0 exp(dy)``,
with rotation vectors and translations in the local frames, so the 12
parameters start at zero and stay far from any singularity.  The loss is
robust (Huber), so one bad detection cannot drag the answer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy.optimize import least_squares

from common.types import FloatArray
from geometry.quaternions import exp, matrix_from_quaternion
from geometry.transforms import invert_transform, transform_from


@dataclass(frozen=True)
class RefineConfig:
    """Solver settings of the refinement."""

    loss: str = "huber"  # scipy.optimize.least_squares loss
    f_scale_px: float = 1.0  # reprojection residuals beyond this many pixels are down-weighted
    f_scale_mm: float = 0.0  # pose residuals beyond this many mm are down-weighted; 0 = the initial median
    max_nfev: int = 200  # evaluation budget (each is one pass over all views)
    intrinsics: bool = False  # also refine fx, fy, cx, cy, k1, k2, p1, p2 (images only; k3 and higher stay fixed)


@dataclass
class RefineResult:
    """The refined pair of transforms and how well they explain the data."""

    T_base_camera: FloatArray  # (4, 4)
    T_gripper_board: FloatArray  # (4, 4)
    initial_rms: float  # before refinement: px (images) or mm (poses)
    rms: float  # after refinement, same unit
    per_view_rms: FloatArray  # (n,) same unit
    sigma_rotation_deg: FloatArray  # (3,) 1-sigma of T_base_camera's rotation about the camera axes
    sigma_translation_mm: FloatArray  # (3,) 1-sigma of T_base_camera's position along the camera axes
    unit: str  # "px" or "mm"
    success: bool
    message: str
    K: FloatArray | None = None  # (3, 3) refined intrinsics (images only; equal to the input unless refined)
    dist: FloatArray | None = None  # (k,) refined distortion

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the transforms are stored by the caller)."""
        return {
            "unit": self.unit,
            "initial_rms": float(self.initial_rms),
            "rms": float(self.rms),
            "sigma_rotation_deg": self.sigma_rotation_deg.tolist(),
            "sigma_translation_mm": self.sigma_translation_mm.tolist(),
            "success": bool(self.success),
            "message": self.message,
        }


def perturb(T: FloatArray, d: FloatArray) -> FloatArray:
    """``T @ [exp(d[:3]) | d[3:]]``: a right perturbation of a rigid transform (4, 4) by d (6,)."""
    return np.asarray(T, dtype=np.float64) @ transform_from(matrix_from_quaternion(exp(d[:3])), d[3:])


def project_views(
    T_base_camera: FloatArray,
    T_gripper_board: FloatArray,
    T_base_gripper: FloatArray,
    object_points: FloatArray,
    K: FloatArray,
    dist: FloatArray,
) -> FloatArray:
    """Predicted corner pixels, shape (n, m, 2), for n robot poses and m board points (m, 3)."""
    T_cb = invert_transform(T_base_camera) @ T_base_gripper @ T_gripper_board
    pts = np.einsum("nij,mj->nmi", T_cb[:, :3, :3], object_points) + T_cb[:, None, :3, 3]
    uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
    return np.asarray(uv, dtype=np.float64).reshape(len(T_cb), len(object_points), 2)


def updated_intrinsics(K0: FloatArray, a: FloatArray) -> FloatArray:
    """K (3, 3) with ``fx = fx0 (1 + a0)``, ``fy = fy0 (1 + a1)``, ``cx = cx0 + a2``, ``cy = cy0 + a3`` (px).

    Relative focal updates keep the parameters of a least-squares problem of one order of magnitude.
    """
    K = np.array(K0, dtype=np.float64)
    K[0, 0] *= 1.0 + a[0]
    K[1, 1] *= 1.0 + a[1]
    K[0, 2] += a[2]
    K[1, 2] += a[3]
    return K


def covariance_sigmas(jac: FloatArray, residuals: FloatArray) -> tuple[FloatArray, FloatArray]:
    """1-sigma (degrees, mm) of the first 6 parameters (a right update of T_base_camera) from a least-squares fit."""
    dof = max(1, residuals.size - jac.shape[1])
    s2 = float(residuals @ residuals) / dof
    try:
        cov = np.linalg.inv(jac.T @ jac) * s2
    except np.linalg.LinAlgError:
        return np.full(3, np.nan), np.full(3, np.nan)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return np.degrees(sd[:3]), 1000.0 * sd[3:6]


def refine_reprojection(
    T_base_gripper: FloatArray,
    corners: FloatArray,
    object_points: FloatArray,
    K: FloatArray,
    dist: FloatArray,
    T_base_camera: FloatArray,
    T_gripper_board: FloatArray,
    config: RefineConfig = RefineConfig(),
) -> RefineResult:
    """Refine X and Y on the corner reprojection errors of all views.

    Parameters
    ----------
    T_base_gripper : ndarray, shape (n, 4, 4)
        Robot poses.
    corners : ndarray, shape (n, m, 2)
        Detected corners per view, pixels, in the order of ``object_points``.
    object_points : ndarray, shape (m, 3)
        Board corners in the board frame, m.
    K : ndarray, shape (3, 3); dist : ndarray, shape (k,)
        Intrinsics and OpenCV distortion, held fixed.
    T_base_camera, T_gripper_board : ndarray, shape (4, 4)
        Starting point (the chosen closed-form method).
    """
    g = np.asarray(T_base_gripper, dtype=np.float64)
    obs = np.asarray(corners, dtype=np.float64)
    P = np.asarray(object_points, dtype=np.float64)
    K0 = np.asarray(K, dtype=np.float64)
    d0 = np.zeros(max(5, np.asarray(dist).size))
    d0[: np.asarray(dist).size] = np.asarray(dist, dtype=np.float64).ravel()
    n_par = 20 if config.intrinsics else 12

    def camera(d: FloatArray) -> tuple[FloatArray, FloatArray]:
        if not config.intrinsics:
            return K0, d0
        Kd = updated_intrinsics(K0, d[12:16])
        dd = d0.copy()
        dd[:4] += d[16:20]
        return Kd, dd

    def fun(d: FloatArray) -> FloatArray:
        Kd, dd = camera(d)
        uv = project_views(perturb(T_base_camera, d[:6]), perturb(T_gripper_board, d[6:12]), g, P, Kd, dd)
        return (uv - obs).ravel()

    x0 = np.zeros(n_par)
    r0 = fun(x0)
    sol = least_squares(fun, x0, loss=config.loss, f_scale=config.f_scale_px, max_nfev=config.max_nfev, x_scale="jac")
    r = fun(sol.x)
    K1, d1 = camera(sol.x)
    per_view = np.sqrt(np.mean(r.reshape(len(g), -1) ** 2, axis=1) * 2.0)
    sig_r, sig_t = covariance_sigmas(sol.jac, r)
    return RefineResult(
        perturb(T_base_camera, sol.x[:6]),
        perturb(T_gripper_board, sol.x[6:12]),
        float(np.sqrt(np.mean(r0.reshape(-1, 2) ** 2) * 2.0)),
        float(np.sqrt(np.mean(r.reshape(-1, 2) ** 2) * 2.0)),
        per_view,
        sig_r,
        sig_t,
        "px",
        bool(sol.success),
        str(sol.message),
        K1,
        d1,
    )


def refine_poses(
    T_base_gripper: FloatArray,
    T_camera_board: FloatArray,
    points: FloatArray,
    T_base_camera: FloatArray,
    T_gripper_board: FloatArray,
    config: RefineConfig = RefineConfig(),
) -> RefineResult:
    """Refine X and Y on the board-point disagreement of pose pairs (no images).

    Parameters
    ----------
    T_base_gripper, T_camera_board : ndarray, shape (n, 4, 4)
        Pose pairs.
    points : ndarray, shape (m, 3)
        Board-frame points whose two base-frame images are compared, m.
    """
    g = np.asarray(T_base_gripper, dtype=np.float64)
    c = np.asarray(T_camera_board, dtype=np.float64)
    P = np.asarray(points, dtype=np.float64)

    def fun(d: FloatArray) -> FloatArray:
        a = perturb(T_base_camera, d[:6]) @ c
        b = g @ perturb(T_gripper_board, d[6:])
        pa = np.einsum("nij,mj->nmi", a[:, :3, :3], P) + a[:, None, :3, 3]
        pb = np.einsum("nij,mj->nmi", b[:, :3, :3], P) + b[:, None, :3, 3]
        return 1000.0 * (pa - pb).ravel()

    r0 = fun(np.zeros(12))
    scale = config.f_scale_mm if config.f_scale_mm > 0 else max(1e-3, float(np.median(np.abs(r0))) * 1.5)
    sol = least_squares(fun, np.zeros(12), loss=config.loss, f_scale=scale, max_nfev=config.max_nfev, x_scale="jac")
    r = fun(sol.x)
    per_view = np.sqrt(np.mean(r.reshape(len(g), -1, 3) ** 2, axis=1).sum(axis=1))
    sig_r, sig_t = covariance_sigmas(sol.jac / 1000.0, r / 1000.0)
    return RefineResult(
        perturb(T_base_camera, sol.x[:6]),
        perturb(T_gripper_board, sol.x[6:]),
        float(np.sqrt(np.mean(np.sum(r0.reshape(-1, 3) ** 2, axis=1)))),
        float(np.sqrt(np.mean(np.sum(r.reshape(-1, 3) ** 2, axis=1)))),
        per_view,
        sig_r,
        sig_t,
        "mm",
        bool(sol.success),
        str(sol.message),
    )
