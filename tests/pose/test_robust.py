"""The robust method: exact synthetic scenes, and real renders where it must beat the baseline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dataset import read_split
from geometry.camera import look_at, project
from geometry.transforms import (
    invert_transform,
    rotation_about_axis,
    rotation_about_z,
    transform_from,
    transform_points,
    wrap_angle,
    yaw_of,
)
from pose.clamp_model import clamp_model
from pose.config import FitConfig, RobustConfig, SupportConfig
from pose.estimate import estimate, estimate_detailed
from pose.robust import evenly, height_profile_sign, trimmed_centre
from sim import workcell as wc
from sim.depth_noise import apply_depth_noise
from tests.pose.synthetic import clamp_at, render_depth, workcell_meshes


def _scene(
    T_base_object: np.ndarray, K: np.ndarray, eye: tuple[float, float, float], T_world: np.ndarray | None = None
) -> tuple:
    """Ray-cast depth of the workcell with one clamp, T_base_camera and the clamp's box.

    ``T_world`` moves the whole workcell (table, rails and clamp) away from where the model says it is.
    """
    T_world = np.eye(4) if T_world is None else T_world
    T_true = T_world @ T_base_object
    T_bc = look_at(eye, T_true[:3, 3])
    verts = transform_points(T_true, clamp_model().vertices)
    uv = project(transform_points(invert_transform(T_bc), verts), K)
    x1, y1 = np.floor(uv.min(axis=0))
    x2, y2 = np.ceil(uv.max(axis=0)) + 1
    # rays around the clamp: enough table for RANSAC to find it
    cu, cv = int((x1 + x2) / 2), int((y1 + y2) / 2)
    window = (max(0, cv - 70), min(480, cv + 70), max(0, cu - 90), min(640, cu + 90))
    meshes = [m.apply_transform(T_world) for m in [*workcell_meshes(), clamp_at(T_base_object)]]
    depth = render_depth(meshes, K, T_bc, 640, 480, window)
    return depth, T_bc, np.array([x1, y1, x2, y2])


def _resting(name_index: int) -> tuple[np.ndarray, float, str]:
    r = clamp_model().resting[name_index]
    return r.R, r.z, r.name


@pytest.mark.parametrize(
    ("rest", "xy", "yaw", "category", "eye"),
    [
        (0, (wc.RAIL_X[1] + 0.0125, 0.1125), 2.0, 1, (0.25, 0.50, 0.55)),  # upright, peg in a hole
        (1, (0.58, -0.21), 0.7, 2, (0.30, 0.20, 0.60)),  # upside down, tilted on lever and knob
        (2, (0.27, 0.30), -2.5, 2, (0.70, 0.55, 0.50)),  # on its side
    ],
)
def test_robust_recovers_a_synthetic_clamp(
    camera: tuple[np.ndarray, np.ndarray], rest: int, xy: tuple[float, float], yaw: float, category: int, eye: tuple
) -> None:
    K, _ = camera
    R_s, z_s, name = _resting(rest)
    support = wc.TABLE_TOP_Z + (wc.RAIL_HEIGHT if category == 1 else 0.0)
    T_true = transform_from(rotation_about_z(yaw) @ R_s, [xy[0], xy[1], support + z_s])
    depth, T_bc, box = _scene(T_true, K, eye)
    (pose,) = estimate([(box, 0.8, category)], depth, K, T_bc)
    assert pose.info["resting_pose"] == name
    assert np.linalg.norm(pose.position - T_true[:3, 3]) < 3e-4
    assert abs(float(wrap_angle(pose.yaw - yaw_of(T_true)))) < np.radians(0.5)
    assert pose.has_yaw and pose.n_points > 50 and pose.residual < 5e-4
    assert np.all(pose.position_std < 1e-3) and pose.yaw_std < np.radians(2.0)
    # without ICP: the near-surface correction alone lands on the clamp (within a few mm when upright)
    (rough,) = estimate([(box, 0.8, category)], depth, K, T_bc, method="robust_noicp")
    assert np.linalg.norm(rough.position - T_true[:3, 3]) < (6e-3 if category == 1 else 15e-3)
    assert np.linalg.norm(rough.position - T_true[:3, 3]) > np.linalg.norm(pose.position - T_true[:3, 3])
    # the table found by RANSAC instead of the workcell model
    cfg = RobustConfig(support=SupportConfig(table="ransac"))
    (fitted,) = estimate([(box, 0.8, category)], depth, K, T_bc, config=cfg)
    assert np.linalg.norm(fitted.position - T_true[:3, 3]) < 3e-4


def test_coarse_sampling_lands_where_the_full_sampling_does(camera: tuple[np.ndarray, np.ndarray]) -> None:
    # the starts scored and coarsely refined on 1000 samples and 150 points, or on all 3000 and every point
    K, _ = camera
    R_s, z_s, name = _resting(1)
    T_true = transform_from(rotation_about_z(0.7) @ R_s, [0.58, -0.21, wc.TABLE_TOP_Z + z_s])
    depth, T_bc, box = _scene(T_true, K, (0.30, 0.20, 0.60))
    full = RobustConfig(fit=FitConfig(coarse_model_points=3000, coarse_max_points=1500))
    (coarse,) = estimate([(box, 0.8, 2)], depth, K, T_bc)
    (whole,) = estimate([(box, 0.8, 2)], depth, K, T_bc, config=full)
    assert coarse.n_points > 150  # the coarse stage saw a subset
    assert coarse.info["resting_pose"] == whole.info["resting_pose"] == name
    assert np.linalg.norm(coarse.position - whole.position) < 1e-4
    assert abs(float(wrap_angle(coarse.yaw - whole.yaw))) < np.radians(0.1)


def test_evenly_keeps_an_even_subset_in_order() -> None:
    pts = np.arange(20.0).reshape(10, 2)
    np.testing.assert_array_equal(evenly(pts, 4), pts[[0, 3, 6, 9]])
    assert evenly(pts, 10) is pts and evenly(pts, 50) is pts


def test_height_profile_points_to_the_lever() -> None:
    # an upright clamp's visible tops: knob (13 mm) at -x, lever (18 mm) at +x
    pts = np.array([[-0.011, 0.0, 0.013], [0.0, 0.0, 0.008], [0.01, 0.0, 0.018], [0.012, 0.003, 0.018]])
    assert height_profile_sign(pts, 0.0) == 1.0
    assert height_profile_sign(pts, np.pi) == -1.0


def test_trimmed_centre_ignores_outliers() -> None:
    pts = np.zeros((10, 3))
    pts[:, 0] = np.arange(10) * 0.001
    pts[9] = [5.0, 5.0, 5.0]
    # median (4.5, 0, 0) mm; the 80 % nearest are x = 1..8 mm: the outlier and x = 0 are dropped
    np.testing.assert_allclose(trimmed_centre(pts, keep=0.8), [0.0045, 0.0, 0.0], atol=1e-12)


def _errors(data: Path, method: str, noise: bool) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(5)
    pos, yaw = [], []
    for frame in read_split(data, "test"):
        cam = frame.require_camera()
        depth = cam.depth()
        if noise:
            depth = apply_depth_noise(depth, "kinect", rng)
        dets = [(g.bbox_xyxy, 1.0, g.category_id) for g in frame.annotations]
        poses, skipped = estimate_detailed(dets, depth, cam.K, cam.T_base_camera, method)
        assert len(skipped) <= 1
        for p in poses:
            g = frame.annotations[p.detection_index].require_pose()
            pos.append(np.linalg.norm(p.position - g[:3, 3]))
            if p.has_yaw and abs(g[2, 0]) < 0.866:
                yaw.append(abs(float(wrap_angle(p.yaw - yaw_of(g)))))
    return np.asarray(pos), np.degrees(np.asarray(yaw))


@pytest.mark.slow
@pytest.mark.parametrize("noise", [False, True])
def test_robust_beats_the_baseline_on_rendered_scenes(rendered: Path, noise: bool) -> None:
    center, _ = _errors(rendered, "center", noise)
    robust, yaw = _errors(rendered, "robust", noise)
    assert len(robust) >= 40
    # 49 clamps, one hidden behind a distractor and one leaning on another: the 95th percentile is the benchmark's
    assert np.median(robust) < 2e-3 and np.percentile(robust, 80) < 3e-3
    assert np.median(yaw) < 3.0
    assert np.median(robust) < 0.25 * np.median(center)


def test_robust_without_icp_keeps_config(camera: tuple[np.ndarray, np.ndarray]) -> None:
    # the robust_noicp method switches ICP off whatever the given config says
    K, T = camera
    cfg = RobustConfig(fit=FitConfig(icp=True, yaw_offsets=4))
    depth = np.zeros((480, 640))
    poses, skipped = estimate_detailed(
        [(np.array([100.0, 100.0, 120.0, 120.0]), 1.0, 2)], depth, K, T, "robust_noicp", cfg
    )
    assert poses == [] and skipped[0].reason == "no valid depth reading inside the box"


def test_unknown_category_tries_every_resting_pose(camera: tuple[np.ndarray, np.ndarray]) -> None:
    K, _ = camera
    R_s, z_s, name = _resting(2)
    T_true = transform_from(rotation_about_z(-2.5) @ R_s, [0.27, 0.30, z_s])
    depth, T_bc, box = _scene(T_true, K, (0.70, 0.55, 0.50))
    (wrong,) = estimate([(box, 0.8, 1)], depth, K, T_bc)  # told "on rail": only the upright pose is tried
    assert wrong.info["resting_pose"] == "upright_in_hole"
    for category, cfg in ((5, RobustConfig()), (1, RobustConfig(fit=FitConfig(trust_category=False)))):
        (pose,) = estimate([(box, 0.8, category)], depth, K, T_bc, config=cfg)
        assert pose.info["resting_pose"] == name
        assert np.linalg.norm(pose.position - T_true[:3, 3]) < 3e-4


def test_named_resting_poses_are_the_only_ones_tried(camera: tuple[np.ndarray, np.ndarray]) -> None:
    # a clamp fitted before in a known resting pose: only that one is tried, whatever the category says
    K, _ = camera
    R_s, z_s, name = _resting(2)
    T_true = transform_from(rotation_about_z(-2.5) @ R_s, [0.27, 0.30, z_s])
    depth, T_bc, box = _scene(T_true, K, (0.70, 0.55, 0.50))
    (pose,) = estimate([(box, 0.8, 1)], depth, K, T_bc, config=RobustConfig(fit=FitConfig(resting_poses=(name,))))
    assert pose.info["resting_pose"] == name
    assert np.linalg.norm(pose.position - T_true[:3, 3]) < 3e-4
    (other,) = estimate(
        [(box, 0.8, 2)], depth, K, T_bc, config=RobustConfig(fit=FitConfig(resting_poses=("upright_in_hole",)))
    )
    assert other.info["resting_pose"] == "upright_in_hole"
    nowhere = RobustConfig(fit=FitConfig(resting_poses=("floating",)))
    poses, skipped = estimate_detailed([(box, 0.8, 2)], depth, K, T_bc, config=nowhere)
    assert poses == [] and skipped[0].reason == "no resting pose of the clamp is named floating"


def test_ransac_finds_a_table_that_is_not_where_the_model_says(camera: tuple[np.ndarray, np.ndarray]) -> None:
    K, _ = camera
    R_s, z_s, name = _resting(3)
    T_model = transform_from(rotation_about_z(1.1) @ R_s, [0.43, -0.25, z_s])
    # the real table stands 6 mm higher and leans by 1 degree (about an axis through the clamp)
    c = np.array([0.43, -0.25, 0.0])
    lean = transform_from(rotation_about_axis([1.0, 0.3, 0.0], np.radians(1.0)), np.zeros(3))
    T_world = transform_from(np.eye(3), c + [0.0, 0.0, 0.006]) @ lean @ transform_from(np.eye(3), -c)
    depth, T_bc, box = _scene(T_model, K, (0.25, 0.1, 0.6), T_world)
    T_true = T_world @ T_model
    (known,) = estimate([(box, 0.8, 2)], depth, K, T_bc)
    cfg = RobustConfig(support=SupportConfig(table="ransac"))
    (fitted,) = estimate([(box, 0.8, 2)], depth, K, T_bc, config=cfg)
    assert fitted.info["resting_pose"] == name
    assert np.linalg.norm(fitted.position - T_true[:3, 3]) < 5e-4
    assert np.linalg.norm(known.position - T_true[:3, 3]) > 4e-3  # the workcell model puts it 6 mm too low
    assert abs(fitted.info["support_z"] - 0.006) < 5e-4
