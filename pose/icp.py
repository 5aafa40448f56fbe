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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from common.types import BoolArray, FloatArray, IntArray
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
    visible : (m,) the model samples the camera sees at this pose (:func:`visible_samples`), when known.
    """

    resting: RestingPose
    theta: float
    t: FloatArray
    distances: FloatArray
    weights: FloatArray
    covariance: FloatArray
    see_through: float
    iterations: int
    visible: BoolArray | None = None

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
    vis, frac = visible_samples_batch(model, T_support_object[None], cam, depth, tolerance)
    return vis[0], float(frac[0])


def visible_samples_batch(
    model: ClampModel, T_support_object: FloatArray, cam: Camera, depth: FloatArray | None, tolerance: float
) -> tuple[BoolArray, FloatArray]:
    """:func:`visible_samples` of ``b`` poses (b, 4, 4) at once: visibility (b, m) and see-through fractions (b,).

    Each pose has its own z-buffer (over the bounding rectangle of its projected samples);
    they share one array, so the per-pixel minimum is one ``np.minimum.at``.
    """
    b, m = len(T_support_object), len(model.points)
    frac = np.ones(b)
    vis = np.zeros(b * m, dtype=bool)
    T = cam.T_camera_support @ T_support_object
    R, p = T[:, :3, :3], T[:, :3, 3]
    # the normal faces the camera: n_c . (-x_c) > 0 <=> n . x + n . (R^T p) < 0 in the object frame
    facing = np.flatnonzero(np.einsum("bji,bj->bi", R, p) @ model.normals.T + model.normal_offsets < 0)
    x = (R @ model.points.T).transpose(0, 2, 1).reshape(b * m, 3)[facing] + p[facing // m]
    front = x[:, 2] > 1e-3
    idx, x = facing[front], x[front]
    if len(idx) == 0:
        return vis.reshape(b, m), frac
    k = np.asarray(cam.K, dtype=np.float64)
    z = x[:, 2]
    xn, yn = x[:, 0] / z, x[:, 1] / z
    # u = fx X/Z + s Y/Z + cx ; v = fy Y/Z + cy (geometry.camera.project), rounded to the pixel
    u = np.round(k[0, 0] * xn + k[0, 1] * yn + k[0, 2]).astype(np.int64)
    v = np.round(k[1, 1] * yn + k[1, 2]).astype(np.int64)
    inside = (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
    idx, z = idx[inside], z[inside]
    uv = np.stack([u[inside], v[inside]], axis=1)
    if len(idx) == 0:
        return vis.reshape(b, m), frac
    # z-buffer over the bounding rectangle of each pose's projected samples (idx is sorted by pose)
    pose_of = idx // m
    poses, first = np.unique(pose_of, return_index=True)
    lo = np.minimum.reduceat(uv, first, axis=0)  # (p, 2) per pose present
    span = np.maximum.reduceat(uv, first, axis=0) - lo + 1
    size = span[:, 0] * span[:, 1]
    offset = np.concatenate([[0], np.cumsum(size)])
    slot = np.searchsorted(poses, pose_of)
    flat = offset[slot] + (uv[:, 1] - lo[slot, 1]) * span[slot, 0] + (uv[:, 0] - lo[slot, 0])
    zbuf = np.full(int(offset[-1]), np.inf)
    np.minimum.at(zbuf, flat, z)
    vis[idx[z <= zbuf[flat] + 0.002]] = True
    frac[poses] = 0.0
    if depth is not None:
        hit = np.flatnonzero(np.isfinite(zbuf))
        hs = np.searchsorted(offset, hit, side="right") - 1
        local = hit - offset[hs]
        rows, cols = local // span[hs, 0] + lo[hs, 1], local % span[hs, 0] + lo[hs, 0]
        d = depth[rows, cols]
        valid = d > 0
        n_valid = np.bincount(hs[valid], minlength=len(poses))
        n_see = np.bincount(hs[valid & (d > zbuf[hit] + tolerance)], minlength=len(poses))
        frac[poses] = np.where(n_valid > 0, n_see / np.maximum(n_valid, 1), 0.0)
    return vis.reshape(b, m), frac


def robust_weights(dist: FloatArray, huber: float, trim: float) -> FloatArray:
    """Huber weights ``min(1, huber / d)`` with the worst ``1 - trim`` fraction of each row set to 0; (..., n)."""
    w = np.minimum(1.0, huber / np.maximum(dist, 1e-12))
    if trim < 1.0 and dist.shape[-1] > 4:
        w[dist > quantile(dist, trim)[..., None]] = 0.0
    return w


def quantile(x: FloatArray, q: float) -> FloatArray:
    """``np.quantile(x, q, axis=-1)`` (linear method) of finite values (..., n), by one partial sort; the same bits."""
    n = x.shape[-1]
    v = (n - 1) * q
    lo = min(int(np.floor(v)), n - 1)
    hi = min(lo + 1, n - 1)
    part = np.partition(x, (lo, hi), axis=-1)
    a, b = part[..., lo], part[..., hi]
    g = v - lo
    diff = b - a
    # numpy's lerp: a + (b - a) g below g = 0.5, b - (b - a)(1 - g) from there
    return np.asarray(b - diff * (1.0 - g) if g >= 0.5 else a + diff * g)


def nearest_visible(
    model: ClampModel, local: FloatArray, visible: BoolArray, upper_bound: float = np.inf
) -> tuple[FloatArray, IntArray]:
    """Distance (n,) and index (n,) of the nearest visible sample to each object-frame point (n, 3).

    All samples count when fewer than 3 are visible.  With ``upper_bound`` finite, points
    with no visible sample that near get distance ``inf`` and index ``m`` (as ``cKDTree.query``).
    """
    tree, sel = model.subset_tree(visible)
    dist, j = tree.query(local, distance_upper_bound=upper_bound)
    j = np.asarray(j, dtype=np.intp)
    far = j >= len(sel)
    k = sel[np.minimum(j, len(sel) - 1)]
    k[far] = len(model.points)
    return np.asarray(dist, dtype=np.float64), k


def match(
    points: FloatArray, model: ClampModel, T: FloatArray, visible: BoolArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nearest visible samples (n, 3) and their normals (n, 3) in the support frame, and distances (n,)."""
    q, n, dist = match_many(points, model, T[None], [visible])
    return q[0], n[0], dist[0]


