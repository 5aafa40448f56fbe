"""demo.blind_spot: the table a bin on the left hides from the workstation camera, and the look into it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely.geometry as sg

from demo.blind_spot import VIEW_HEIGHT, blind_spot, objects_in, shadows, view_pose, views_of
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


def depth_of_boxes(boxes: list[tuple[np.ndarray, np.ndarray]], K: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The workstation camera's depth (H, W) m of the table top with axis-aligned boxes (lo, hi) (3,) on it."""
    T = wc.workstation_camera_pose()
    w, h = size
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([u, v, np.ones_like(u)], axis=-1).reshape(-1, 3).astype(float) @ np.linalg.inv(K).T
    d = rays @ T[:3, :3].T  # base-frame direction of a unit step of depth
    eye = T[:3, 3]
    depth = (wc.TABLE_TOP_Z - eye[2]) / d[:, 2]
    for lo, hi in boxes:  # slabs: the depth where the ray enters the box, where it does
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (lo - eye) / d, (hi - eye) / d
        near, far = np.minimum(a, b).max(axis=1), np.maximum(a, b).min(axis=1)
        hit = (near <= far) & (near > 0)
        depth[hit] = np.minimum(depth[hit], near[hit])
    return depth.reshape(h, w)


def test_a_tall_object_hides_the_table_behind_it_and_a_clamp_sized_one_does_not() -> None:
    K = intrinsics_from_fov(320, 240, 45.0)
    top = wc.TABLE_TOP_Z
    box = (np.array([0.52, -0.23, top]), np.array([0.58, -0.17, top + 0.06]))  # 6 cm, on the table
    small = (np.array([0.40, 0.20, top]), np.array([0.42, 0.24, top + 0.02]))  # a clamp's size
    regions = shadows(depth_of_boxes([box, small], K, (320, 240)), K, wc.workstation_camera_pose(), bin_at(0.5, -0.62))
    assert len(regions) == 1
    # the box's far top edge, cast from the camera (height E above the table) onto 1 cm above the table, falls
    # (6 - 1) cm / (E - 6 cm) of its horizontal distance from the camera beyond it: about 10 cm
    eye = wc.workstation_camera_pose()[:3, 3]
    far_face = np.array([0.55, -0.23])
    reach = (0.06 - 0.01) / (eye[2] - top - 0.06) * np.hypot(*(far_face - eye[:2]))
    away = (far_face - eye[:2]) / np.hypot(*(far_face - eye[:2]))
    assert regions[0].contains(sg.Point(*(far_face + 0.5 * reach * away)))
    assert not regions[0].contains(sg.Point(*(far_face + (reach + 0.03) * away)))
    assert not regions[0].contains(sg.Point(0.55, -0.14))  # in front of the box, seen
    # the bin on the left hides its band, but that is blind_spot's: no shadow of it
    assert len(shadows(depth_of_boxes([box], K, (320, 240)), K, wc.workstation_camera_pose(), bin_at(0.5, 0.62))) == 1


def test_places_close_together_are_looked_at_in_one_view() -> None:
    a, b, c = sg.Point(0.5, 0.0).buffer(0.03), sg.Point(0.6, 0.05).buffer(0.03), sg.Point(0.5, 0.3).buffer(0.03)
    views = views_of([a, b, c])
    assert len(views) == 2 and views[0].equals(a.union(b)) and views[1].equals(c)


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
    found = cleanup.look_where_hidden()
    truth = world.pose_of("clamp_loose_0")[:3, 3]
    assert len(found) == 1 and np.linalg.norm(found[0].position - truth) < 0.002
    assert cleanup.looks[-1]["camera"] == "wrist" and len(cleanup.frames) == 1
    np.testing.assert_allclose(world.qpos()[:7], robot.HOME_QPOS[:7], atol=0.02)  # home again, out of the view


@pytest.mark.slow
def test_the_hand_finds_a_clamp_a_box_hides_from_the_camera(tmp_path: Path) -> None:
    from demo import bench
    from demo.cleanup import Cleanup, LookConfig, plausible, seen_whole
    from demo.perception import Calibration, Perception
    from demo.pipeline import episode_world

    # seed 2043, episode 45: clamp_loose_0 lies behind a 7 cm box as the workstation camera sees it, 0 % visible
    world = episode_world(bench.episode_config(bench.BenchConfig(seed=2043), 45))
    assert world.visibility()["clamp_loose_0"] == 0.0
    perception = Perception(Calibration(world.model.K(), wc.workstation_camera_pose(), tmp_path))
    cleanup = Cleanup(world, perception, {}, "via", LookConfig())
    cleanup.look()
    truth = world.pose_of("clamp_loose_0")[:3, 3]
    regions = [r for r in cleanup.hidden_regions() if r.contains(sg.Point(*truth[:2]))]
    assert len(regions) == 1
    cfg = cleanup.look_cfg
    found = cleanup.hand_look(regions[0], lambda p: plausible(p, cfg) and seen_whole(p, cfg))
    assert found is not None
    kept = [p for p, k in zip(found[3], found[4]) if k]
    assert any(np.linalg.norm(p.position - truth) < 0.002 for p in kept)
