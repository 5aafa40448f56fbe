"""The thesis baseline: exact round trips on synthetic depth."""

from __future__ import annotations

import numpy as np

from geometry.camera import backproject
from geometry.transforms import transform_points
from pose.baseline import box_centre_pixel
from pose.estimate import estimate, estimate_detailed
from sim import workcell as wc


def test_box_centre_pixel_is_the_floor_of_the_centre() -> None:
    assert box_centre_pixel(np.array([10.0, 20.0, 21.0, 31.0])) == (15, 25)
    assert box_centre_pixel(np.array([10.0, 20.0, 20.0, 30.0])) == (15, 25)
    assert box_centre_pixel(np.array([10.2, 20.9, 11.7, 21.0])) == (10, 20)


def test_center_round_trip_is_exact(camera: tuple[np.ndarray, np.ndarray]) -> None:
    K, T = camera
    rng = np.random.default_rng(0)
    depth = np.zeros((480, 640))
    dets, truth = [], []
    for u, v in rng.integers([20, 20], [620, 460], size=(5, 2)):
        z = float(rng.uniform(0.4, 1.5))
        depth[v, u] = z
        truth.append(transform_points(T, backproject(np.array([u, v], dtype=float), z, K)))
        # a box whose centre floors to (u, v)
        dets.append((np.array([u - 4.0, v - 3.0, u + 4.5, v + 3.5]), 0.9, 2))
    poses = estimate(dets, depth, K, T, method="center")
    assert len(poses) == 5
    for p, t in zip(poses, truth):
        np.testing.assert_allclose(p.position, t, atol=1e-12)
        assert not p.has_yaw and p.n_points == 1
        np.testing.assert_array_equal(p.T_base_object[:3, :3], np.eye(3))


def test_center_table_takes_z_from_the_support(camera: tuple[np.ndarray, np.ndarray]) -> None:
    K, T = camera
    depth = np.full((480, 640), 0.9)
    dets = [(np.array([100.0, 100.0, 110.0, 110.0]), 1.0, 1), (np.array([300.0, 200.0, 310.0, 210.0]), 1.0, 2)]
    measured = estimate(dets, depth, K, T, method="center")
    table = estimate(dets, depth, K, T, method="center_table")
    assert table[0].position[2] == wc.TABLE_TOP_Z + wc.RAIL_HEIGHT
    assert table[1].position[2] == wc.TABLE_TOP_Z
    for a, b in zip(measured, table):
        np.testing.assert_array_equal(a.position[:2], b.position[:2])


def test_center_skips_a_hole_at_the_centre(camera: tuple[np.ndarray, np.ndarray]) -> None:
    K, T = camera
    depth = np.full((480, 640), 0.9)
    depth[105, 105] = 0.0
    poses, skipped = estimate_detailed([(np.array([100.0, 100.0, 110.0, 110.0]), 1.0, 2)], depth, K, T, "center")
    assert poses == [] and len(skipped) == 1
    assert "no valid depth at the box centre pixel (105, 105)" in skipped[0].reason
