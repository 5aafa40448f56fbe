"""demo.blind_spot: the table a bin on the left hides from the workstation camera, and the look into it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely.geometry as sg

from demo.blind_spot import VIEW_HEIGHT, blind_spot, objects_in, view_pose
from geometry.camera import intrinsics_from_fov
from sim import workcell as wc


def bin_at(x: float, y: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, 3] = [x, y]
    return T


def test_a_bin_on_the_left_hides_a_band_beyond_its_wall_from_the_camera() -> None:
    region = blind_spot(bin_at(0.5, 0.62), wc.workstation_camera_pose())
    assert region is not None
    # the wall facing the table stands at y = 0.50; its rim, cast from the camera at (0.50, 1.02, 0.59)
    # onto 1 cm above the table, falls at y = 0.50 - 0.52 * 0.09 / 0.49 = 0.4045 in front of the bin
    x0, y0, x1, y1 = region.bounds
    assert y0 == pytest.approx(0.50 - 0.52 * 0.09 / 0.49, abs=1e-9)
    assert region.contains(region.centroid) and 0.40 < region.centroid.y < 0.50
    assert x0 < 0.41 and x1 > 0.59  # wider than the bin: the rim is cast outwards from the camera
    assert not region.contains(sg.Point(0.5, 0.62)) and not region.contains(sg.Point(0.5, 0.51))  # the bin's own
    assert region.area == pytest.approx(0.025, abs=0.003)
    # on the right, the bin stands beyond the table as the camera sees it: nothing within reach is hidden
    assert blind_spot(bin_at(0.5, -0.62), wc.workstation_camera_pose()) is None


def test_the_view_puts_the_wrist_camera_over_the_blind_spot_looking_down() -> None:
    region = blind_spot(bin_at(0.5, 0.62), wc.workstation_camera_pose())
    assert region is not None
    T = view_pose(region)
    camera = T @ wc.tcp_from_wrist_camera()
    np.testing.assert_allclose(camera[:2, 3], region.centroid.coords[0], atol=1e-12)
    assert camera[2, 3] == pytest.approx(wc.TABLE_TOP_Z + VIEW_HEIGHT)
    np.testing.assert_allclose(camera[:3, 2], [0.0, 0.0, -1.0])  # the optical axis points down
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_a_tilted_view_looks_at_the_same_point_from_nearer_the_base() -> None:
    region = sg.Point(0.72, -0.49).buffer(0.04)  # 0.87 m out: the arm reaches no view straight above it
    T = view_pose(region, 0.30, 30.0)
    camera = T @ wc.tcp_from_wrist_camera()
    target = np.array([0.72, -0.49, wc.TABLE_TOP_Z])
    np.testing.assert_allclose(camera[:3, 3] + 0.30 * camera[:3, 2], target, atol=1e-12)  # the axis hits it
    assert np.degrees(np.arccos(-camera[2, 2])) == pytest.approx(30.0)
    assert np.hypot(*camera[:2, 3]) == pytest.approx(np.hypot(0.72, -0.49) - 0.30 * np.sin(np.radians(30.0)))
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_objects_in_the_blind_spot_are_the_raised_patches_inside_it() -> None:
    T_bin = bin_at(0.5, 0.62)
    region = blind_spot(T_bin, wc.workstation_camera_pose())
    assert region is not None
    T_cam = view_pose(region) @ wc.tcp_from_wrist_camera()
    K = intrinsics_from_fov(640, 480, 70.0)
    depth = np.full((480, 640), VIEW_HEIGHT)  # the table, straight below

    def pixel(x: float, y: float) -> tuple[int, int]:
        p = np.linalg.inv(T_cam) @ [x, y, 0.0, 1.0]
        u = K @ (p[:3] / p[2])
        return int(round(u[1])), int(round(u[0]))

    r, c = pixel(0.48, 0.46)  # a 2 cm tall object in the band
    depth[r - 6 : r + 6, c - 8 : c + 8] = VIEW_HEIGHT - 0.02
    r2, c2 = pixel(0.48, 0.36)  # ... one outside it, in the camera's view
    depth[r2 - 6 : r2 + 6, c2 - 8 : c2 + 8] = VIEW_HEIGHT - 0.02
    r3, c3 = pixel(0.52, 0.43)  # ... and a patch too small to be an object
    depth[r3 - 2 : r3 + 2, c3 - 2 : c3 + 2] = VIEW_HEIGHT - 0.02
    found = objects_in(region, depth, K, T_cam, T_bin)
    assert len(found) == 1
    assert found[0].mask is not None and int(found[0].mask.sum()) == 12 * 16
    assert found[0].bbox_xyxy.tolist() == [c - 8, r - 6, c + 8, r + 6] and found[0].score == 0.0


@pytest.mark.slow
def test_the_hand_finds_a_clamp_the_bin_hides_from_the_camera(tmp_path: Path) -> None:
    from demo import bench
    from demo.cleanup import Cleanup, LookConfig
    from demo.perception import Calibration, Perception
    from demo.pipeline import episode_world
    from sim import robot

    # seed 2039, episode 3: clamp_loose_0 lies 5 cm beyond the wall of a bin on the left, 0 % visible
    world = episode_world(bench.episode_config(bench.BenchConfig(episodes=4, seed=2039), 3))
    assert world.visibility()["clamp_loose_0"] == 0.0
    perception = Perception(Calibration(world.model.K(), wc.workstation_camera_pose(), tmp_path))
    cleanup = Cleanup(world, perception, {}, "via", LookConfig())
    found = cleanup.look_behind_bin()
    truth = world.pose_of("clamp_loose_0")[:3, 3]
    assert len(found) == 1 and np.linalg.norm(found[0].position - truth) < 0.002
    assert cleanup.looks[-1]["camera"] == "wrist" and len(cleanup.frames) == 1
    np.testing.assert_allclose(world.qpos()[:7], robot.HOME_QPOS[:7], atol=0.02)  # home again, out of the view