def match_many(
    points: FloatArray, model: ClampModel, T: FloatArray, visible: Sequence[BoolArray] | BoolArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`match` of the same points (n, 3) at ``b`` poses (b, 4, 4), one k-d tree query per pose.

    Returns the matched samples and their normals (b, n, 3) in the support frame, and distances (b, n).
    """
    R, p = T[:, :3, :3], T[:, None, :3, 3]
    local = (points[None] - p) @ R  # R^T (x - p), row by row
    k = np.empty(local.shape[:2], dtype=np.intp)
    dist = np.empty(local.shape[:2])
    for a, vis in enumerate(visible):
        dist[a], k[a] = nearest_visible(model, local[a], vis)
    Rt = np.swapaxes(R, 1, 2)
    return model.points[k] @ Rt + p, model.normals[k] @ Rt, dist


def gauss_newton_step(
    p: FloatArray, q: FloatArray, n: FloatArray, w: FloatArray, beta: float
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """One step ``(d_tx, d_ty, d_theta)`` about pivot ``c`` (2,), the normal matrix (3, 3) and residual variance.

    Point-to-plane rows ``-[n_x, n_y, n_y (q_x - c_x) - n_x (q_y - c_y)]`` and, weighted by
    ``beta``, point-to-point rows ``-[1, 0, -(q_y - c_y)]``, ``-[0, 1, q_x - c_x]``.
    """
    step, c, A, s2 = gauss_newton_steps(p, q[None], n[None], w[None], beta)
    return step[0], c[0], A[0], float(s2[0])


def gauss_newton_steps(
    p: FloatArray, q: FloatArray, n: FloatArray, w: FloatArray, beta: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`gauss_newton_step` of ``b`` matchings of the same points ``p`` (m, 3) at once.

    ``q``, ``n`` (b, m, 3) and ``w`` (b, m); returns steps (b, 3), pivots (b, 2), normal matrices
    (b, 3, 3) and residual variances (b,).  Every row is computed as it would be alone.
    """
    sw = w.sum(axis=1)
    c = (w[..., None] * q[..., :2]).sum(axis=1) / sw[:, None]
    dx, dy = q[..., 0] - c[:, None, 0], q[..., 1] - c[:, None, 1]
    sb, b, m = np.sqrt(beta), len(w), w.shape[1]
    J = np.empty((b, 3 * m, 3))
    J[:, :m, 0], J[:, :m, 1], J[:, :m, 2] = -n[..., 0], -n[..., 1], -(n[..., 1] * dx - n[..., 0] * dy)
    J[:, m : 2 * m, 0], J[:, m : 2 * m, 1], J[:, m : 2 * m, 2] = -sb, -0.0, sb * dy
    J[:, 2 * m :, 0], J[:, 2 * m :, 1], J[:, 2 * m :, 2] = -0.0, -sb, -(sb * dx)
    d = p[None] - q
    r = np.concatenate([np.einsum("bij,bij->bi", n, d), sb * d[..., 0], sb * d[..., 1]], axis=1)
    W = np.concatenate([w, w, w], axis=1)
    Jt = np.swapaxes(J, 1, 2)
    A = Jt @ (W[..., None] * J) + 1e-12 * np.eye(3)
    step = np.linalg.solve(A, -(Jt @ (W * r)[..., None]))[..., 0]
    dof = np.maximum(W.sum(axis=1) - 3.0, 1.0)
    return step, c, A, np.sum(W * r**2, axis=1) / dof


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
    starts = [(resting, theta, t)]
    return icp_many(points, model, starts, cam, depth, iterations, huber, trim, beta, see_through_tolerance, tol)[0]


def icp_many(
    points: FloatArray,
    model: ClampModel,
    starts: Sequence[tuple[RestingPose, float, FloatArray]],
    cam: Camera,
    depth: FloatArray | None,
    iterations: int,
    huber: float = 0.0015,
    trim: float = 0.9,
    beta: float = 0.1,
    see_through_tolerance: float = 0.006,
    tol: float = 1e-5,
    visible: Sequence[BoolArray | None] | None = None,
) -> list[Fit]:
    """:func:`icp` from each ``(resting, theta, t)`` of ``starts``, the same points and camera: one fit per start.

    The fits run side by side, one z-buffer call and one batch of Gauss-Newton steps per
    iteration for all that still move; each follows exactly the path it would follow alone.
    ``visible`` (m,) per start, where given, is :func:`visible_samples` at the start pose
    (already known: not found again).
    """
    restings = [s[0] for s in starts]
    thetas = [float(s[1]) for s in starts]
    ts = [np.asarray(s[2], dtype=np.float64).copy() for s in starts]
    done = [0] * len(starts)
    active = list(range(len(starts)))
    for it in range(1, iterations + 1):
        if not active:
            break
        Ts = np.stack([pose_matrix(restings[i], thetas[i], ts[i]) for i in active])
        known = [visible[i] if it == 1 and visible is not None else None for i in active]
        todo = [a for a, v in enumerate(known) if v is None]
        found = iter(visible_samples_batch(model, Ts[todo], cam, None, see_through_tolerance)[0] if todo else ())
        vis = [v if v is not None else next(found) for v in known]
        for i in active:
            done[i] = it
        q, n, dist = match_many(points, model, Ts, vis)
        w = robust_weights(dist, huber, trim)
        ok = np.flatnonzero(w.sum(axis=1) >= 3)  # too few weighted pairs: the fit stops where it is
        if not len(ok):
            break
        step, c, _, _ = gauss_newton_steps(points, q[ok], n[ok], w[ok], beta)
        moving = []
        for a, st, ci in zip(ok, step, c):
            i = active[a]
            dth = float(np.clip(st[2], -0.3, 0.3))
            ts[i] = rotation_about_z(dth)[:2, :2] @ (ts[i] - ci) + ci + st[:2]
            thetas[i] += dth
            if not (abs(dth) < tol and np.linalg.norm(st[:2]) < tol):
                moving.append(i)
        active = moving
    poses = list(zip(restings, thetas, ts))
    return evaluate_fits(points, model, poses, cam, depth, huber, trim, beta, see_through_tolerance, done)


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
    poses = [(resting, theta, t)]
    return evaluate_fits(points, model, poses, cam, depth, huber, trim, beta, see_through_tolerance, [iterations])[0]


def evaluate_fits(
    points: FloatArray,
    model: ClampModel,
    poses: Sequence[tuple[RestingPose, float, FloatArray]],
    cam: Camera,
    depth: FloatArray | None,
    huber: float = 0.0015,
    trim: float = 0.9,
    beta: float = 0.1,
    see_through_tolerance: float = 0.006,
    iterations: Sequence[int] | None = None,
) -> list[Fit]:
    """:func:`evaluate_fit` of each ``(resting, theta, t)`` of ``poses`` (one z-buffer call for all)."""
    Ts = np.stack([pose_matrix(r, float(th), t) for r, th, t in poses])
    vis, frac = visible_samples_batch(model, Ts, cam, depth, see_through_tolerance)
    q, n, dist = match_many(points, model, Ts, vis)
    w = robust_weights(dist, huber, trim)
    ok = np.flatnonzero(w.sum(axis=1) >= 3)
    cov = np.full((len(poses), 3, 3), np.inf)
    if len(ok):
        _, c, A, s2 = gauss_newton_steps(points, q[ok], n[ok], w[ok], beta)
        for a, ca, Aa, s2a in zip(ok, c, A, s2):
            lever = np.asarray(poses[a][2]) - ca
            G = np.array([[1.0, 0.0, -lever[1]], [0.0, 1.0, lever[0]], [0.0, 0.0, 1.0]])
            cov[a] = G @ (s2a * np.linalg.inv(Aa)) @ G.T
    fits = []
    for a, (resting, theta, t) in enumerate(poses):
        its = 0 if iterations is None else iterations[a]
        t64 = np.asarray(t, dtype=np.float64)
        fits.append(Fit(resting, float(theta), t64, dist[a], w[a], cov[a], float(frac[a]), its, vis[a]))
    return fits
