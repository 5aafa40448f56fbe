"""Rigid transforms as 4x4 homogeneous matrices.

``T_a_b`` maps coordinates in frame ``b`` into frame ``a``: ``p_a = T_a_b @ p_b``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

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
    n = np.asarray(axis, dtype=np.float64)
    x, y, z = n / np.linalg.norm(n)
    # R = I + sin(a) [n]x + (1 - cos(a)) [n]x^2, written out: forward kinematics calls this per joint
    c, s = np.cos(angle), np.sin(angle)
    v = 1.0 - c
    return np.array(
        [
            [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
            [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
            [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
        ]
    )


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


def transform_error(T_a: ArrayLike, T_b: ArrayLike) -> tuple[float, float]:
    """Rotation and translation difference of two transforms (4, 4) with the same frames.

    Returns
    -------
    rotation_deg : float
        Geodesic angle between the rotation blocks (:func:`rotation_error_deg`), degrees.
    translation_mm : float
        Distance between the origins, ``1000 |p_a - p_b|``, mm (the transforms in metres).
    """
    a = np.asarray(T_a, dtype=np.float64)
    b = np.asarray(T_b, dtype=np.float64)
    return rotation_error_deg(a[:3, :3], b[:3, :3]), 1000.0 * float(np.linalg.norm(a[:3, 3] - b[:3, 3]))


def transform_errors(T_a: ArrayLike, T_b: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """:func:`transform_error` of each pair of two stacks of transforms, (n, 4, 4) -> (n,) deg, (n,) mm."""
    a = np.asarray(T_a, dtype=np.float64)
    b = np.asarray(T_b, dtype=np.float64)
    if a.ndim != 3 or a.shape[1:] != (4, 4) or a.shape != b.shape:
        raise ValueError(f"transform_errors: expected two stacks of shape (n, 4, 4), got {a.shape} and {b.shape}")
    rotation = np.array([rotation_error_deg(x[:3, :3], y[:3, :3]) for x, y in zip(a, b)], dtype=np.float64)
    return rotation, 1000.0 * np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1)


def rotated_std(R_a_b: ArrayLike, std_b: ArrayLike) -> FloatArray:
    """Per-axis standard deviations (3,) in frame a of a vector with independent axes in frame b.

    ``sigma_a_i = sqrt(sum_j R_ij^2 sigma_b_j^2)``; an infinite ``sigma_b_j`` makes every axis it
    reaches infinite (and only those: a zero ``R_ij`` does not carry it, where ``0 * inf`` would be NaN).
    """
    R2 = np.asarray(R_a_b, dtype=np.float64) ** 2
    var_b = np.asarray(std_b, dtype=np.float64) ** 2
    finite = np.isfinite(var_b)
    var_a = R2[:, finite] @ var_b[finite]
    reached = (R2[:, ~finite] > 0).any(axis=1)
    return np.where(reached, np.inf, np.sqrt(var_a))


AXES = "xyz"
"""Axis names of :func:`frame_from_axes`: column 0, 1, 2 of a rotation matrix."""


def _vector3(v: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected a finite 3-vector, got shape {arr.shape} {arr.tolist()}")
    return arr


def frame_from_axes(primary: ArrayLike, hint: ArrayLike, axes: str = "zx", tol: float = 1e-9) -> FloatArray:
    """Rotation matrix (3, 3) of a frame given one exact axis and a hint for a second (Gram-Schmidt).

    With ``a = primary / |primary|``, the frame's ``axes[0]`` axis is ``a`` exactly;
    its ``axes[1]`` axis is the part of ``hint`` perpendicular to ``a``,
    ``b = (h - a (h . a)) / |h - a (h . a)|``; the remaining axis completes a
    right-handed frame, ``c = a x b`` when ``axes`` is cyclic (``"xy"``, ``"yz"``,
    ``"zx"``) and ``c = b x a`` otherwise.

    Parameters
    ----------
    primary : array-like, shape (3,)
        Direction of the exact axis, in the parent frame; need not be unit.
    hint : array-like, shape (3,)
        Rough direction of the second axis, in the parent frame; need not be unit.
    axes : str
        Two different letters of ``"xyz"``: the exact axis, then the hinted one.
    tol : float
        Smallest accepted ``sin`` of the angle between ``hint`` and ``primary``.

    Returns
    -------
    R : ndarray, shape (3, 3)
        ``R_parent_frame``: its columns are the frame's x, y, z axes in the parent frame.

    Raises
    ------
    ValueError
        If a vector is not a finite 3-vector or is zero, ``axes`` is not two different
        axis letters, or ``hint`` is parallel to ``primary`` within ``tol``.
    """
    if len(axes) != 2 or axes[0] == axes[1] or any(c not in AXES for c in axes):
        raise ValueError(f"frame_from_axes: axes must be two different letters of 'xyz', got {axes!r}")
    p = _vector3(primary, "frame_from_axes: primary")
    h = _vector3(hint, "frame_from_axes: hint")
    norm_p, norm_h = float(np.linalg.norm(p)), float(np.linalg.norm(h))
    if norm_p == 0.0 or norm_h == 0.0:
        raise ValueError(f"frame_from_axes: zero vector (|primary| = {norm_p:g}, |hint| = {norm_h:g})")
    a = p / norm_p
    # Gram-Schmidt: b = h - a (h . a), normalised
    b = h - a * (h @ a)
    norm_b = float(np.linalg.norm(b))
    if norm_b < tol * norm_h:
        raise ValueError(f"frame_from_axes: hint {h.tolist()} is parallel to primary {p.tolist()}")
    b = b / norm_b
    i, j = AXES.index(axes[0]), AXES.index(axes[1])
    cyclic = (j - i) % 3 == 1
    R = np.zeros((3, 3))
    R[:, i], R[:, j], R[:, 3 - i - j] = a, b, np.cross(a, b) if cyclic else np.cross(b, a)
    return R


def rotation_between(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """The smallest rotation (3, 3) turning direction ``a`` (3,) onto direction ``b`` (3,).

    ``R = rot(a x b / |a x b|, atan2(|a x b|, a . b))``, so ``R a / |a| = b / |b|``;
    neither vector need be unit.  Parallel vectors give the identity; antiparallel
    ones the half turn ``2 u u^T - I`` about a unit ``u`` perpendicular to ``a``
    (``a`` crossed with the basis vector of its smallest component), one of the
    many smallest rotations.

    Raises
    ------
    ValueError
        If a vector is not a finite 3-vector or is zero.
    """
    va = _vector3(a, "rotation_between: a")
    vb = _vector3(b, "rotation_between: b")
    norm_a, norm_b = float(np.linalg.norm(va)), float(np.linalg.norm(vb))
    if norm_a == 0.0 or norm_b == 0.0:
        raise ValueError(f"rotation_between: zero vector (|a| = {norm_a:g}, |b| = {norm_b:g})")
    axis = np.cross(va, vb)
    s, c = float(np.linalg.norm(axis)), float(va @ vb)
    if s >= 1e-12 * norm_a * norm_b:
        return rotation_about_axis(axis / s, float(np.arctan2(s, c)))
    if c > 0.0:
        return np.eye(3)
    u = np.cross(va, np.eye(3)[int(np.argmin(np.abs(va)))])
    u /= np.linalg.norm(u)
    return 2.0 * np.outer(u, u) - np.eye(3)


def orthonormalize(R: ArrayLike) -> FloatArray:
    """The rotation nearest to each matrix (..., 3, 3) in the Frobenius norm, det +1.

    ``R = U S V^T`` (SVD) -> ``U diag(1, 1, d) V^T`` with ``d = det(U V^T)`` (Kabsch),
    so a reflection is turned into the nearest proper rotation.
    """
    arr = np.asarray(R, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (3, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"orthonormalize: expected finite matrices of shape (..., 3, 3), got {arr.shape}")
    u, _, vt = np.linalg.svd(arr)
    out: FloatArray = u @ vt
    det = np.linalg.det(out)
    if np.any(det < 0.0):
        u[..., :, 2] *= np.where(det < 0.0, -1.0, 1.0)[..., None]
        out = u @ vt
    return out


def matrix_from_rpy(rpy: ArrayLike) -> FloatArray:
    """Rotation matrices from roll, pitch, yaw (URDF), (..., 3) radians -> (..., 3, 3).

    Fixed (extrinsic) axes: roll about x, then pitch about y, then yaw about z,
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``; scipy's ``from_euler("xyz", ...)``.
    """
    arr = np.asarray(rpy, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValueError(f"matrix_from_rpy: expected shape (..., 3) (roll, pitch, yaw), got {arr.shape}")
    flat = Rotation.from_euler("xyz", arr.reshape(-1, 3)).as_matrix()
    return flat.reshape(arr.shape[:-1] + (3, 3))


def rpy_from_matrix(R: ArrayLike) -> FloatArray:
    """Roll, pitch, yaw (..., 3) radians of rotation matrices (..., 3, 3); inverse of :func:`matrix_from_rpy`.

    Roll and yaw in [-pi, pi], pitch in [-pi/2, pi/2].  At pitch = +-pi/2 (gimbal
    lock) only roll -+ yaw is defined; scipy then sets yaw to 0 and warns.
    """
    arr = np.asarray(R, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (3, 3):
        raise ValueError(f"rpy_from_matrix: expected shape (..., 3, 3), got {arr.shape}")
    flat = Rotation.from_matrix(arr.reshape(-1, 3, 3)).as_euler("xyz")
    return flat.reshape(arr.shape[:-2] + (3,))
