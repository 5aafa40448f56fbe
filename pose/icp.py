"""ICP of a clamp resting on a plane: three degrees of freedom (x, y, yaw) in the support frame.

The support frame has z along the plane normal and its origin on the plane.  A
resting pose ``(R_s, z_s)`` fixes the tilt and the height, so the clamp pose is

    T_support_object(theta, t) = [Rz(theta) R_s | (t_x, t_y, z_s)].

Each iteration

1. finds the model samples the camera can see at the current pose (camera-facing
   and first along their pixel's ray: a z-buffer, :func:`visible_samples`), since
   the camera sees only the near surface and the lever hides what lies behind it;
2. matches every observed point ``p_i`` to its nearest visible sample ``q_i``
   (normal ``n_i``) and weights the pairs (Huber, the worst ``1 - trim`` dropped);
3. takes one Gauss-Newton step on point-to-plane residuals ``r_i = n_i . (p_i - q_i)``
   plus ``beta``-weighted point-to-point residuals in x-y (they keep the step
   defined where only top faces are seen).  With ``q' = Rz(d_theta)(q - c) + c + d_t``
   about the pivot ``c`` (the weighted centroid of the ``q_i``)::

       dr_i / d(d_t) = -n_xy,   dr_i / d(d_theta) = -n . (e_z x (q_i - c)).

Heights do not depend on (theta, t): they enter only through the matching.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from common.types import BoolArray, FloatArray
from geometry.camera import project
from geometry.transforms import rotation_about_z
from pose.clamp_model import ClampModel, RestingPose


@dataclass(frozen=True)
class Camera:
    """What visibility needs: intrinsics (3, 3), image size, and ``T_camera_support`` (4, 4)."""

    K: FloatArray
    width: int
    height: int
    T_camera_support: FloatArray


@dataclass(frozen=True)
class Fit:
    """A clamp pose in the support frame and how well the points fit it.

    theta : yaw about the support normal (rad); t : (2,) origin x, y in the support frame (m).
    distances : (n,) distance of each observed point to its nearest visible model sample (m).
    weights : (n,) final weights in [0, 1].
    covariance : (3, 3) of (t_x, t_y, theta) from the Gauss-Newton normal equations (m^2, m rad, rad^2).
    see_through : fraction of the model's visible pixels where the camera measured something farther away.
    """

    resting: RestingPose
    theta: float
    t: FloatArray
    distances: FloatArray
    weights: FloatArray
    covariance: FloatArray
    see_through: float
    iterations: int

    def matrix(self) -> FloatArray:
        """``T_support_object`` (4, 4)."""
        return pose_matrix(self.resting, self.theta, self.t)


def pose_matrix(resting: RestingPose, theta: float, t: FloatArray) -> FloatArray:
    """``T_support_object`` (4, 4) = ``[Rz(theta) R_s | (t_x, t_y, z_s)]``."""
    T = np.eye(4)
    T[:3, :3] = rotation_about_z(theta) @ resting.R
    T[:2, 3] = t
    T[2, 3] = resting.z
    return T


def visible_samples(
    model: ClampModel, T_support_object: FloatArray, cam: Camera, depth: FloatArray | None, tolerance: float
) -> tuple[BoolArray, float]:
    """Model samples (m,) the camera sees at this pose, and the see-through fraction against ``depth``.

    A sample is visible when its normal faces the camera and it lies within 2 mm of the
    nearest sample projected to the same pixel.  The see-through fraction is, over the
    visible pixels with a depth reading, the share where ``depth > z_model + tolerance``.
    """
    T = cam.T_camera_support @ T_support_object
    R, p = T[:3, :3], T[:3, 3]
    pts = model.points @ R.T + p
    vis = (np.einsum("ij,ij->i", model.normals @ R.T, -pts) > 0) & (pts[:, 2] > 1e-3)
    idx = np.flatnonzero(vis)
    if len(idx) == 0:
        return vis, 1.0
    uv = np.round(project(pts[idx], cam.K)).astype(np.int64)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    idx, uv = idx[inside], uv[inside]
    vis[:] = False
    if len(idx) == 0:
        return vis, 1.0
    # z-buffer over the bounding rectangle of the projected samples
    lo = uv.min(axis=0)
    span = uv.max(axis=0) - lo + 1
    flat = (uv[:, 1] - lo[1]) * span[0] + (uv[:, 0] - lo[0])
    z = pts[idx, 2]
    zbuf = np.full(int(span[0] * span[1]), np.inf)
    np.minimum.at(zbuf, flat, z)
    vis[idx[z <= zbuf[flat] + 0.002]] = True
    frac = 0.0
    if depth is not None:
        hit = np.flatnonzero(np.isfinite(zbuf))
        rows, cols = hit // span[0] + lo[1], hit % span[0] + lo[0]
        d = depth[rows, cols]
        valid = d > 0
        frac = float(np.mean(d[valid] > zbuf[hit][valid] + tolerance)) if np.any(valid) else 0.0
    return vis, frac


def robust_weights(dist: FloatArray, huber: float, trim: float) -> FloatArray:
    """Huber weights ``min(1, huber / d)`` with the worst ``1 - trim`` fraction set to 0; (n,)."""
    w = np.minimum(1.0, huber / np.maximum(dist, 1e-12))
    if trim < 1.0 and len(dist) > 4:
        w[dist > np.quantile(dist, trim)] = 0.0
    return w


def match(
    points: FloatArray, model: ClampModel, T: FloatArray, visible: BoolArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nearest visible samples (n, 3) and their normals (n, 3) in the support frame, and distances (n,)."""
    sel = np.flatnonzero(visible)
    if len(sel) < 3:
        sel = np.arange(len(model.points))
    R, p = T[:3, :3], T[:3, 3]
    local = (points - p) @ R  # R^T (x - p), row by row
    dist, j = cKDTree(model.points[sel]).query(local)
    k = sel[j]
    return model.points[k] @ R.T + p, model.normals[k] @ R.T, np.asarray(dist, dtype=np.float64)


