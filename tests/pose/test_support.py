"""Known workcell surfaces and RANSAC planes."""

from __future__ import annotations

import numpy as np

from geometry.transforms import transform_points
from pose.config import SupportConfig
from pose.support import RAIL_TOP_Z, Plane, fit_table, known_support_height, known_support_mask, levelling
from sim import workcell as wc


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


def _plane_points(rng: np.random.Generator, n: np.ndarray, offset: float, half: float, k: int) -> np.ndarray:
    xy = rng.uniform(-half, half, (k, 2))
    return np.column_stack([xy, (offset - xy @ n[:2]) / n[2]])  # n . p = offset


def test_ransac_finds_the_table_exactly() -> None:
    rng = np.random.default_rng(4)
    n = np.array([0.02, -0.03, 1.0])
    n /= np.linalg.norm(n)
    table = _plane_points(rng, n, 0.004, 0.2, 3000)
    clutter = rng.uniform([-0.2, -0.2, 0.02], [0.2, 0.2, 0.2], (500, 3))
    plane = fit_table(np.vstack([table, clutter]), SupportConfig())
    assert plane is not None and plane.inliers == 3000
    np.testing.assert_allclose(plane.normal, n, atol=1e-9)
    assert abs(plane.offset - 0.004) < 1e-9


def test_ransac_prefers_the_table_under_a_view_of_rail_tops() -> None:
    rng = np.random.default_rng(5)
    n = np.array([0.0, 0.0, 1.0])
    rails = _plane_points(rng, n, wc.RAIL_HEIGHT, 0.1, 3000)
    table = _plane_points(rng, n, 0.0, 0.1, 1500)
    plane = fit_table(np.vstack([rails, table]), SupportConfig())
    assert plane is not None and abs(plane.offset) < 1e-9 and plane.inliers == 1500
    # a second plane at another height is not mistaken for the table
    shelf = _plane_points(rng, n, -0.05, 0.1, 1500)
    plane = fit_table(np.vstack([rails, shelf]), SupportConfig())
    assert plane is not None and abs(plane.offset - wc.RAIL_HEIGHT) < 1e-9


def test_ransac_rejects_steep_planes_and_too_few_points() -> None:
    rng = np.random.default_rng(6)
    yz = rng.uniform(-0.2, 0.2, (3000, 2))
    wall = np.column_stack([np.full(3000, 0.2), yz])
    assert fit_table(wall, SupportConfig()) is None
    assert fit_table(_plane_points(rng, np.array([0.0, 0.0, 1.0]), 0.0, 0.1, 100), SupportConfig()) is None


def test_levelling_puts_the_plane_on_the_table_top() -> None:
    n = np.array([0.01, 0.02, 1.0])
    n /= np.linalg.norm(n)
    plane = Plane(n, 0.007)
    T = levelling(plane)
    pts = _plane_points(np.random.default_rng(7), n, 0.007, 0.3, 50)
    lev = transform_points(T, pts)
    np.testing.assert_allclose(lev[:, 2], wc.TABLE_TOP_Z, atol=1e-12)
    np.testing.assert_allclose(T[:3, :3] @ n, [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_array_equal(levelling(Plane(np.array([0.0, 0.0, 1.0]), 0.0)), np.eye(4))


def test_plane_frame() -> None:
    rail = Plane(np.array([0.0, 0.0, 1.0]), 0.012)
    T = rail.frame(np.array([0.3, 0.2, 0.05]))
    np.testing.assert_allclose(T, [[1, 0, 0, 0.3], [0, 1, 0, 0.2], [0, 0, 1, 0.012], [0, 0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(rail.height(np.array([[0.0, 0.0, 0.02]])), [0.008])
