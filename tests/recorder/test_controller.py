"""The admittance law, the Jacobians and the joint step."""

from __future__ import annotations

import numpy as np
import pytest

from recorder.config import TeachConfig
from recorder.controller import (
    admittance_twist,
    check_wrench,
    dls_step,
    minimum_jerk_path,
    motion_duration,
    pinocchio_jacobian,
    tcp_jacobian,
    teach_step,
)
from sim import robot

CFG = TeachConfig()


def test_admittance_is_wrench_over_damping() -> None:
    tw = admittance_twist(np.array([10.0, 0, -5, 0, 0, 1.0]), CFG)
    np.testing.assert_allclose(tw, [0.1, 0.0, -0.05, 0.0, 0.0, 0.2], atol=1e-15)


def test_admittance_is_speed_limited_keeping_the_direction() -> None:
    tw = admittance_twist(np.array([300.0, 400.0, 0, 0, 0, 0]), CFG)  # asks 5 m/s
    np.testing.assert_allclose(tw[:3], [0.15, 0.2, 0.0], atol=1e-15)  # 0.25 m/s along (3, 4)


def test_check_wrench_refuses_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"expected 6 numbers fx fy fz tx ty tz, got shape \(3,\)"):
        check_wrench([1, 2, 3])
    with pytest.raises(ValueError, match="NaN or inf"):
        check_wrench([0, 0, 0, 0, 0, np.nan])


def test_jacobian_predicts_small_motions() -> None:
    q = robot.HOME_QPOS[:7] + np.array([0.3, 0.1, -0.2, 0.2, 0.1, -0.1, 0.2])
    J = tcp_jacobian(q)
    dq = np.full(7, 1e-4)
    T0 = robot.tcp_pose(np.concatenate([q, [0.04, 0.04]]))
    T1 = robot.tcp_pose(np.concatenate([q + dq, [0.04, 0.04]]))
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], J[:3] @ dq, atol=2e-8)


def test_pinocchio_jacobian_is_the_geometric_one() -> None:
    from sim.vulkan import configure_vulkan

    configure_vulkan()
    import sapien

    scene = sapien.Scene()
    panda = robot.load_panda(scene)
    idx = robot.find_link(panda, robot.TCP_LINK).get_index()
    q = robot.HOME_QPOS[:7] + np.array([0.3, 0.1, -0.2, 0.2, 0.1, -0.1, 0.2])
    np.testing.assert_allclose(pinocchio_jacobian(panda.create_pinocchio_model(), idx, q), tcp_jacobian(q), atol=1e-6)


def test_dls_step_follows_the_twist() -> None:
    q = robot.HOME_QPOS[:7]
    J = tcp_jacobian(q)
    dq = dls_step(J, np.array([0.1, 0, 0, 0, 0, 0]), 0.01, 1e-4)
    np.testing.assert_allclose(J @ dq, [1e-3, 0, 0, 0, 0, 0], atol=1e-9)


def test_teach_step_holds_without_a_wrench() -> None:
    q = robot.HOME_QPOS[:7].copy()
    out = teach_step(q, np.zeros(6), CFG, robot.joint_limits()[:7])
    assert np.array_equal(out, q) and out is not q


def test_minimum_jerk_path_ends_and_duration() -> None:
    path, t = minimum_jerk_path(np.zeros(2), np.array([1.0, -2.0]), 1.0, 0.25)
    np.testing.assert_allclose(t, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(path[[0, 2, 4]], [[0, 0], [0.5, -1.0], [1.0, -2.0]])
    assert motion_duration(np.zeros(7), np.full(7, 0.8), 0.8, 0.5) == pytest.approx(1.875)
    assert motion_duration(np.zeros(7), np.zeros(7), 0.8, 0.5) == 0.5
