"""SAPIEN camera conventions: intrinsics, pose and depth agree with geometry.camera exactly."""

from __future__ import annotations

import numpy as np
import pytest

from geometry.camera import T_OPENCV_OPENGL, backproject, look_at, project
from geometry.transforms import transform_points
from sim.render_sapien import read_depth, set_camera_view
from sim.workcell import CameraModel


@pytest.fixture(scope="module")
def rendered() -> tuple:
    from sim.vulkan import configure_vulkan

    configure_vulkan()
    import sapien

    scene = sapien.Scene()
    b = scene.create_actor_builder()
    b.add_box_visual(half_size=[0.3, 0.2, 0.01], material=[0.6, 0.6, 0.6])
    b.build_kinematic().set_pose(sapien.Pose([0.0, 0.0, -0.01]))
    model = CameraModel(width=160, height=120, fovy_deg=50.0)
    K = model.K() + np.array([[3.0, 0.0, 2.3], [0.0, 0.0, -1.7], [0.0, 0.0, 0.0]])  # fx != fy, off-centre
    T = look_at([0.4, 0.3, 0.5], [0.02, -0.03, 0.0])
    cam = scene.add_camera("c", model.width, model.height, 1.0, model.near, model.far)
    set_camera_view(cam, K, T, model.near, model.far)
    scene.update_render()
    cam.take_picture()
    return cam, K, T, scene  # the scene must outlive the camera


def test_rendered_points_project_onto_their_own_pixel_centres(rendered: tuple) -> None:
    cam, K, T, _ = rendered
    pos = cam.get_picture("Position")
    hit = pos[..., 3] < 1
    rows, cols = np.nonzero(hit)
    p_gl = pos[rows, cols, :3].astype(np.float64)
    p_cv = p_gl @ T_OPENCV_OPENGL[:3, :3].T
    uv = project(p_cv, K)
    np.testing.assert_allclose(uv[:, 0], cols, atol=0.02)
    np.testing.assert_allclose(uv[:, 1], rows, atol=0.02)


def test_depth_of_the_plane_matches_its_world_position(rendered: tuple) -> None:
    cam, K, T, _ = rendered
    depth = read_depth(cam)
    rows, cols = np.nonzero(depth > 0)
    pts = transform_points(T, backproject(np.stack([cols, rows], -1).astype(float), depth[rows, cols], K))
    # the box top lies at z = 0 in the world; its sides show at the edges of the 0.6 x 0.4 m top
    top = (np.abs(pts[:, 0]) < 0.295) & (np.abs(pts[:, 1]) < 0.195)
    assert top.sum() > 1000
    assert np.abs(pts[top, 2]).max() < 2e-5