def gauss_newton_step(
    p: FloatArray, q: FloatArray, n: FloatArray, w: FloatArray, beta: float
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """One step ``(d_tx, d_ty, d_theta)`` about pivot ``c`` (2,), the normal matrix (3, 3) and residual variance.

    Point-to-plane rows ``-[n_x, n_y, n_y (q_x - c_x) - n_x (q_y - c_y)]`` and, weighted by
    ``beta``, point-to-point rows ``-[1, 0, -(q_y - c_y)]``, ``-[0, 1, q_x - c_x]``.
    """
    sw = float(w.sum())
    c = (w[:, None] * q[:, :2]).sum(axis=0) / sw
    dx, dy = q[:, 0] - c[0], q[:, 1] - c[1]
    zeros, ones = np.zeros_like(dx), np.ones_like(dx)
    J = -np.concatenate(
        [
            np.stack([n[:, 0], n[:, 1], n[:, 1] * dx - n[:, 0] * dy], axis=1),
            np.sqrt(beta) * np.stack([ones, zeros, -dy], axis=1),
            np.sqrt(beta) * np.stack([zeros, ones, dx], axis=1),
        ]
    )
    d = p - q
    r = np.concatenate([np.einsum("ij,ij->i", n, d), np.sqrt(beta) * d[:, 0], np.sqrt(beta) * d[:, 1]])
    W = np.concatenate([w, w, w])
    A = J.T @ (W[:, None] * J) + 1e-12 * np.eye(3)
    step = np.linalg.solve(A, -J.T @ (W * r))
    dof = max(float(W.sum()) - 3.0, 1.0)
    return step, c, A, float(np.sum(W * r**2) / dof)


def icp(
    points: FloatArray,
    model: ClampModel,
    resting: RestingPose,
    theta: float,
    t: FloatArray,
    cam: Camera,
    depth: FloatArray | None,
    iterations: int,
    huber: float = 0.0015,
    trim: float = 0.9,
    beta: float = 0.1,
    see_through_tolerance: float = 0.006,
    tol: float = 1e-5,
) -> Fit:
    """Refine ``(theta, t)`` of a resting clamp against support-frame points (n, 3); see the module docstring."""
    t = np.asarray(t, dtype=np.float64).copy()
    done = 0
    for done in range(1, iterations + 1):  # noqa: B007 (the count is reported)
        T = pose_matrix(resting, theta, t)
        vis, _ = visible_samples(model, T, cam, None, see_through_tolerance)
        q, n, dist = match(points, model, T, vis)
        w = robust_weights(dist, huber, trim)
        if w.sum() < 3:
            break
        step, c, _, _ = gauss_newton_step(points, q, n, w, beta)
        dth = float(np.clip(step[2], -0.3, 0.3))
        t = rotation_about_z(dth)[:2, :2] @ (t - c) + c + step[:2]
        theta += dth
        if abs(dth) < tol and np.linalg.norm(step[:2]) < tol:
            break
    return evaluate_fit(points, model, resting, theta, t, cam, depth, huber, trim, beta, see_through_tolerance, done)


def evaluate_fit(
    points: FloatArray,
    model: ClampModel,
    resting: RestingPose,
    theta: float,
    t: FloatArray,
    cam: Camera,
    depth: FloatArray | None,
    huber: float = 0.0015,
    trim: float = 0.9,
    beta: float = 0.1,
    see_through_tolerance: float = 0.006,
    iterations: int = 0,
) -> Fit:
    """Distances, weights, covariance and see-through fraction of a pose without moving it.

    The covariance of the origin ``(t_x, t_y)`` and ``theta`` is ``s2 A^-1`` about the pivot,
    moved to the origin by the lever arm: ``d_origin = d_t + d_theta e_z x (t - c)``.
    """
    T = pose_matrix(resting, theta, t)
    vis, frac = visible_samples(model, T, cam, depth, see_through_tolerance)
    q, n, dist = match(points, model, T, vis)
    w = robust_weights(dist, huber, trim)
    cov = np.full((3, 3), np.inf)
    if w.sum() >= 3:
        _, c, A, s2 = gauss_newton_step(points, q, n, w, beta)
        lever = np.asarray(t) - c
        G = np.array([[1.0, 0.0, -lever[1]], [0.0, 1.0, lever[0]], [0.0, 0.0, 1.0]])
        cov = G @ (s2 * np.linalg.inv(A)) @ G.T
    return Fit(resting, float(theta), np.asarray(t, dtype=np.float64), dist, w, cov, frac, iterations)
