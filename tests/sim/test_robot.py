"""The Panda model: forward kinematics against SAPIEN's articulation, IK round trips, joint limits."""

from __future__ import annotations

import numpy as np
import pytest

from sim import robot
from sim.vulkan import configure_vulkan


@pytest.fixture(scope="module")
def panda():  # type: ignore[no-untyped-def]
    configure_vulkan()
    import sapien

    scene = sapien.Scene()
    articulation = robot.load_panda(scene)
    yield articulation
    del scene


def random_qpos(rng: np.random.Generator) -> np.ndarray:
    lim = robot.joint_limits()
    return rng.uniform(lim[:, 0] + 0.05 * np.ptp(lim, axis=1), lim[:, 1] - 0.05 * np.ptp(lim, axis=1))


def test_forward_kinematics_equals_sapien_for_every_link(panda) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = random_qpos(rng)
        panda.set_qpos(q.astype(np.float32))
        ours = robot.link_poses(q.astype(np.float32).astype(np.float64))
        for link in panda.get_links():
            T = link.get_entity_pose().to_transformation_matrix()
            np.testing.assert_allclose(ours[link.get_name()], T, atol=2e-6)  # SAPIEN keeps float32 poses


def test_ik_round_trip_and_limits(panda) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(11)
    lim = robot.joint_limits()
    assert lim.shape == (9, 2) and np.all(lim[:, 0] < lim[:, 1])
    for _ in range(5):
        q = random_qpos(rng)
        target = robot.tcp_pose(q)
        q_init = q + np.r_[rng.normal(0.0, 0.05, robot.ARM_JOINTS), np.zeros(9 - robot.ARM_JOINTS)]
        q_ik, ok = robot.solve_ik(panda, target, q_init)
        assert ok and np.all(q_ik >= lim[:, 0] - 1e-6) and np.all(q_ik <= lim[:, 1] + 1e-6)
        np.testing.assert_allclose(robot.tcp_pose(q_ik), target, atol=2e-5)
        np.testing.assert_array_equal(q_ik[robot.ARM_JOINTS :], q_init[robot.ARM_JOINTS :])  # fingers stay


def test_ik_seeds_turn_towards_the_goal_with_the_fingers_given() -> None:
    goal = np.eye(4)
    goal[:3, 3] = [-0.5, 0.5, 0.1]
    home, turned, reach = robot.ik_seeds(goal, np.array([0.02, 0.02]))
    np.testing.assert_array_equal(home[: robot.ARM_JOINTS], robot.HOME_QPOS[: robot.ARM_JOINTS])
    assert turned[0] == pytest.approx(3 * np.pi / 4) and reach[0] == pytest.approx(3 * np.pi / 4)
    np.testing.assert_array_equal(turned[1 : robot.ARM_JOINTS], robot.HOME_QPOS[1 : robot.ARM_JOINTS])
    np.testing.assert_array_equal(reach[1 : robot.ARM_JOINTS], robot.REACH_QPOS[1 : robot.ARM_JOINTS])
    assert all(np.array_equal(q[robot.ARM_JOINTS :], [0.02, 0.02]) for q in (home, turned, reach))
    goal[:3, 3] = [-0.5, -0.01, 0.1]  # behind the base: the bearing is held inside the first joint's limits
    assert robot.ik_seeds(goal, np.zeros(2))[1][0] == pytest.approx(-robot.joint_limits()[0, 1])


def test_a_far_goal_is_solved_from_the_seeds(panda) -> None:  # type: ignore[no-untyped-def]
    from demo.motion import solve_far

    a, yaw = 0.904, -2.774  # 0.75 m out, a hand yaw damped least squares does not reach from home
    goal = np.eye(4)
    goal[:3, :3] = np.array([[np.cos(yaw), np.sin(yaw), 0.0], [np.sin(yaw), -np.cos(yaw), 0.0], [0.0, 0.0, -1.0]])
    goal[:3, 3] = [0.748 * np.cos(a), 0.748 * np.sin(a), 0.095]
    q, ok = solve_far(lambda T, q0: robot.solve_ik(panda, T, q0), goal, robot.HOME_QPOS)
    assert ok
    np.testing.assert_allclose(robot.tcp_pose(q), goal, atol=1e-4)


def test_link_poses_refuses_a_wrong_shape() -> None:
    with pytest.raises(ValueError, match=r"expected shape \(9,\)"):
        robot.link_poses(np.zeros(7))
