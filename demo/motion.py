"""From planned TCP trajectories to joint paths the simulated Panda can follow."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from geometry.quaternions import quaternion_from_matrix
from geometry.transforms import transform_from_pose
from sim import robot

IK = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, bool]]


class Unreachable(RuntimeError):
    """IK failed somewhere along a planned trajectory."""


def solve_far(ik: IK, T_goal: np.ndarray, q_from: np.ndarray) -> tuple[np.ndarray, bool]:
    """IK of a goal pose (4, 4) the arm moves to in joint space: from ``q_from`` (9,), then from
    :func:`sim.robot.ik_seeds`; the first solution found (fingers as in ``q_from``), or the last miss."""
    q_from = np.asarray(q_from, dtype=np.float64)
    q, ok = ik(T_goal, q_from)
    for seed in robot.ik_seeds(T_goal, q_from[robot.ARM_JOINTS :]):
        if ok:
            break
        if not np.array_equal(seed, q_from):
            q, ok = ik(T_goal, seed)
    return q, ok


def joint_path(ik: IK, positions: np.ndarray, quaternions: np.ndarray, q_start: np.ndarray) -> np.ndarray:
    """Joint positions (n, 9) tracking TCP poses ``positions`` (n, 3) m, ``quaternions`` (n, 4).

    IK is warm-started from the previous solution, so the arm stays on one
    branch of the solution set.  Raises :class:`Unreachable` with the index
    of the first pose it cannot reach.
    """
    q = np.asarray(q_start, dtype=np.float64).copy()
    out = np.empty((len(positions), len(q)))
    for i, (p, qu) in enumerate(zip(positions, quaternions)):
        q_new, ok = ik(transform_from_pose(p, qu), q)
        if not ok:
            raise Unreachable(f"no IK solution at sample {i} of {len(positions)} (TCP at {np.round(p, 3).tolist()} m)")
        # a jump of more than ~30 degrees in one joint between neighbouring samples means IK switched branch
        if i > 0 and np.max(np.abs(q_new[:7] - q[:7])) > 0.5:
            raise Unreachable(f"IK jumps {np.degrees(np.max(np.abs(q_new[:7] - q[:7]))):.0f} deg at sample {i}")
        q = q_new
        out[i] = q
    return out


def segment_times(
    joint_path: np.ndarray, positions: np.ndarray, nominal: float, v_max: float = 0.25, w_max: float = 0.8
) -> np.ndarray:
    """Time stamps (n,) s for a path: the nominal pace, slowed where the TCP or a joint would move too fast.

    ``v_max`` caps the TCP speed (m/s) and ``w_max`` every arm joint's speed
    (rad/s) on each segment; ``nominal`` is the planned duration of the path.
    """
    n = len(joint_path)
    dt = np.full(n - 1, nominal / max(n - 1, 1))
    dp = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    dq = np.max(np.abs(np.diff(joint_path[:, :7], axis=0)), axis=1)
    dt = np.maximum(dt, np.maximum(dp / v_max, dq / w_max))
    return np.concatenate([[0.0], np.cumsum(dt)])


def straight_line(T_a: np.ndarray, T_b: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) and quaternions (n, 4) along a straight segment with fixed orientation of ``T_b``."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    positions = T_a[:3, 3] + s * (T_b[:3, 3] - T_a[:3, 3])
    return positions, np.repeat(quaternion_from_matrix(T_b[:3, :3])[None], n, axis=0)
