"""Local frames: demonstrations seen from an object, predictions mapped back to the base.

A TCP pose recorded in the base frame, ``T_base_tcp``, is re-expressed in an
object frame as ``T_object_tcp = inverse(T_base_object) @ T_base_tcp``; a pose
planned in the object frame goes back with ``T_base_tcp = T_base_object @ T_object_tcp``.
Quaternions are composed with the Hamilton product (``q_object_tcp =
conj(q_base_object) * q_base_tcp``), which keeps a sign-continuous series continuous.

Pose covariances (6, 6) are ordered ``[position (m), rotation (rad)]``; the
rotational part is the covariance of a rotation vector ``u`` with
``q = q_aux * exp(u)`` (tangent space at the auxiliary quaternion ``q_aux``, in
the axes of ``q_aux``).  In the base frame the same rotation is
``q_base = exp(R(q_base_object q_aux) u) * (q_base_object q_aux)``, so
:func:`covariance_to_base` maps ``u`` with ``R(q_base_object q_aux)``: exact, no
linearisation.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray
from geometry.quaternions import check_quaternions, conjugate, matrix_from_quaternion, multiply
from geometry.transforms import check_transform, invert_transform, pose_from_transform
from learning.demonstrations import Demonstration
from learning.errors import LearningError


def _frame_rotation(T_base_frame: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    T = check_transform(T_base_frame, "T_base_frame")
    _, q = pose_from_transform(T)
    return T[:3, :3], T[:3, 3], q


def to_frame(positions: ArrayLike, quaternions: ArrayLike, T_base_frame: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Express base-frame TCP poses in another frame: ``T_frame_tcp = inv(T_base_frame) T_base_tcp``.

    Parameters
    ----------
    positions : array-like, shape (n, 3)
        TCP positions in the base frame, m.
    quaternions : array-like, shape (n, 4)
        TCP orientations in the base frame, scalar-first.
    T_base_frame : array-like, shape (4, 4)
        Pose of the target frame in the base frame.

    Returns
    -------
    positions : ndarray, shape (n, 3)
        In the target frame, m: ``R^T (p - t)``.
    quaternions : ndarray, shape (n, 4)
        In the target frame: ``conj(q_base_frame) * q``; signs follow the input.
    """
    R, t, q_bf = _frame_rotation(T_base_frame)
    p = np.asarray(positions, dtype=np.float64)
    # R^T (p - t), as row vectors
    return (p - t) @ R, multiply(conjugate(q_bf), np.asarray(quaternions, dtype=np.float64))


def to_base(positions: ArrayLike, quaternions: ArrayLike, T_base_frame: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`to_frame`: ``p_base = R p + t``, ``q_base = q_base_frame * q``; shapes (n, 3), (n, 4)."""
    R, t, q_bf = _frame_rotation(T_base_frame)
    p = np.asarray(positions, dtype=np.float64)
    return p @ R.T + t, multiply(q_bf, np.asarray(quaternions, dtype=np.float64))


def covariance_to_base(cov: ArrayLike, T_base_frame: ArrayLike, q_aux: ArrayLike) -> FloatArray:
    """Map pose covariances (..., 6, 6) from a frame into the base frame.

    ``cov_base = J cov J^T`` with ``J = blockdiag(R_base_frame, R(q_base_frame * q_aux))``
    (see the module docstring); ``q_aux`` (4,) is the auxiliary quaternion in the
    source frame.  The rotational block of the result is the covariance of the
    base-frame rotation vector ``d`` in ``q_base = exp(d) * q_base_frame * q_aux``.
    """
    R, _, q_bf = _frame_rotation(T_base_frame)
    C = np.asarray(cov, dtype=np.float64)
    if C.shape[-2:] != (6, 6):
        raise ValueError(f"covariance_to_base: expected covariances of shape (..., 6, 6), got {C.shape}")
    J = np.zeros((6, 6))
    J[:3, :3] = R
    J[3:, 3:] = matrix_from_quaternion(multiply(q_bf, check_quaternions(q_aux, "q_aux")))
    return J @ C @ J.T


def demonstration_in_frame(demo: Demonstration, frame: str) -> Demonstration:
    """The demonstration seen from one of its named frames.

    ``frame = "base"`` returns ``demo`` unchanged.  Otherwise the samples become
    ``T_<frame>_tcp`` and every other named frame ``T_<frame>_<name>``.

    Raises
    ------
    LearningError
        (a ValueError) If the demonstration has no frame of that name.
    """
    if frame == demo.frame:
        return demo
    if frame not in demo.frames:
        have = ", ".join(sorted(demo.frames)) or "none"
        raise LearningError(f"{demo.name or 'demonstration'}: no frame {frame!r} in its metadata (has: {have})")
    T_base_frame = demo.frames[frame]
    p, q = to_frame(demo.positions, demo.quaternions, T_base_frame)
    T_frame_base = invert_transform(T_base_frame)
    frames = {k: T_frame_base @ T for k, T in demo.frames.items()}
    return Demonstration(demo.t, p, q, frames, demo.rate_hz, demo.name, frame)
