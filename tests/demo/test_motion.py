"""Joint paths and their timing."""

from __future__ import annotations

import numpy as np
import pytest

from demo.motion import Unreachable, joint_path, segment_times, solve_far, straight_line
from geometry.transforms import transform_from
from sim import robot


def fake_ik(T: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, bool]:
    """A toy 'robot' whose joints are the TCP coordinates; unreachable beyond x = 1."""
    out = q.copy()
    out[:3] = T[:3, 3]
    return out, bool(T[0, 3] <= 1.0)


def test_joint_path_follows_the_poses_and_reports_where_it_fails() -> None:
    pos, quat = straight_line(np.eye(4), transform_from(np.eye(3), [0.5, 0.0, 0.0]), 6)
    path = joint_path(fake_ik, pos, quat, np.zeros(9))
    np.testing.assert_allclose(path[:, 0], np.linspace(0.0, 0.5, 6))
    pos, quat = straight_line(np.eye(4), transform_from(np.eye(3), [1.5, 0.0, 0.0]), 4)
    with pytest.raises(Unreachable, match="sample 3 of 4"):
        joint_path(fake_ik, pos, quat, np.zeros(9))


def test_a_branch_switch_of_the_ik_is_refused() -> None:
    pos, quat = straight_line(np.eye(4), transform_from(np.eye(3), [0.9, 0.0, 0.0]), 2)
    with pytest.raises(Unreachable, match="jumps"):
        joint_path(fake_ik, pos, quat, np.zeros(9))


def test_segment_times_respect_the_speed_limits() -> None:
    path = np.zeros((5, 9))
    path[:, 0] = [0.0, 0.1, 0.2, 1.0, 1.0]  # one joint jumps 0.8 rad on the third segment
    positions = np.zeros((5, 3))
    positions[:, 0] = [0.0, 0.0, 0.0, 0.0, 0.5]  # the TCP moves 0.5 m on the last one
    t = segment_times(path, positions, nominal=0.4, v_max=0.25, w_max=0.8)
    np.testing.assert_allclose(np.diff(t), [0.125, 0.125, 1.0, 2.0])


def turning_ik(T: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, bool]:
    """A toy IK that converges only when its first joint starts within 0.1 rad of the goal's bearing."""
    return q.copy(), bool(abs(q[0] - np.arctan2(T[1, 3], T[0, 3])) < 0.1)


def test_solve_far_starts_again_turned_towards_the_goal_and_keeps_the_fingers() -> None:
    q_from = robot.HOME_QPOS.copy()
    q_from[robot.ARM_JOINTS :] = 0.01
    q, ok = solve_far(turning_ik, transform_from(np.eye(3), [0.0, 0.8, 0.1]), q_from)
    assert ok and q[0] == pytest.approx(np.pi / 2)
    np.testing.assert_array_equal(q[robot.ARM_JOINTS :], [0.01, 0.01])
    q, ok = solve_far(turning_ik, transform_from(np.eye(3), [0.8, 0.0, 0.1]), q_from)
    assert ok and q[0] == 0.0  # the joints it started from served: no other seed tried
    _, ok = solve_far(lambda T, q: (q, False), transform_from(np.eye(3), [0.8, 0.0, 0.1]), q_from)
    assert not ok
