"""Pinhole projection and back-projection round trips, look-at frames, frame and pixel convention conversion."""

from __future__ import annotations

import numpy as np
import pytest

from geometry.camera import (
    T_OPENCV_OPENGL,
    backproject,
    check_intrinsics,
    depth_to_points,
    intrinsics_centre_from_edge,
    intrinsics_edge_from_centre,
    intrinsics_from_fov,
    intrinsics_of_window,
    look_at,
    opencv_from_opengl,
    opengl_from_opencv,
    pixels_centre_from_edge,
    pixels_edge_from_centre,
    project,
    rescale_pixels,
)
from geometry.transforms import check_transform, invert_transform, transform_points


def test_intrinsics_from_fov_exact_values() -> None:
    K = intrinsics_from_fov(640, 480, 90.0)
    np.testing.assert_allclose(K, [[240.0, 0.0, 319.5], [0.0, 240.0, 239.5], [0.0, 0.0, 1.0]], atol=1e-12)


def test_project_then_backproject_is_the_identity() -> None:
    rng = np.random.default_rng(0)
    K = np.array([[500.0, 0.7, 320.2], [0.0, 480.0, 241.9], [0.0, 0.0, 1.0]])
    pts = rng.uniform([-0.5, -0.4, 0.3], [0.5, 0.4, 3.0], (200, 3))
    uv = project(pts, K)
    np.testing.assert_allclose(backproject(uv, pts[:, 2], K), pts, atol=1e-12)


def test_principal_point_projects_to_cx_cy() -> None:
    K = intrinsics_from_fov(640, 480, 45.0)
    np.testing.assert_allclose(project([0.0, 0.0, 2.0], K), [319.5, 239.5])


def test_depth_to_points_skips_holes() -> None:
    K = intrinsics_from_fov(4, 3, 60.0)
    depth = np.full((3, 4), 2.0)
    depth[1, 2] = 0.0
    depth[0, 0] = np.nan
    pts, pix = depth_to_points(depth, K)
    assert len(pts) == 10
    assert not {(1, 2), (0, 0)} & {tuple(p) for p in pix}
    np.testing.assert_allclose(pts[:, 2], 2.0)


def test_look_at_points_the_optical_axis_at_the_target_with_image_down_towards_world_down() -> None:
    T = look_at([1.0, 2.0, 1.5], [0.2, -0.1, 0.0])
    check_transform(T)
    p = transform_points(invert_transform(T), [0.2, -0.1, 0.0])
    np.testing.assert_allclose(p[:2], 0.0, atol=1e-12)
    assert p[2] > 0
    # the camera's y axis (image down) has a negative world z component
    assert T[2, 1] < 0


def test_look_at_parallel_to_up_is_refused() -> None:
    with pytest.raises(ValueError, match="parallel"):
        look_at([0, 0, 1], [0, 0, 0])


def test_opengl_opencv_round_trip() -> None:
    T = look_at([1.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(opencv_from_opengl(opengl_from_opencv(T)), T)
    # OpenGL looks down its -z axis
    np.testing.assert_allclose(opengl_from_opencv(T)[:3, 2], -T[:3, 2])
    np.testing.assert_allclose(T_OPENCV_OPENGL @ T_OPENCV_OPENGL, np.eye(4))


@pytest.mark.parametrize(
    "K", [np.eye(2), np.array([[-1.0, 0, 0], [0, 1, 0], [0, 0, 1]]), np.array([[1.0, 0, 0], [0, 1, 0], [0, 1, 1]])]
)
def test_check_intrinsics_rejects_bad_matrices(K: np.ndarray) -> None:
    with pytest.raises(ValueError, match="K"):
        check_intrinsics(K)


def test_pixel_edge_intrinsics_shift_the_principal_point_by_half_a_pixel() -> None:
    K = np.array([[240.0, 0.25, 319.5], [0.0, 250.0, 239.5], [0.0, 0.0, 1.0]])
    Ke = intrinsics_edge_from_centre(K)
    np.testing.assert_array_equal(Ke, [[240.0, 0.25, 320.0], [0.0, 250.0, 240.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(K[:2, 2], [319.5, 239.5])  # the input is not modified
    np.testing.assert_array_equal(intrinsics_centre_from_edge(Ke), K)


def test_pixel_edge_conversions_round_trip_and_agree_with_projection() -> None:
    rng = np.random.default_rng(1)
    K = np.array([[500.0, 0.7, 320.2], [0.0, 480.0, 241.9], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(intrinsics_centre_from_edge(intrinsics_edge_from_centre(K)), K, atol=1e-12)
    pts = rng.uniform([-0.5, -0.4, 0.3], [0.5, 0.4, 3.0], (50, 3))
    uv = project(pts, K)
    # projecting with the pixel-edge K gives the pixel-edge coordinates of the same points
    np.testing.assert_allclose(project(pts, intrinsics_edge_from_centre(K)), pixels_edge_from_centre(uv), atol=1e-12)
    np.testing.assert_allclose(pixels_centre_from_edge(pixels_edge_from_centre(uv)), uv, atol=1e-12)
    np.testing.assert_array_equal(pixels_edge_from_centre([[0.0, 0.0]]), [[0.5, 0.5]])


def test_rescale_pixels() -> None:
    # doubling a 4-pixel row: old centres 0 and 3 lie between new pixels 0/1 and 6/7
    np.testing.assert_array_equal(rescale_pixels([[0.0, 3.0]], 2.0), [[0.5, 6.5]])
    np.testing.assert_array_equal(rescale_pixels([[0.5, 6.5]], 0.5), [[0.0, 3.0]])
    np.testing.assert_array_equal(rescale_pixels([[1.0, 1.0]], [3.0, 2.0]), [[4.0, 2.5]])
    # a point projects into the 3x supersampled image where the resized K puts it
    pts = np.random.default_rng(2).uniform([-0.5, -0.4, 0.3], [0.5, 0.4, 3.0], (20, 3))
    small, big = intrinsics_from_fov(64, 48, 50.0), intrinsics_from_fov(192, 144, 50.0)
    np.testing.assert_allclose(rescale_pixels(project(pts, small), 3.0), project(pts, big), atol=1e-10)


def test_intrinsics_of_window() -> None:
    K = np.array([[500.0, 0.0, 319.5], [0.0, 500.0, 239.5], [0.0, 0.0, 1.0]])
    # the window from pixel edge (100, 50) at twice the resolution: cx' = 2 (319.5 - 100 + 0.5) - 0.5
    np.testing.assert_array_equal(
        intrinsics_of_window(K, (100, 50), 2.0), [[1000.0, 0.0, 439.5], [0.0, 1000.0, 379.5], [0.0, 0.0, 1.0]]
    )
    # a point lands in the window where the image's pixel, shifted and rescaled, lies
    pts = np.random.default_rng(3).uniform([-0.5, -0.4, 0.3], [0.5, 0.4, 3.0], (20, 3))
    uv = project(pts, K)
    np.testing.assert_allclose(
        project(pts, intrinsics_of_window(K, (37, 11), 3.0)), rescale_pixels(uv - [37, 11], 3.0), atol=1e-10
    )
    # origin 0 is the whole image supersampled, as a camera of 3x the size has it
    big = intrinsics_from_fov(192, 144, 50.0)
    np.testing.assert_allclose(intrinsics_of_window(intrinsics_from_fov(64, 48, 50.0), (0, 0), 3.0), big, atol=1e-12)
