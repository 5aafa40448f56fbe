"""Clearance checks: box distances, the obstacle points a depth image gives, the arm against both."""

from __future__ import annotations

import numpy as np
import pytest

from demo.collision import (
    KNOWN_GROW,
    Box,
    Scene,
    bin_boxes,
    box_distance,
    clamp_box,
    first_collision,
    link_points,
    obstacle_points,
    workcell_boxes,
)
from geometry.camera import intrinsics_from_fov, look_at
from geometry.transforms import invert_transform, rotation_about_z, transform_from, transform_points
from sim import robot
from sim import workcell as wc


def test_signed_distance_to_a_turned_box() -> None:
    box = Box(transform_from(rotation_about_z(np.pi / 2), [1.0, 2.0, 3.0]), np.array([0.3, 0.1, 0.2]))
    # the box's x axis runs along base y: half sizes 0.1 along base x, 0.3 along base y
    points = np.array([[1.0, 2.0, 3.0], [1.5, 2.0, 3.0], [1.0, 2.0 + 0.3 + 0.4, 3.0 + 0.2 + 0.3], [1.05, 2.0, 3.0]])
    np.testing.assert_allclose(box_distance(points, box), [-0.1, 0.4, 0.5, -0.05], atol=1e-12)


def test_the_workcell_holds_table_rails_and_bin() -> None:
    T_bin = transform_from(np.eye(3), [0.5, -0.62, wc.TABLE_TOP_Z])
    boxes = workcell_boxes(T_bin)
    assert len(boxes) == 1 + len(wc.RAIL_X) + 5
    on_rail = np.array([[wc.RAIL_X[1], 0.0, wc.TABLE_TOP_Z + wc.RAIL_HEIGHT - 0.001]])
    assert min(box_distance(on_rail, b)[0] for b in boxes[1:4]) < 0
    in_bin_wall = np.array([[0.5, -0.62 + wc.BIN_SIZE[1] / 2 - wc.BIN_WALL / 2, 0.05]])
    assert min(box_distance(in_bin_wall, b)[0] for b in boxes[4:]) < 0
    above_table = np.array([[0.43, 0.3, 0.001]])  # between two rails
    assert all(box_distance(above_table, b)[0] > 0 for b in boxes)


