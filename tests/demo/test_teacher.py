"""The simulated teacher: reachable, deterministic demonstrations that end where the skill frame says."""

from __future__ import annotations

import numpy as np
import pytest

from demo import teacher
from geometry.quaternions import angle_between, matrix_from_quaternion
from geometry.transforms import invert_transform, transform_points


@pytest.fixture(scope="module")
def picks() -> list:
    return teacher.pick_demonstrations(teacher.TeacherConfig(n_demos=4, seed=5))


def test_pick_demonstrations_end_at_the_grasp_in_the_approach_frame(picks: list) -> None:
    for d in picks:
        T = d.frames["approach"]
        # the approach frame's origin is the grasp's TCP position: the last sample sits on it
        np.testing.assert_allclose(transform_points(invert_transform(T), d.positions[-1]), 0.0, atol=1e-9)
        # x points away from the robot, horizontally
        assert T[2, 0] == pytest.approx(0.0)
        assert np.dot(T[:2, 0], T[:2, 3]) > 0
        # the hand points straight down at the end
        R_end = matrix_from_quaternion(d.quaternions[-1])
        np.testing.assert_allclose(R_end[:, 2], [0.0, 0.0, -1.0], atol=1e-9)


def test_demonstrations_are_smooth_and_last_as_configured(picks: list) -> None:
    cfg = teacher.TeacherConfig()
    for d in picks:
        assert cfg.duration[0] - 0.01 <= d.duration <= cfg.duration[1] + 0.01
        speed = np.linalg.norm(np.diff(d.positions, axis=0), axis=1) * cfg.rate_hz
        assert speed.max() < 1.0  # m/s: a person guiding an arm
        assert np.degrees(angle_between(d.quaternions[:-1], d.quaternions[1:])).max() < 3.0


def test_the_teacher_is_deterministic() -> None:
    a = teacher.place_demonstrations(teacher.TeacherConfig(n_demos=2, seed=9))
    b = teacher.place_demonstrations(teacher.TeacherConfig(n_demos=2, seed=9))
    for da, db in zip(a, b):
        np.testing.assert_array_equal(da.as_array(), db.as_array())
        np.testing.assert_array_equal(da.frames["bin"], db.frames["bin"])


def test_place_demonstrations_end_at_the_drop_pose() -> None:
    for d in teacher.place_demonstrations(teacher.TeacherConfig(n_demos=3, seed=2)):
        drop = teacher.drop_pose(d.frames["bin"])
        np.testing.assert_allclose(d.positions[-1], drop[:3, 3], atol=1e-9)
        # it starts with the clamp lifted above a rail
        assert d.positions[0, 2] > teacher.LIFT_HEIGHT


def test_minimum_jerk_profile() -> None:
    tau = np.array([0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(teacher.minimum_jerk(tau), [0.0, 0.5, 1.0, 1.0])


def test_the_carry_frame_runs_from_the_start_to_the_drop_pose() -> None:
    for d in teacher.place_demonstrations(teacher.TeacherConfig(n_demos=2, seed=2)):
        T = d.frames["carry"]
        np.testing.assert_allclose(T[:3, 3], teacher.drop_pose(d.frames["bin"])[:3, 3], atol=1e-12)
        start = transform_points(invert_transform(T), d.positions[0])
        assert start[0] < 0 and start[1] == pytest.approx(0.0, abs=1e-12)  # behind the origin, on the x axis
        np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)
    # the bin on the other side gives the mirror image: in the carry frame, the same start
    a = np.eye(4)
    a[:3, 3] = [0.5, 0.2, 0.12]
    b = a.copy()
    b[1, 3] = -0.2
    drop_right, drop_left = np.eye(4), np.eye(4)
    drop_right[:3, 3] = [0.48, -0.6, 0.11]
    drop_left[:3, 3] = [0.48, 0.6, 0.11]
    in_right = transform_points(invert_transform(teacher.carry_frame(a, drop_right)), a[:3, 3])
    in_left = transform_points(invert_transform(teacher.carry_frame(b, drop_left)), b[:3, 3])
    np.testing.assert_allclose(in_right, in_left, atol=1e-12)
