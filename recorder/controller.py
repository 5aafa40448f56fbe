"""The teach-mode controller's functional core: an admittance law and a damped-least-squares joint step.

Admittance (first order): the TCP twist answers the hand wrench,
``v = f / d_lin``, ``w = tau / d_ang`` (base frame, m/s and rad/s), speed-limited.
The twist becomes joint-target increments through the TCP Jacobian,
``dq = J^T (J J^T + l^2 I)^-1 [v; w] dt``, applied to the joints' *targets*,
which the PhysX drives track: with no wrench the targets stay put and the arm
holds where it is; against an obstacle the drive force is limited and the arm
is stopped by the contact, as a compliant arm would be.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from common.types import FloatArray
from geometry.quaternions import log, quaternion_from_matrix
from recorder.config import TeachConfig
from sim import robot

JACOBIAN_STEP = 1e-6
"""Finite-difference step of :func:`tcp_jacobian` (rad)."""


def check_wrench(w: object, name: str = "hand wrench") -> FloatArray:
    """A hand wrench (6,) as float64 (ValueError with the received shape, or on NaN / inf)."""
    arr = np.asarray(w, dtype=np.float64)
    if arr.shape != (6,):
        raise ValueError(f"{name}: expected 6 numbers fx fy fz tx ty tz, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def admittance_twist(wrench: FloatArray, cfg: TeachConfig) -> FloatArray:
    """TCP twist (6,) ``[v (m/s), w (rad/s)]`` of a hand wrench (6,) ``[f (N), tau (N m)]``, base frame."""
    w = check_wrench(wrench)
    v = w[:3] / cfg.linear_damping
    omega = w[3:] / cfg.angular_damping
    # scale each part down to its limit, keeping its direction
    v *= min(1.0, cfg.max_speed / max(float(np.linalg.norm(v)), 1e-12))
    omega *= min(1.0, cfg.max_turn / max(float(np.linalg.norm(omega)), 1e-12))
    return np.concatenate([v, omega])


def tcp_jacobian(q_arm: FloatArray, fingers: float = robot.FINGER_OPEN) -> FloatArray:
    """The TCP's geometric Jacobian (6, 7) at arm joints ``q_arm`` (7,): rows ``[v; w]``, base frame.

    Central differences of the URDF forward kinematics; the angular rows are
    the rotation vector of ``R(q + h e_i) R(q - h e_i)^T / (2 h)``.
    """
    q = np.concatenate([np.asarray(q_arm, dtype=np.float64), [fingers, fingers]])
    J = np.zeros((6, robot.ARM_JOINTS))
    for i in range(robot.ARM_JOINTS):
        dq = np.zeros(len(q))
        dq[i] = JACOBIAN_STEP
        Tp, Tm = robot.tcp_pose(q + dq), robot.tcp_pose(q - dq)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * JACOBIAN_STEP)
        J[3:, i] = log(quaternion_from_matrix(Tp[:3, :3] @ Tm[:3, :3].T)) / (2 * JACOBIAN_STEP)
    return J


def pinocchio_jacobian(
    model: Any, link_index: int, q_arm: FloatArray, fingers: float = robot.FINGER_OPEN
) -> FloatArray:
    """:func:`tcp_jacobian` from SAPIEN's Pinocchio model (about 1000 times faster), same rows and frame.

    Pinocchio's world-frame Jacobian gives the velocity of the point at the base origin;
    the TCP's is ``v_tcp = v_O + w x p_tcp``.
    """
    q = np.concatenate([np.asarray(q_arm, dtype=np.float64), [fingers, fingers]])
    model.compute_forward_kinematics(q)
    p_tcp = np.asarray(model.get_link_pose(link_index).p, dtype=np.float64)
    model.compute_full_jacobian(q)
    J = np.asarray(model.get_link_jacobian(link_index, local=False), dtype=np.float64)[:, : robot.ARM_JOINTS]
    J[:3] += np.cross(J[3:].T, p_tcp).T
    return J


def dls_step(J: FloatArray, twist: FloatArray, dt: float, damping: float) -> FloatArray:
    """Joint increments (7,) ``J^T (J J^T + l^2 I)^-1 twist dt`` (rad) for a twist (6,) held for ``dt`` s."""
    JJt = J @ J.T + damping**2 * np.eye(J.shape[0])
    return np.asarray(J.T @ np.linalg.solve(JJt, np.asarray(twist, dtype=np.float64) * dt))


def teach_step(
    q_target: FloatArray,
    wrench: FloatArray,
    cfg: TeachConfig,
    limits: FloatArray,
    jacobian: Callable[[FloatArray], FloatArray] = tcp_jacobian,
) -> FloatArray:
    """The next arm joint targets (7,) after one control period ``1 / cfg.control_hz`` under ``wrench`` (6,).

    ``limits`` (7, 2): the arm joints' lower and upper limits (rad); targets are kept inside them.
    ``jacobian``: ``q_arm (7,) -> J (6, 7)``, :func:`tcp_jacobian` or a bound :func:`pinocchio_jacobian`.
    A zero wrench returns ``q_target`` unchanged (the arm holds).
    """
    q = np.asarray(q_target, dtype=np.float64)
    twist = admittance_twist(wrench, cfg)
    if not np.any(twist):
        return q.copy()
    dq = dls_step(jacobian(q), twist, 1.0 / cfg.control_hz, cfg.ik_damping)
    return np.clip(q + dq, limits[:, 0], limits[:, 1])


def minimum_jerk_path(q0: FloatArray, q1: FloatArray, duration: float, dt: float) -> tuple[FloatArray, FloatArray]:
    """Joint waypoints (n, k) from ``q0`` to ``q1`` (k,) on the minimum-jerk profile, and their times (n,) s."""
    n = max(2, int(np.ceil(duration / dt)) + 1)
    t = np.linspace(0.0, duration, n, dtype=np.float64)
    s = t / duration
    phase = 10 * s**3 - 15 * s**4 + 6 * s**5
    a, b = np.asarray(q0, dtype=np.float64), np.asarray(q1, dtype=np.float64)
    return np.asarray(a + (b - a) * phase[:, None], dtype=np.float64), t


def motion_duration(q0: FloatArray, q1: FloatArray, joint_speed: float, min_duration: float) -> float:
    """Duration (s) of a minimum-jerk move: the largest joint travel at ``joint_speed`` / 1.875 peak factor."""
    # a minimum-jerk profile peaks at 1.875 x its mean speed: keep the peak at joint_speed
    travel = float(np.max(np.abs(np.asarray(q1) - np.asarray(q0)))) if len(q0) else 0.0
    return max(min_duration, 1.875 * travel / joint_speed)