def flat_table_depth(T_base_camera: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Depth (H, W) of the plane z = 0 seen by the camera (0 where it looks above the horizon)."""
    w, h = size
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, dtype=float)], -1)
    R, t = T_base_camera[:3, :3], T_base_camera[:3, 3]
    dz = rays @ R[2]
    z = np.where(dz < -1e-9, -t[2] / np.where(dz < -1e-9, dz, -1.0), 0.0)
    return z


def test_obstacle_points_are_what_stands_on_the_table_except_the_target() -> None:
    size = (320, 240)
    K = intrinsics_from_fov(*size, 45.0)
    T_bc = look_at([0.5, 0.6, 0.6], [0.5, 0.0, 0.0])
    depth = flat_table_depth(T_bc, K, size)
    assert len(obstacle_points(depth, K, T_bc, transform_from(np.eye(3), [0.5, 0.0, 0.0]), step=1)) == 0
    # a 3 cm block standing on the table in front of the camera, seen from above: its top face
    block = np.array([0.5, 0.05, 0.03])
    uv = (K @ transform_points(invert_transform(T_bc), block[None])[0]).ravel()
    col, row = int(uv[0] / uv[2]), int(uv[1] / uv[2])
    ray = transform_points(invert_transform(T_bc), block[None])[0]
    depth[row - 2 : row + 3, col - 2 : col + 3] = ray[2]
    far_target = transform_from(np.eye(3), [0.3, -0.2, 0.0])
    pts = obstacle_points(depth, K, T_bc, far_target, step=1)
    assert len(pts) > 0 and np.all((pts[:, 2] > 0.02) & (pts[:, 2] < 0.04))
    # the same block is the target itself: nothing is left
    assert len(obstacle_points(depth, K, T_bc, transform_from(np.eye(3), [0.5, 0.05, 0.02]), step=1)) == 0
    # a known box within KNOWN_GROW of the block takes its points; one farther away leaves them
    beside = Box(transform_from(np.eye(3), [0.5, 0.05 + 0.007, 0.03]), np.array([0.05, 0.005, 0.03]))  # 2 mm away
    assert 0.002 < KNOWN_GROW
    assert len(obstacle_points(depth, K, T_bc, far_target, step=1, known=[beside])) == 0
    away = Box(transform_from(np.eye(3), [0.5, 0.2, 0.03]), np.array([0.05, 0.005, 0.03]))
    np.testing.assert_array_equal(obstacle_points(depth, K, T_bc, far_target, step=1, known=[away]), pts)


def test_the_bin_boxes_are_the_workcells_last() -> None:
    T_bin = transform_from(np.eye(3), [0.5, -0.62, wc.TABLE_TOP_Z])
    for a, b in zip(bin_boxes(T_bin), workcell_boxes(T_bin)[-5:]):
        np.testing.assert_array_equal(a.T, b.T)
        np.testing.assert_array_equal(a.half, b.half)


@pytest.fixture(scope="module")
def low_q() -> np.ndarray:
    """Joints with the hand pointing down 6 cm above the table, between two rails (below the height above
    which nothing is checked)."""
    T = robot.tcp_pose(robot.HOME_QPOS)
    T[:3, 3] = [0.43, 0.0, 0.06]
    q, ok = robot.ik_solver()(T, robot.HOME_QPOS)
    assert ok
    return q


def test_a_low_arm_is_clear_of_the_workcell_and_a_box_around_the_hand_is_not(low_q: np.ndarray) -> None:
    scene = Scene(workcell_boxes(None), np.zeros((0, 3)))
    assert scene.collides(low_q) == ""
    T_hand = robot.link_poses(low_q)["panda_hand"]
    blocked = Scene([Box(T_hand, np.array([0.05, 0.05, 0.05]))], np.zeros((0, 3)))
    assert "touches workcell part 0" in blocked.collides(low_q)
    on_finger = link_points(low_q)["panda_leftfinger"][:1] + [0.0, 0.0, 0.002]
    assert "panda_leftfinger touches an object" in Scene([], on_finger).collides(low_q)
    path = np.linspace(low_q, low_q, 5)
    assert first_collision(scene, path) == ""
    assert first_collision(blocked, path).endswith("at sample 0 of 5")
    # high above the table nothing is checked: there is nothing to hit
    assert (
        Scene([Box(robot.link_poses(robot.HOME_QPOS)["panda_hand"], np.full(3, 0.05))], np.zeros((0, 3))).collides(
            robot.HOME_QPOS
        )
        == ""
    )


def test_a_carried_clamp_counts_as_part_of_the_arm(low_q: np.ndarray) -> None:
    T_tcp = robot.tcp_pose(low_q)
    carried = clamp_box(transform_from(np.eye(3), [0.0, 0.0, 0.02]))  # in the TCP frame, below the fingertips
    below = transform_points(T_tcp @ carried.T, np.zeros((1, 3)))[0]
    under_it = Scene([], below[None])
    assert under_it.collides(low_q) == ""  # the hand alone is clear of that point
    assert "carried" in under_it.collides(low_q, carried)


@pytest.mark.parametrize("grow", [0.0, 0.004])
def test_the_clamp_box_holds_the_whole_clamp(grow: float) -> None:
    from sim.assets import mesh_for

    T = transform_from(rotation_about_z(0.4), [0.3, 0.2, 0.01])
    verts = transform_points(T, np.asarray(mesh_for("clamp", ()).vertices))
    assert np.all(box_distance(verts, clamp_box(T, grow)) <= -grow + 1e-12)
