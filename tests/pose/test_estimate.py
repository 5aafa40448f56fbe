"""Bad input: a stated skip reason or a clear error, never a NaN pose."""

from __future__ import annotations

import numpy as np
import pytest

from geometry.camera import look_at, project
from geometry.transforms import invert_transform, rotation_about_z, transform_from, transform_points
from pose.clamp_model import clamp_model
from pose.errors import PoseError
from pose.estimate import METHODS, check_depth, estimate, estimate_detailed
from pose.records import Detection, as_detection
from sim import workcell as wc
from tests.pose.synthetic import clamp_at, render_depth, workcell_meshes


@pytest.fixture(scope="module")
def scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Depth (480, 640) of one upright clamp on a rail, K, T_base_camera and its box."""
    from geometry.camera import intrinsics_from_fov

    K = intrinsics_from_fov(640, 480, 45.0)
    T_obj = transform_from(rotation_about_z(0.4), [wc.RAIL_X[0] - 0.0125, -0.0875, wc.TABLE_TOP_Z + wc.RAIL_HEIGHT])
    T_bc = look_at((0.1, 0.3, 0.5), T_obj[:3, 3])
    uv = project(transform_points(invert_transform(T_bc), transform_points(T_obj, clamp_model().vertices)), K)
    box = np.array([*np.floor(uv.min(axis=0)), *(np.ceil(uv.max(axis=0)) + 1)])
    b = box.astype(int)
    depth = render_depth(
        [*workcell_meshes(), clamp_at(T_obj)], K, T_bc, 640, 480, (b[1] - 10, b[3] + 10, b[0] - 10, b[2] + 10)
    )
    return depth, K, T_bc, box


def _finite(poses: list) -> bool:
    return all(np.all(np.isfinite(p.T_base_object)) and np.all(np.isfinite(p.position_std)) for p in poses)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_gives_a_pose(scene: tuple, method: str) -> None:
    depth, K, T, box = scene
    poses = estimate([(box, 0.9, 1)], depth, K, T, method=method)
    assert len(poses) == 1 and _finite(poses)
    assert poses[0].score == 0.9 and poses[0].category_id == 1 and poses[0].detection_index == 0


def test_a_box_partly_outside_the_image_is_clipped(scene: tuple) -> None:
    depth, K, T, box = scene
    # the same view shifted left so that the image starts a third of the way into the clamp
    shift = int(box[0] + (box[2] - box[0]) / 3)
    cut = np.zeros_like(depth)
    cut[:, : 640 - shift] = depth[:, shift:]
    K_cut = K.copy()
    K_cut[0, 2] -= shift
    outside = box - np.array([shift, 0.0, shift, 0.0])
    assert outside[0] < 0 < outside[2]
    (whole,) = estimate([(box, 0.9, 1)], depth, K, T)
    for method in METHODS:
        poses, skipped = estimate_detailed([(outside, 0.9, 1)], cut, K_cut, T, method)
        assert len(poses) == 1 and skipped == [] and _finite(poses)
    (part,) = estimate([(outside, 0.9, 1)], cut, K_cut, T)
    assert part.n_points < whole.n_points
    assert np.linalg.norm(part.position - whole.position) < 3e-3


def test_a_box_outside_the_image_is_skipped(scene: tuple) -> None:
    depth, K, T, _ = scene
    dets = [(np.array([700.0, 10.0, 720.0, 30.0]), 0.5, 1), (np.array([-30.0, -30.0, -1.0, -2.0]), 0.5, 2)]
    for method in METHODS:
        poses, skipped = estimate_detailed(dets, depth, K, T, method)
        assert poses == [] and [s.detection_index for s in skipped] == [0, 1]
        assert all("lies entirely outside the 640x480 image" in s.reason for s in skipped)


def test_empty_and_nan_boxes_are_skipped(scene: tuple) -> None:
    depth, K, T, _ = scene
    dets = [(np.array([10.0, 10.0, 10.0, 30.0]), 0.5, 1), (np.array([np.nan, 10.0, 20.0, 30.0]), 0.5, 1)]
    poses, skipped = estimate_detailed(dets, depth, K, T)
    assert poses == []
    assert "is empty" in skipped[0].reason and "not four finite numbers" in skipped[1].reason


@pytest.mark.parametrize("fill", [0.0, np.nan, -1.0, np.inf])
def test_no_valid_depth_in_the_box_is_skipped(scene: tuple, fill: float) -> None:
    depth, K, T, box = scene
    holed = depth.copy()
    b = box.astype(int)
    holed[b[1] - 3 : b[3] + 3, b[0] - 3 : b[2] + 3] = fill
    for method in METHODS:
        poses, skipped = estimate_detailed([(box, 0.9, 1)], holed, K, T, method)
        assert poses == [] and len(skipped) == 1
        assert "no valid depth" in skipped[0].reason


def test_a_few_nan_pixels_are_dropped_not_used(scene: tuple) -> None:
    depth, K, T, box = scene
    rng = np.random.default_rng(1)
    spoiled = depth.copy()
    b = box.astype(int)
    rows = rng.integers(b[1], b[3], 30)
    cols = rng.integers(b[0], b[2], 30)
    spoiled[rows, cols] = np.nan
    clean = estimate([(box, 0.9, 1)], depth, K, T)[0]
    noisy = estimate([(box, 0.9, 1)], spoiled, K, T)[0]
    assert _finite([noisy]) and noisy.n_points < clean.n_points
    assert np.linalg.norm(noisy.position - clean.position) < 5e-4


def test_depth_of_another_size_is_an_error(scene: tuple) -> None:
    depth, K, T, box = scene
    with pytest.raises(PoseError, match=r"depth_m is 640x480 but the colour image is 1280x960"):
        estimate([(box, 0.9, 1)], depth, K, T, image_size=(1280, 960))
    with pytest.raises(PoseError, match=r"expected a 2-D \(H, W\) depth image in metres, got shape \(480, 640, 3\)"):
        estimate([(box, 0.9, 1)], np.dstack([depth] * 3), K, T)


def test_depth_in_millimetres_is_an_error(scene: tuple) -> None:
    depth, K, T, box = scene
    with pytest.raises(PoseError, match="millimetres"):
        estimate([(box, 0.9, 1)], depth * 1000.0, K, T)


@pytest.mark.parametrize(
    ("T_bad", "message"),
    [
        (np.diag([2.0, 1.0, 1.0, 1.0]), "not orthonormal"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), "determinant"),
        (np.full((4, 4), np.nan), "NaN"),
        (np.eye(3), r"expected a 4x4 homogeneous transform, got shape \(3, 3\)"),
    ],
)
def test_a_non_rigid_camera_pose_is_an_error(scene: tuple, T_bad: np.ndarray, message: str) -> None:
    depth, K, _, box = scene
    for method in METHODS:
        with pytest.raises(PoseError, match=message):
            estimate([(box, 0.9, 1)], depth, K, T_bad, method=method)


def test_bad_intrinsics_method_and_detections_are_errors(scene: tuple) -> None:
    depth, K, T, box = scene
    with pytest.raises(PoseError, match="K: expected a 3x3"):
        estimate([(box, 0.9, 1)], depth, np.eye(4), T)
    with pytest.raises(PoseError, match="unknown method 'icp'"):
        estimate([(box, 0.9, 1)], depth, K, T, method="icp")
    with pytest.raises(PoseError, match=r"detection 0: bbox_xyxy must have shape \(4,\), got \(2,\)"):
        estimate([(np.array([1.0, 2.0]), 0.9, 1)], depth, K, T)
    with pytest.raises(PoseError, match="detection 0: expected a Detection"):
        estimate(["box"], depth, K, T)


def test_a_mask_of_another_size_is_skipped_and_a_good_mask_is_used(scene: tuple) -> None:
    depth, K, T, box = scene
    poses, skipped = estimate_detailed([(box, 0.9, 1, np.ones((10, 10), bool))], depth, K, T)
    assert poses == [] and "mask shape (10, 10)" in skipped[0].reason
    mask = np.zeros(depth.shape, bool)
    b = box.astype(int)
    mask[b[1] : b[3], b[0] : (b[0] + b[2]) // 2] = True  # the left half of the box only
    (half,) = estimate([Detection(box, 0.9, 1, mask)], depth, K, T)
    (full,) = estimate([(box, 0.9, 1)], depth, K, T)
    assert half.n_points < full.n_points


def test_check_depth_cleans_invalid_readings() -> None:
    d = np.array([[0.5, np.nan], [-1.0, np.inf]])
    np.testing.assert_array_equal(check_depth(d), [[0.5, 0.0], [0.0, 0.0]])
    assert check_depth(np.array([[500, 0]], dtype=np.uint16) // 1000).dtype == np.float64


def test_as_detection_accepts_detector_tuples() -> None:
    det = as_detection((np.array([1, 2, 3, 4], dtype=np.float32), np.float32(0.5), np.int64(2)))
    assert det.category_id == 2 and det.score == 0.5 and det.mask is None
    np.testing.assert_array_equal(det.bbox_xyxy, [1.0, 2.0, 3.0, 4.0])


def test_ransac_without_a_table_in_view_skips_with_the_reason(scene: tuple) -> None:
    from pose.config import RobustConfig, SupportConfig

    depth, K, T, box = scene
    few = np.zeros_like(depth)
    b = box.astype(int)
    few[b[1] : b[3], b[0] : b[2]] = depth[b[1] : b[3], b[0] : b[2]]  # the clamp and a little table only
    cfg = RobustConfig(support=SupportConfig(table="ransac"))
    poses, skipped = estimate_detailed([(box, 0.9, 1), (box, 0.8, 2)], few, K, T, config=cfg)
    assert poses == [] and [s.detection_index for s in skipped] == [0, 1]
    assert "no near-horizontal table plane found in the depth image" in skipped[0].reason
    with pytest.raises(PoseError, match="support table 'level'"):
        estimate([(box, 0.9, 1)], depth, K, T, config=RobustConfig(support=SupportConfig(table="level")))
