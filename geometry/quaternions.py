"""Unit quaternions, scalar-first ``(w, x, y, z)``.

The tangent space at a quaternion is parametrised by rotation vectors: for a
unit quaternion ``q = (cos(a/2), sin(a/2) n)`` the logarithmic map returns
``log(q) = a n`` (the rotation vector, radians) with ``a`` in ``[0, pi]``
after choosing the sign ``w >= 0``; ``exp`` is its inverse.  The map at a base
point ``q_ref`` is ``log_at(q_ref, q) = log(conj(q_ref) * q)`` and
``exp_at(q_ref, u) = q_ref * exp(u)``.

All functions accept arrays of quaternions of shape ``(..., 4)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from common.types import FloatArray

UNIT_TOLERANCE = 1e-3
"""Largest accepted deviation of ``|q|`` from 1 in :func:`check_quaternions`."""


def check_quaternions(q: ArrayLike, name: str = "quaternion", tol: float = UNIT_TOLERANCE) -> FloatArray:
    """Validate an array of unit quaternions and return it normalised.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Scalar-first quaternions.
    name : str
        Name used in the error message.
    tol : float
        Largest accepted ``abs(|q| - 1)``.

    Returns
    -------
    q : ndarray, shape (..., 4)
        float64 copy, renormalised to unit length.

    Raises
    ------
    ValueError
        If the shape is not (..., 4), a value is not finite, or a quaternion is
        not of unit length within ``tol``.
    """
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != 4:
        raise ValueError(f"{name}: expected shape (..., 4) scalar-first (w, x, y, z), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    norm = np.linalg.norm(arr, axis=-1)
    worst = float(np.max(np.abs(norm - 1.0))) if norm.size else 0.0
    if worst > tol:
        raise ValueError(f"{name}: not unit length (largest | |q| - 1 | = {worst:.3g}, tolerance {tol:g})")
    return arr / norm[..., None]


def normalize(q: ArrayLike) -> FloatArray:
    """Scale quaternions to unit length; shape (..., 4) -> (..., 4)."""
    arr = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(arr, axis=-1, keepdims=True)
    if np.any(norm == 0) or not np.all(np.isfinite(arr)):
        raise ValueError("normalize: quaternion of zero length or with NaN/inf")
    return arr / norm


def conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate ``(w, -x, -y, -z)``, the inverse of a unit quaternion."""
    arr = np.array(q, dtype=np.float64)
    arr[..., 1:] *= -1.0
    return arr


