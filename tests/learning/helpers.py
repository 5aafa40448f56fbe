"""Deterministic synthetic demonstrations for the learning tests."""

from __future__ import annotations

import numpy as np

from geometry.quaternions import exp, exp_at, multiply
from geometry.transforms import transform_from_pose
from learning.demonstrations import Demonstration


def object_pose(seed: int) -> np.ndarray:
    """A seeded object pose T_base_object (4, 4) on a table: random yaw, position in a 0.4 m square."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi)
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    p = np.array([0.4 + rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), 0.0])
    return transform_from_pose(p, q)


def local_pick(n: int, seed: int, speed_warp: float = 0.15) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A pick approach in the object frame: from a seeded start 0.3 m above down onto the object.

    Returns t (n,) s over 2 s, positions (n, 3) m, quaternions (n, 4) (TCP pointing down, a small wobble).
    """
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, n)
    s = t / 2.0
    # monotone time warp: each demonstrator moves at a slightly different pace
    w = s + speed_warp * rng.uniform(-1, 1) * np.sin(np.pi * s) / np.pi
    start = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), 0.3])
    end = np.array([0.0, 0.0, 0.02])
    blend = 3 * w**2 - 2 * w**3
    p = start + blend[:, None] * (end - start)
    p[:, 2] += 0.05 * np.sin(np.pi * w)
    down = np.array([0.0, 1.0, 0.0, 0.0])  # 180 degrees about x: w = 0, the sign trap
    u = np.stack([0.2 * np.sin(2 * np.pi * w), 0.1 * (1 - w), 0.3 * (1 - w) * rng.uniform(-1, 1)], axis=1)
    q = exp_at(down, u)
    return t, p, q


def synthetic_demos(n_demos: int = 4, n: int = 150, seed: int = 0) -> list[Demonstration]:
    """Pick demonstrations recorded in the base frame, each with its own object pose under frame 'object'."""
    demos = []
    for h in range(n_demos):
        T = object_pose(seed * 100 + h)
        t, p_loc, q_loc = local_pick(n, seed * 100 + h)
        p = p_loc @ T[:3, :3].T + T[:3, 3]
        yaw = np.arctan2(T[1, 0], T[0, 0])
        q = multiply(np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]), q_loc)
        q = np.where(q[:, :1] < 0, -q, q)  # canonical w >= 0, as many recorders write: breaks continuity
        demos.append(Demonstration(t, p, q, {"object": T}, 100.0, f"demo_{h}"))
    return demos


def random_quaternions(n: int, seed: int) -> np.ndarray:
    """Seeded random unit quaternions (n, 4) (exp of normal rotation vectors)."""
    return exp(np.random.default_rng(seed).normal(size=(n, 3)))
