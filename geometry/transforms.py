"""Rigid transforms as 4x4 homogeneous matrices.

``T_a_b`` maps coordinates in frame ``b`` into frame ``a``: ``p_a = T_a_b @ p_b``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray
from geometry.quaternions import check_quaternions, matrix_from_quaternion, quaternion_from_matrix

ORTHONORMAL_TOLERANCE = 1e-4
"""Largest accepted entry of ``|R^T R - I|`` in :func:`check_transform`."""


def check_transform(T: ArrayLike, name: str = "transform", tol: float = ORTHONORMAL_TOLERANCE) -> FloatArray:
    """Validate a rigid 4x4 transform and return it as float64.

    Parameters
    ----------
    T : array-like, shape (4, 4)
        Homogeneous transform.
    name : str
        Name used in the error message.
    tol : float
        Largest accepted deviation from orthonormality and from det(R) = 1.

    Raises
    ------
    ValueError
        If the shape is not (4, 4), an entry is not finite, the last row is not
        (0, 0, 0, 1), or the rotation block is not orthonormal with det +1.
    """
    arr = np.asarray(T, dtype=np.float64)
    if arr.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 homogeneous transform, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    if np.max(np.abs(arr[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {arr[3].tolist()}")
    r = arr[:3, :3]
    err = float(np.max(np.abs(r.T @ r - np.eye(3))))
    if err > tol:
        raise ValueError(f"{name}: rotation block is not orthonormal (max |R^T R - I| = {err:.3g}, tolerance {tol:g})")
    det = float(np.linalg.det(r))
    if abs(det - 1.0) > tol:
        raise ValueError(f"{name}: rotation block has determinant {det:.4f}, expected +1 (a reflection?)")
    return arr


def check_transforms(T: ArrayLike, name: str = "transforms", tol: float = ORTHONORMAL_TOLERANCE) -> FloatArray:
    """Validate a stack of rigid transforms, shape (n, 4, 4); see :func:`check_transform`."""
    arr = np.asarray(T, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise ValueError(f"{name}: expected shape (n, 4, 4), got {arr.shape}")
    for i, t in enumerate(arr):
        check_transform(t, f"{name}[{i}]", tol)
    return arr


def transform_from(R: ArrayLike, p: ArrayLike) -> FloatArray:
    """Build ``T`` from a rotation (..., 3, 3) and a translation (..., 3) -> (..., 4, 4)."""
    r = np.asarray(R, dtype=np.float64)
    t = np.asarray(p, dtype=np.float64)
    shape = np.broadcast_shapes(r.shape[:-2], t.shape[:-1])
    out = np.zeros(shape + (4, 4))
    out[..., :3, :3] = r
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def invert_transform(T: ArrayLike) -> FloatArray:
    """Inverse of rigid transforms, (..., 4, 4) -> (..., 4, 4): ``[R^T, -R^T p]``."""
    arr = np.asarray(T, dtype=np.float64)
    r_t = np.swapaxes(arr[..., :3, :3], -1, -2)
    return transform_from(r_t, -np.einsum("...ij,...j->...i", r_t, arr[..., :3, 3]))


def transform_points(T: ArrayLike, points: ArrayLike) -> FloatArray:
    """Apply ``T_a_b`` to points in frame b: (4, 4), (..., 3) -> (..., 3) in frame a."""
    arr = np.asarray(T, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64)
    return pts @ arr[:3, :3].T + arr[:3, 3]


def transform_from_pose(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """``T`` from position (..., 3) in metres and unit quaternion (..., 4) (w, x, y, z)."""
    return transform_from(matrix_from_quaternion(check_quaternions(q)), p)


def pose_from_transform(T: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Position (..., 3) and unit quaternion (..., 4), w >= 0, from transforms (..., 4, 4)."""
    arr = np.asarray(T, dtype=np.float64)
    return arr[..., :3, 3].copy(), quaternion_from_matrix(arr[..., :3, :3])


def rotation_about_z(yaw: float | ArrayLike) -> FloatArray:
    """Rotation matrices about +z by ``yaw`` radians, shape (...) -> (..., 3, 3)."""
    a = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def rotation_about_axis(axis: ArrayLike, angle: float) -> FloatArray:
    """Rotation matrix (3, 3) about a unit ``axis`` (3,) by ``angle`` radians (Rodrigues)."""
    from geometry.quaternions import exp

    n = np.asarray(axis, dtype=np.float64)
    n = n / np.linalg.norm(n)
    return matrix_from_quaternion(exp(n * angle))


def yaw_of(T: ArrayLike) -> float:
    """Heading of the frame's x axis about the world z axis, radians in (-pi, pi]."""
    arr = np.asarray(T, dtype=np.float64)
    return float(np.arctan2(arr[1, 0], arr[0, 0]))


def wrap_angle(a: float | ArrayLike, period: float = 2.0 * np.pi) -> FloatArray:
    """Wrap angles to ``[-period/2, period/2)``; ``period=pi`` for 2-fold symmetric objects."""
    arr = np.asarray(a, dtype=np.float64)
    return (arr + 0.5 * period) % period - 0.5 * period


def rotation_error_deg(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Geodesic angle between two rotations (3, 3), degrees."""
    r = np.asarray(R_a, dtype=np.float64).T @ np.asarray(R_b, dtype=np.float64)
    c = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))