def multiply(q1: ArrayLike, q2: ArrayLike) -> FloatArray:
    """Hamilton product ``q1 * q2`` (apply ``q2`` first, then ``q1``).

    Shapes broadcast: (..., 4) x (..., 4) -> (..., 4).
    """
    a = np.asarray(q1, dtype=np.float64)
    b = np.asarray(q2, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    # (w1 w2 - v1.v2, w1 v2 + w2 v1 + v1 x v2)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def log(q: ArrayLike) -> FloatArray:
    """Logarithmic map at the identity: unit quaternion -> rotation vector.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions.  ``q`` and ``-q`` give the same result.

    Returns
    -------
    u : ndarray, shape (..., 3)
        Rotation vectors ``angle * axis`` with ``angle`` in [0, pi], radians.
    """
    arr = np.asarray(q, dtype=np.float64)
    arr = np.where(arr[..., :1] < 0.0, -arr, arr)
    w = np.clip(arr[..., 0], -1.0, 1.0)
    v = arr[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    half = np.arctan2(s, w)
    # u = 2 * atan2(|v|, w) * v / |v|; near s = 0 use the series 2 / w (1 - s^2 / (3 w^2))
    small = s < 1e-8
    safe_s = np.where(small, 1.0, s)
    scale = np.where(small, 2.0 / np.maximum(w, 1e-300), 2.0 * half / safe_s)
    return scale[..., None] * v


def exp(u: ArrayLike) -> FloatArray:
    """Exponential map at the identity: rotation vector -> unit quaternion.

    Parameters
    ----------
    u : array-like, shape (..., 3)
        Rotation vectors, radians.

    Returns
    -------
    q : ndarray, shape (..., 4)
        Unit quaternions ``(cos(|u|/2), sin(|u|/2) u/|u|)``, scalar-first.
    """
    arr = np.asarray(u, dtype=np.float64)
    angle = np.linalg.norm(arr, axis=-1)
    half = 0.5 * angle
    small = angle < 1e-8
    # sin(a/2)/a -> 1/2 - a^2/48 for small a
    sinc = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([np.cos(half)[..., None], sinc[..., None] * arr], axis=-1)


def log_at(q_ref: ArrayLike, q: ArrayLike) -> FloatArray:
    """Tangent-space coordinates of ``q`` at base point ``q_ref``.

    ``log_at(q_ref, q) = log(conj(q_ref) * q)``; shapes broadcast, (..., 4) -> (..., 3).
    """
    return log(multiply(conjugate(q_ref), q))


def exp_at(q_ref: ArrayLike, u: ArrayLike) -> FloatArray:
    """Inverse of :func:`log_at`: ``q_ref * exp(u)``; (..., 4), (..., 3) -> (..., 4)."""
    return multiply(q_ref, exp(u))


def angle_between(q1: ArrayLike, q2: ArrayLike) -> FloatArray:
    """Geodesic angle between rotations, radians in [0, pi]; sign-invariant.

    ``d(q1, q2) = 2 * arccos(|<q1, q2>|)``, computed as ``2 * atan2(|q1^* q2|_v, |w|)``
    for accuracy near 0.  Shapes broadcast, (..., 4) -> (...).
    """
    rel = multiply(conjugate(q1), q2)
    return 2.0 * np.arctan2(np.linalg.norm(rel[..., 1:], axis=-1), np.abs(rel[..., 0]))


def make_continuous(q: ArrayLike) -> FloatArray:
    """Flip signs along a sequence so that consecutive quaternions agree.

    Parameters
    ----------
    q : array-like, shape (n, 4)
        A time series of unit quaternions.

    Returns
    -------
    q : ndarray, shape (n, 4)
        Same rotations, with ``<q[i], q[i+1]> >= 0`` for every ``i``.
    """
    arr = np.array(q, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"make_continuous: expected shape (n, 4), got {arr.shape}")
    if len(arr) < 2:
        return arr
    flips = np.sum(arr[1:] * arr[:-1], axis=1) < 0.0
    # each flip toggles the sign of every later sample
    sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)])
    return arr * sign[:, None]


def align_to(q: ArrayLike, q_ref: ArrayLike) -> FloatArray:
    """Choose the sign of each quaternion so that ``<q, q_ref> >= 0``.

    Shapes: ``q`` (..., 4), ``q_ref`` (4,) or broadcastable -> (..., 4).
    """
    arr = np.asarray(q, dtype=np.float64)
    dot = np.sum(arr * np.asarray(q_ref, dtype=np.float64), axis=-1, keepdims=True)
    return np.where(dot < 0.0, -arr, arr)


def mean(q: ArrayLike, weights: ArrayLike | None = None) -> FloatArray:
    """Sign-invariant average rotation (Markley et al. 2007), shape (n, 4) -> (4,).

    The eigenvector of ``sum_i w_i q_i q_i^T`` with the largest eigenvalue;
    returned with ``w >= 0``.
    """
    arr = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    wts = np.ones(len(arr)) if weights is None else np.asarray(weights, dtype=np.float64)
    m = (arr * wts[:, None]).T @ arr
    _, vecs = np.linalg.eigh(m)
    out = vecs[:, -1]
    return out if out[0] >= 0 else -out


