"""Grasp and approach poses: frames, heights, the hand's symmetry and the fingertip reach."""

from __future__ import annotations

import numpy as np
import pytest

from geometry.transforms import check_transform, invert_transform, rotation_about_z, transform_from, transform_points
from pose.clamp_model import clamp_model
from pose.config import GraspConfig
from pose.grasp import FINGERTIP_REACH, approach_pose, finger_opening, grasp_of_transform, grasp_pose
from pose.records import ObjectPose
from sim import robot
from sim import workcell as wc


def _pose(T: np.ndarray, support_z: float, has_yaw: bool = True) -> ObjectPose:
    return ObjectPose(
        T, 1, 1.0, 100, np.zeros(3), 0.0, has_yaw, "robust", np.zeros(4), 0, info={"support_z": support_z}
    )


def test_upright_grasp_frame() -> None:
    rail_top = wc.TABLE_TOP_Z + wc.RAIL_HEIGHT
    T_obj = transform_from(rotation_about_z(0.3), [0.5, 0.1, rail_top])
    G = check_transform(grasp_pose(_pose(T_obj, rail_top)))
    np.testing.assert_allclose(G[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)  # TCP z down
    assert abs(abs(G[:3, 1] @ T_obj[:3, 1]) - 1.0) < 1e-12  # fingers close across the clamp (its y)
    np.testing.assert_allclose(G[:3, 3], [0.5, 0.1, rail_top + GraspConfig().grasp_height], atol=1e-12)
    A = approach_pose(_pose(T_obj, rail_top))
    np.testing.assert_allclose(A[:3, :3], G[:3, :3])
    np.testing.assert_allclose(A[:3, 3] - G[:3, 3], [0.0, 0.0, GraspConfig().approach_height], atol=1e-12)


def test_the_hand_turns_the_short_way() -> None:
    for yaw in np.linspace(-np.pi, np.pi, 13):
        G = grasp_pose(_pose(transform_from(rotation_about_z(yaw), [0.5, 0.0, 0.0]), 0.0), reference_yaw=0.0)
        assert G[0, 0] >= -1e-12  # TCP x heading within 90 degrees of the reference


def test_lying_clamps_keep_the_fingertips_above_the_table() -> None:
    m = clamp_model()
    cfg = GraspConfig()
    for r in m.resting[1:]:
        T = transform_from(rotation_about_z(1.0) @ r.R, [0.4, 0.2, r.z])
        for lengthwise in (False, True):
            G = check_transform(grasp_of_transform(T, 0.0, cfg, lengthwise=lengthwise))
            assert G[2, 3] - FINGERTIP_REACH >= cfg.fingertip_clearance - 1e-12


def test_the_fingers_close_midway_between_the_clamps_extremes() -> None:
    m = clamp_model()
    upright = transform_from(rotation_about_z(0.7), [0.4, 0.2, wc.TABLE_TOP_Z + wc.RAIL_HEIGHT])
    G = grasp_of_transform(upright, upright[2, 3])
    centre = transform_points(upright, np.array([0.0, 0.0, wc.CLAMP_BASE_HEIGHT / 2]))
    np.testing.assert_allclose(G[:2, 3], centre[:2], atol=1e-12)  # the 20 mm base block, symmetric
    assert finger_opening(upright, G, 0.0) == pytest.approx(wc.CLAMP_WIDTH / 2, abs=3e-4)
    # on its side the fingers close along the clamp's z axis, from the peg's tip to the lever's top
    side = next(r for r in m.resting if r.name.endswith("down-y") and abs(r.R[2, 1]) > 0.99)
    T = transform_from(rotation_about_z(0.7) @ side.R, [0.4, 0.2, side.z])
    G = grasp_of_transform(T, 0.0)
    mid = (wc.CLAMP_HEIGHT - wc.CLAMP_PEG_LENGTH) / 2
    np.testing.assert_allclose(G[:2, 3], transform_points(T, np.array([0.0, 0.0, mid]))[:2], atol=3e-4)
    assert finger_opening(T, G, 0.0) == pytest.approx((wc.CLAMP_HEIGHT + wc.CLAMP_PEG_LENGTH) / 2, abs=3e-4)
    # lengthwise the fingers close on the ends of the 40 mm base, as low as the clearance allows
    L = grasp_of_transform(upright, upright[2, 3], lengthwise=True)
    assert abs(L[:3, 1] @ upright[:3, 0]) == pytest.approx(1.0, abs=1e-12)
    assert L[2, 3] == pytest.approx(upright[2, 3] + FINGERTIP_REACH + GraspConfig().fingertip_clearance, abs=1e-12)
    assert finger_opening(upright, L, 0.0) == pytest.approx(wc.CLAMP_LENGTH / 2, abs=3e-4)


def test_fingertip_reach_matches_the_panda_collision_meshes() -> None:
    poses = robot.link_poses(robot.HOME_QPOS)
    to_tcp = invert_transform(poses[robot.TCP_LINK])
    points = robot.collision_points(robot.HOME_QPOS)
    reach = max(transform_points(to_tcp, points[f])[:, 2].max() for f in robot.FINGER_LINKS)
    assert abs(reach - FINGERTIP_REACH) < 2e-4


def test_no_grasp_without_orientation() -> None:
    with pytest.raises(ValueError, match="has no orientation"):
        grasp_pose(_pose(np.eye(4), 0.0, has_yaw=False))
