"""Board poses for simulated capture, the plate mount and the robot's collision geometry (no rendering)."""

from __future__ import annotations

import numpy as np

from calibration.board import Chessboard
from calibration.poses import (
    PlateConfig,
    PoseConfig,
    T_gripper_board,
    collision_free,
    distance_to_box,
    facing_rotation,
    plate_extent,
    visible,
)
from geometry.transforms import invert_transform, transform_from, transform_points
from sim import robot as rb
from sim.workcell import CameraModel, workstation_camera_pose

BOARD = Chessboard(9, 6, 0.03)


def test_distance_to_box_is_exact() -> None:
    lo, hi = np.zeros(3), np.ones(3)
    pts = np.array([[0.5, 0.5, 0.5], [2.0, 0.5, 0.5], [2.0, 2.0, 0.5], [-1.0, -1.0, -1.0]])
    np.testing.assert_allclose(distance_to_box(pts, lo, hi), [0.0, 1.0, np.sqrt(2.0), np.sqrt(3.0)])


def test_board_mount_faces_away_from_the_hand_on_the_tcp_axis() -> None:
    plate = PlateConfig()
    T = T_gripper_board(BOARD, plate)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)  # board z = -TCP z
    np.testing.assert_allclose(transform_points(T, BOARD.centre()), [0.0, 0.0, plate.standoff], atol=1e-12)
    lo, hi = plate_extent(BOARD, plate)
    np.testing.assert_allclose(hi - lo, [12 * 0.03, 9 * 0.03, plate.thickness])  # 10 x 7 squares + 1-square margins


def test_facing_rotation_looks_back_at_the_camera() -> None:
    T_wc = workstation_camera_pose()
    centre = np.array([0.5, 0.3, 0.35])
    R = facing_rotation(centre, T_wc)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    to_camera = T_wc[:3, 3] - centre
    np.testing.assert_allclose(-R[:, 2], to_camera / np.linalg.norm(to_camera), atol=1e-12)
    T = transform_from(R, centre - R @ BOARD.centre())
    cam = CameraModel()
    assert visible(invert_transform(T_wc) @ T, BOARD, cam.K(), (cam.width, cam.height), PoseConfig())
    # seen from behind it is not visible
    flipped = T @ transform_from(np.diag([1.0, -1.0, -1.0]), [0, 0, 0])
    assert not visible(invert_transform(T_wc) @ flipped, BOARD, cam.K(), (cam.width, cam.height), PoseConfig())


def test_collision_vertices_follow_the_links() -> None:
    q = rb.HOME_QPOS
    pts = rb.collision_points(q)
    assert {"panda_link0", "panda_hand", "panda_leftfinger"} <= set(pts)
    local = rb.collision_vertices()["panda_hand"]
    np.testing.assert_allclose(pts["panda_hand"], transform_points(rb.link_poses(q)["panda_hand"], local))


def test_collision_check_catches_the_table_and_the_arm() -> None:
    plate, config = PlateConfig(), PoseConfig()
    q = rb.HOME_QPOS.copy()
    T_wb = rb.tcp_pose(q) @ T_gripper_board(BOARD, plate)
    assert collision_free(q, T_wb, BOARD, plate, config)
    # the same plate put through the forearm
    elbow = rb.link_poses(q)["panda_link4"][:3, 3]
    through_arm = transform_from(T_wb[:3, :3], elbow - T_wb[:3, :3] @ BOARD.centre())
    assert not collision_free(q, through_arm, BOARD, plate, config)
    # the plate on the table top
    low = T_wb.copy()
    low[2, 3] = 0.01
    assert not collision_free(q, low, BOARD, plate, config)