def matrix_from_quaternion(q: ArrayLike) -> FloatArray:
    """Rotation matrices from quaternions (normalised first), (..., 4) -> (..., 3, 3)."""
    arr = np.asarray(q, dtype=np.float64)
    w, x, y, z = np.moveaxis(arr / np.linalg.norm(arr, axis=-1, keepdims=True), -1, 0)
    # the standard unit-quaternion matrix, written out: scipy's Rotation costs ~80 us per call here
    out = np.empty(arr.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    out[..., 0, 1] = 2.0 * (x * y - w * z)
    out[..., 0, 2] = 2.0 * (x * z + w * y)
    out[..., 1, 0] = 2.0 * (x * y + w * z)
    out[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    out[..., 1, 2] = 2.0 * (y * z - w * x)
    out[..., 2, 0] = 2.0 * (x * z - w * y)
    out[..., 2, 1] = 2.0 * (y * z + w * x)
    out[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return out


def quaternion_from_matrix(r: ArrayLike) -> FloatArray:
    """Unit quaternions (w >= 0) from rotation matrices, (..., 3, 3) -> (..., 4)."""
    arr = np.asarray(r, dtype=np.float64)
    flat = Rotation.from_matrix(arr.reshape(-1, 3, 3)).as_quat(scalar_first=True, canonical=True)
    return flat.reshape(arr.shape[:-2] + (4,))


def rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors by quaternions: ``q * (0, v) * conj(q)``; (..., 4), (..., 3) -> (..., 3)."""
    vq = np.concatenate([np.zeros(np.shape(v)[:-1] + (1,)), np.asarray(v, dtype=np.float64)], axis=-1)
    return multiply(multiply(q, vq), conjugate(q))[..., 1:]


def pairwise_angle(q1: ArrayLike, q2: ArrayLike, out: FloatArray | None = None) -> FloatArray:
    """Geodesic angles between every pair of two sets of rotations; sign-invariant.

    ``d[i, j] = 2 * arccos(|<q1[i], q2[j]>|)``, radians in [0, pi], from one matrix
    product; for large sets this is much faster than broadcasting :func:`angle_between`.
    Near 0 the arccos form resolves angles to about 3e-8 rad only; use
    :func:`angle_between` where small angles must be exact.

    Parameters
    ----------
    q1 : array-like, shape (n, 4)
        Unit quaternions.
    q2 : array-like, shape (m, 4)
        Unit quaternions.
    out : ndarray, shape (n, m), float64, optional
        Buffer to write the result into.

    Returns
    -------
    d : ndarray, shape (n, m)
        Angles in radians.
    """
    a = np.asarray(q1, dtype=np.float64)
    b = np.asarray(q2, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 4 or b.ndim != 2 or b.shape[1] != 4:
        raise ValueError(f"pairwise_angle: expected shapes (n, 4) and (m, 4), got {a.shape} and {b.shape}")
    d = np.matmul(a, b.T, out=out)
    np.abs(d, out=d)
    np.minimum(d, 1.0, out=d)
    np.arccos(d, out=d)
    d *= 2.0
    return d


def slerp(q0: ArrayLike, q1: ArrayLike, s: ArrayLike) -> FloatArray:
    """Spherical linear interpolation along the shorter arc; sign-invariant.

    ``slerp(q0, q1, s) = q0 * exp(s * log(conj(q0) * q1))``: ``s = 0`` gives ``q0``,
    ``s = 1`` gives ``q1`` or ``-q1`` (the one closer to ``q0``).

    Parameters
    ----------
    q0, q1 : array-like, shape (..., 4)
        Unit quaternions; shapes broadcast.
    s : array-like, shape (...)
        Interpolation parameters, usually in [0, 1].

    Returns
    -------
    q : ndarray, shape (..., 4)
        Unit quaternions, on the same hemisphere as ``q0``.
    """
    u = log_at(q0, q1)
    return exp_at(q0, np.asarray(s, dtype=np.float64)[..., None] * u)
