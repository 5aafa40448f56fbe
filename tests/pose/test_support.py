"""Known workcell surfaces and RANSAC planes."""

from __future__ import annotations

import numpy as np

from datagen import workcell as wc
from pose.config import SupportConfig
from pose.support import (
    RAIL_TOP_Z,
    Plane,
    fit_planes,
    known_support_height,
    known_support_mask,
    plane_support_mask,
    plane_under,
)


def test_known_support_height_and_mask() -> None:
    xy = np.array([[wc.RAIL_X[0], 0.0], [wc.RAIL_X[0] + wc.RAIL_WIDTH / 2 + 0.002, 0.0], [0.3, 0.0], [0.5, 0.5]])
    np.testing.assert_array_equal(known_support_height(xy), [RAIL_TOP_Z, wc.TABLE_TOP_Z, wc.TABLE_TOP_Z, 0.0])
    np.testing.assert_array_equal(known_support_height(xy, grow=0.004)[:2], [RAIL_TOP_Z, RAIL_TOP_Z])
    cfg = SupportConfig()
    pts = np.array(
        [
            [0.30, 0.0, 0.001],  # table
            [0.30, 0.0, 0.004],  # above the table: object
            [wc.RAIL_X[1], 0.1, RAIL_TOP_Z + 0.001],  # rail top
            [wc.RAIL_X[1], 0.1, RAIL_TOP_Z + 0.004],  # on the rail: object
            [wc.RAIL_X[1] + wc.RAIL_WIDTH / 2 + 0.001, 0.1, 0.006],  # rail side face
        ]
    )
    np.testing.assert_array_equal(known_support_mask(pts, cfg), [True, False, True, False, True])


def test_ransac_recovers_two_parallel_planes_exactly() -> None:
    rng = np.random.default_rng(4)
    n = np.array([0.02, -0.03, 1.0])
    n /= np.linalg.norm(n)
    xy = rng.uniform(-0.05, 0.05, (600, 2))
    low = np.column_stack([xy, (0.1 - n[:2] @ xy.T) / n[2]])  # n . p = 0.1
    xy2 = rng.uniform(-0.02, 0.02, (300, 2))
    high = np.column_stack([xy2, (0.112 - n[:2] @ xy2.T) / n[2]])  # 12 mm higher
    clutter = rng.uniform([-0.05, -0.05, 0.13], [0.05, 0.05, 0.16], (40, 3))
    planes = fit_planes(np.vstack([low, high, clutter]), SupportConfig())
    assert len(planes) == 2
    np.testing.assert_allclose(planes[0].normal, n, atol=1e-9)
    assert abs(planes[0].offset - 0.1) < 1e-9 and planes[0].inliers == 600
    assert abs(planes[1].offset - 0.112) < 1e-9 and planes[1].inliers == 300
    obj = np.array([[0.0, 0.0, 0.125], [0.001, 0.0, 0.13]])
    assert plane_under(obj, planes, SupportConfig()) is planes[1]


def test_ransac_rejects_steep_planes_and_too_few_points() -> None:
    rng = np.random.default_rng(5)
    yz = rng.uniform(-0.05, 0.05, (300, 2))
    wall = np.column_stack([np.full(300, 0.2), yz])
    assert fit_planes(wall, SupportConfig()) == []
    assert fit_planes(wall[:10], SupportConfig()) == []


def test_plane_support_mask_and_frame() -> None:
    table = Plane(np.array([0.0, 0.0, 1.0]), 0.0)
    rail = Plane(np.array([0.0, 0.0, 1.0]), 0.012)
    pts = np.array([[0, 0, 0.001], [0, 0, -0.01], [0, 0, 0.006], [0, 0, 0.0125], [0, 0, 0.02]])
    np.testing.assert_array_equal(plane_support_mask(pts, [table, rail], SupportConfig()), [1, 1, 0, 1, 0])
    T = rail.frame(np.array([0.3, 0.2, 0.05]))
    np.testing.assert_allclose(T, [[1, 0, 0, 0.3], [0, 1, 0, 0.2], [0, 0, 1, 0.012], [0, 0, 0, 1]], atol=1e-15)
