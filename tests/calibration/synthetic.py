"""Seeded synthetic eye-to-hand data: exact ground truth, controlled noise."""

from __future__ import annotations

import numpy as np

from geometry.camera import look_at
from geometry.quaternions import angle_between, exp, matrix_from_quaternion, quaternion_from_matrix
from geometry.transforms import invert_transform, rotation_about_axis, transform_from

TARGET = np.array([0.5, 0.3, 0.35])
"""Where the board is shown, base frame, m."""
# the workstation-like camera: on the robot's left, looking down at the target, slightly rolled
T_BASE_CAMERA = look_at([0.52, 1.05, 0.62], TARGET) @ transform_from(rotation_about_axis([0, 0, 1], 0.05), [0, 0, 0])
# board z = -gripper z (the face looks away from the hand), a generic yaw, grid centre near the TCP axis
T_GRIPPER_BOARD = transform_from(
    rotation_about_axis([0.0, 0.0, 1.0], np.radians(10.0)) @ np.diag([1.0, -1.0, -1.0]), [-0.12, 0.07, 0.045]
)
K = np.array([[579.4, 0.0, 319.5], [0.0, 579.4, 239.5], [0.0, 0.0, 1.0]])


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (deg) of the rotation between R_a and R_b (3, 3), accurate to about 1e-14 deg near 0.

    ``rotation_error_deg`` takes the arccos of the trace, whose one rounding step is 1.2e-6 deg: whether an
    exact solver reads 0 or 1.2-2.4e-6 deg is a toss of the last bit (PARK did in 14 % of 1e-15 input
    perturbations), so a threshold near 1e-6 deg held on one CPU only.
    """
    return float(np.degrees(angle_between(quaternion_from_matrix(R_a), quaternion_from_matrix(R_b))))


def random_rotation(rng: np.random.Generator, max_deg: float, axis: np.ndarray | None = None) -> np.ndarray:
    """A rotation (3, 3) of up to ``max_deg`` about a random axis (or about ``axis``)."""
    a = rng.normal(size=3) if axis is None else np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    return matrix_from_quaternion(exp(a * np.radians(rng.uniform(-max_deg, max_deg))))


def perturb(T: np.ndarray, rng: np.random.Generator, rot_deg: float, trans_mm: float) -> np.ndarray:
    """T with a random rotation of std ``rot_deg`` and a translation of std ``trans_mm``."""
    R = matrix_from_quaternion(exp(rng.normal(0.0, np.radians(rot_deg), 3)))
    return transform_from(R @ T[:3, :3], T[:3, 3] + rng.normal(0.0, trans_mm / 1000.0, 3))


def pose_pairs(
    rng: np.random.Generator,
    n: int,
    max_deg: float = 40.0,
    axis: np.ndarray | None = None,
    noise_deg: float = 0.0,
    noise_mm: float = 0.0,
    T_base_camera: np.ndarray = T_BASE_CAMERA,
) -> tuple[np.ndarray, np.ndarray]:
    """T_base_gripper and T_camera_board (n, 4, 4) for a board held in front of the camera.

    The gripper looks towards the camera (TCP z towards it) and turns by up to
    ``max_deg`` about random axes (or ``axis``, in the gripper frame) around
    that attitude; the board poses get the given noise.
    """
    # facing the camera squarely: board axes = camera axes, board centre at the target
    T_base_board = transform_from(T_base_camera[:3, :3], TARGET - T_base_camera[:3, :3] @ [0.12, 0.075, 0.0])
    face = T_base_board @ invert_transform(T_GRIPPER_BOARD)
    g, c = [], []
    for _ in range(n):
        R = face[:3, :3] @ random_rotation(rng, max_deg, axis)
        T_bg = transform_from(R, face[:3, 3] + rng.uniform(-0.08, 0.08, 3))
        T_cb = invert_transform(T_base_camera) @ T_bg @ T_GRIPPER_BOARD
        g.append(T_bg)
        c.append(perturb(T_cb, rng, noise_deg, noise_mm) if noise_deg or noise_mm else T_cb)
    return np.stack(g), np.stack(c)
