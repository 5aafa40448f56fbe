"""Box pixels, back-projection of a box and clustering."""

from __future__ import annotations

import numpy as np

from geometry.camera import depth_to_points
from geometry.transforms import transform_points
from pose.config import ClusterConfig
from pose.points import box_points, box_problem, cluster_labels, largest_cluster, pixel_box


def test_pixel_box_uses_pixel_centres_and_clips() -> None:
    # COCO box x=10, w=5 covers columns 10..14
    b = pixel_box(np.array([10.0, 20.0, 15.0, 23.0]), 640, 480)
    assert (b.r0, b.r1, b.c0, b.c1) == (20, 23, 10, 15) and b.size == 15
    b = pixel_box(np.array([10.0, 20.0, 15.0, 23.0]), 640, 480, pad=2.0)
    assert (b.r0, b.r1, b.c0, b.c1) == (18, 25, 8, 17)
    b = pixel_box(np.array([-20.0, 470.0, 5.0, 500.0]), 640, 480)
    assert (b.r0, b.r1, b.c0, b.c1) == (470, 480, 0, 5)


def test_box_problem_names_the_fault() -> None:
    assert box_problem(np.array([1.0, 2.0, 3.0, 4.0]), 640, 480) is None
    assert box_problem(np.array([-5.0, 2.0, 3.0, 4.0]), 640, 480) is None  # partly outside is usable
    assert "empty" in str(box_problem(np.array([3.0, 2.0, 3.0, 4.0]), 640, 480))
    assert "outside the 640x480 image" in str(box_problem(np.array([640.0, 2.0, 650.0, 4.0]), 640, 480))
    assert "finite" in str(box_problem(np.array([np.inf, 2.0, 3.0, 4.0]), 640, 480))


def test_box_points_equal_the_full_image_back_projection(camera: tuple[np.ndarray, np.ndarray]) -> None:
    K, T = camera
    depth = np.random.default_rng(2).uniform(0.5, 1.5, (480, 640))
    depth[30, 40] = 0.0
    box = pixel_box(np.array([35.0, 25.0, 60.0, 41.0]), 640, 480)
    pts, pix = box_points(depth, K, T, box)
    mask = np.zeros(depth.shape, bool)
    mask[25:41, 35:60] = True
    ref, ref_pix = depth_to_points(depth, K, mask)
    np.testing.assert_array_equal(pix, ref_pix)
    np.testing.assert_allclose(pts, transform_points(T, ref), atol=1e-12)
    assert len(pts) == 25 * 16 - 1


def test_clusters_split_at_depth_jumps_and_survive_noise() -> None:
    rng = np.random.default_rng(3)
    rows, cols = np.mgrid[0:20, 0:30]
    pix = np.stack([rows.ravel(), cols.ravel()], axis=1)
    z = 1.0 + rng.normal(0.0, 0.002, len(pix))  # a noisy surface at 1 m ...
    z[pix[:, 1] >= 20] -= 0.05  # ... with an object 5 cm in front of it on the right
    labels = cluster_labels(pix, z, ClusterConfig())
    assert len(np.unique(labels)) == 2
    big = largest_cluster(labels)
    assert big.sum() == 400 and np.all(pix[big, 1] < 20)
    # a missing column is bridged (neighbours up to 2 pixels apart), two are not
    left = pix[:, 1] < 20
    one = left & (pix[:, 1] != 9)
    assert len(np.unique(cluster_labels(pix[one], z[one], ClusterConfig()))) == 1
    two = left & (pix[:, 1] != 9) & (pix[:, 1] != 10)
    assert len(np.unique(cluster_labels(pix[two], z[two], ClusterConfig()))) == 2
    assert cluster_labels(np.zeros((0, 2), dtype=np.intp), np.zeros(0), ClusterConfig()).shape == (0,)
