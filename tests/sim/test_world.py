"""The demo world: the simulated gripper really holds a clamp, the camera sees the table."""

from __future__ import annotations

import numpy as np
import pytest

from demo.motion import joint_path, segment_times, straight_line
from demo.teacher import lifted
from pose.grasp import grasp_of_transform
from sim import robot
from sim.sampling import SceneConfig, ViewConfig, sample_scene
from sim.world import World


@pytest.fixture(scope="module")
def world() -> World:
    view = ViewConfig()
    spec = sample_scene(3, 0, 1, SceneConfig(min_clamps=2, max_clamps=3, p_on_rail=1.0, p_bin=1.0), view)
    return World(spec, view.camera, depth_noise="kinect", seed=0)


def test_the_camera_sees_the_table_with_noisy_depth(world: World) -> None:
    cap = world.capture()
    assert cap.rgb.shape == (480, 640, 3)
    valid = cap.depth > 0
    assert 0.5 < valid.mean() < 1.0
    assert 0.5 < float(np.median(cap.depth[valid])) < 2.5


@pytest.mark.slow
def test_a_clamp_on_a_rail_is_grasped_lifted_and_released(world: World) -> None:
    name = next(n for n in world.clamp_names() if np.hypot(*world.pose_of(n)[:2, 3]) < 0.7)
    T_obj = world.pose_of(name)
    grasp = grasp_of_transform(T_obj, T_obj[2, 3])
    for a, b in ((world.tcp_pose(), lifted(grasp, 0.08)), (lifted(grasp, 0.08), grasp)):
        pos, quat = straight_line(a, b, 40)
        path = joint_path(world.solve_ik, pos, quat, world.qpos())
        world.set_gripper(robot.FINGER_OPEN)
        world.follow(path, segment_times(path, pos, 1.0))
    world.settle(0.3)
    assert np.linalg.norm(world.tcp_pose()[:3, 3] - grasp[:3, 3]) < 0.003
    world.set_gripper(robot.FINGER_CLOSED)
    world.settle(0.6)
    # the fingers stop on the 20 mm wide clamp instead of closing
    assert world.qpos()[robot.ARM_JOINTS :] == pytest.approx([0.01, 0.01], abs=0.0015)
    pos, quat = straight_line(world.tcp_pose(), lifted(world.tcp_pose(), 0.1), 30)
    world.follow(joint_path(world.solve_ik, pos, quat, world.qpos()), np.linspace(0.0, 1.5, 30))
    world.settle(0.3)
    assert world.pose_of(name)[2, 3] > T_obj[2, 3] + 0.09
    world.set_gripper(robot.FINGER_OPEN)
    world.settle(1.0)
    assert world.pose_of(name)[2, 3] < T_obj[2, 3] + 0.03  # it fell back down onto the rail


def test_the_depenetration_cap_holds_on_the_loose_objects_only_until_lifted(world: World) -> None:
    assert world.loose == {o.name for o in world.spec.objects if o.shape not in ("table", "rail", "bin")}
    assert set(world.clamp_names()) <= world.loose
    world.limit_depenetration(0.5)
    assert [world.bodies[n].max_depenetration_velocity for n in world.loose] == pytest.approx([0.5] * len(world.loose))
    world.limit_depenetration(None)
    assert [world.bodies[n].max_depenetration_velocity for n in world.loose] == pytest.approx([1e32] * len(world.loose))
