"""demo.perception: the simulated calibration the demo and the bench see through."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from demo.perception import CHANGED_LEVEL, Calibration, Known, Perception, calibrate, other_resting_poses, unchanged
from pose.clamp_model import clamp_model
from pose.records import Detection, ObjectPose


@pytest.mark.slow
def test_a_calibration_without_pictures_is_the_same_calibration(tmp_path: Path) -> None:
    quiet = calibrate(tmp_path / "quiet", poses=4, seed=5, pictures=False)
    assert (tmp_path / "quiet" / "handeye.json").is_file()
    assert not (tmp_path / "quiet" / "handeye_viz").exists() and not (tmp_path / "quiet" / "camera_viz").exists()
    # asked for the pictures, the folder is calibrated again and gets them, with the same result
    shown = calibrate(tmp_path / "quiet", poses=4, seed=5)
    assert any((tmp_path / "quiet" / "handeye_viz").iterdir()) and any((tmp_path / "quiet" / "camera_viz").iterdir())
    np.testing.assert_array_equal(shown.K, quiet.K)
    np.testing.assert_array_equal(shown.T_base_camera, quiet.T_base_camera)


def test_other_resting_poses_keep_the_model_order_without_the_excluded() -> None:
    names = tuple(r.name for r in clamp_model().resting)
    assert other_resting_poses(set()) == names
    assert other_resting_poses({names[0], names[2], "no such pose"}) == names[1:2] + names[3:]


def test_unchanged_compares_the_boxes_hull_and_its_margin_only() -> None:
    before = np.random.default_rng(0).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    boxes = np.array([[20.0, 10.0, 30.0, 20.0], [24.0, 12.0, 36.5, 22.0]])  # hull x 20..37, y 10..22, margin 6
    assert unchanged(before, before.copy(), boxes)
    after = before.copy()
    after[40:, :] = 0  # outside the grown hull (rows 4..28)
    after[:, 50:] = 0  # ... (columns 14..43)
    assert unchanged(before, after, boxes)
    after[27, 42] = before[27, 42] ^ 0xFF  # one pixel in a corner of the margin: 1 of 24 x 29, 0.14 %
    assert unchanged(before, after, boxes)
    after[4, 14] = before[4, 14] ^ 0xFF  # ... and one in the opposite corner: 0.29 %, more than 0.2 %
    assert not unchanged(before, after, boxes)
    assert unchanged(before, after, boxes, margin=4)  # both lie outside a narrower margin
    small = before.astype(np.int16)
    small[16, 28] = np.clip(small[16, 28] + np.where(small[16, 28] > 127, -CHANGED_LEVEL, CHANGED_LEVEL), 0, 255)
    assert unchanged(before, small.astype(np.uint8), boxes)  # a change of CHANGED_LEVEL is none
    assert not unchanged(before, before, np.array([[90.0, 70.0, 99.0, 79.0]]), margin=0)  # outside the picture


def known_pose(box: tuple[float, ...], index: int = 0) -> ObjectPose:
    return ObjectPose(np.eye(4), 2, 0.9, 100, np.full(3, 1e-3), 0.01, True, "robust", np.array(box), index)


def test_a_known_estimate_is_reused_where_its_box_shows_the_same_pixels() -> None:
    rgb = np.random.default_rng(1).integers(0, 256, (60, 80, 3), dtype=np.uint8)
    a, b = known_pose((10.0, 10.0, 20.0, 20.0)), known_pose((50.0, 30.0, 62.0, 40.0), 1)
    known = Known(rgb, (a, b))
    found = known.still_there(rgb, Detection(np.array([10.5, 10.0, 20.5, 20.0]), 0.7, 2))
    assert len(found) == 1 and found[0].T_base_object is a.T_base_object
    assert found[0].score == 0.7 and found[0].info == {"reused": True}
    assert known.still_there(rgb, Detection(np.array([14.0, 14.0, 24.0, 24.0]), 0.7, 2)) == []  # IoU 0.22
    moved = rgb.copy()
    moved[32:38, 52:60] = 255 - moved[32:38, 52:60]
    assert known.still_there(moved, Detection(b.bbox_xyxy, 0.8, 2)) == []  # something changed in b's box
    assert len(known.still_there(moved, Detection(a.bbox_xyxy, 0.8, 2))) == 1
    assert known.without(a).poses == (b,) and known.without(known_pose((10.0, 10.0, 20.0, 20.0))).poses == (a, b)


@pytest.mark.slow
def test_a_look_refits_only_the_clamps_whose_pixels_changed(tmp_path: Path) -> None:
    import sapien

    from demo.pipeline import DemoConfig, episode_world
    from sim import workcell as wc

    world = episode_world(DemoConfig(seed=4, min_clamps=3, max_clamps=3))
    perception = Perception(Calibration(world.model.K(), wc.workstation_camera_pose(), tmp_path))
    world.settle(1.0)  # the clamps come to rest as before the cleanup's first look
    first = world.capture()
    poses, _ = perception.estimate_detailed(first)
    assert len(poses) == 3 and not any(p.info.get("reused") for p in poses)
    again, _ = perception.estimate_detailed(world.capture(), known=Known(first.rgb, tuple(poses)))
    assert all(p.info["reused"] for p in again)  # the depth noise is new, the pixels are the same
    assert [p.T_base_object.tolist() for p in again] == [p.T_base_object.tolist() for p in poses]
    centres = np.array([p.bbox_xyxy.reshape(2, 2).mean(axis=0) for p in poses])
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.diag(np.full(3, np.inf))
    alone = poses[int(np.argmax(gaps.min(axis=1)))]  # the clamp farthest from the others in the picture
    name = min(world.clamp_names(), key=lambda n: np.linalg.norm(world.pose_of(n)[:3, 3] - alone.position))
    T = world.pose_of(name)
    T[:2, 3] += 0.012
    world.bodies[name].entity.set_pose(sapien.Pose(T))
    world.settle(0.3)
    after, _ = perception.estimate_detailed(world.capture(), known=Known(first.rgb, tuple(poses)))
    moved = [p for p in after if not p.info.get("reused")]
    assert len(after) == 3 and len(moved) == 1
    assert np.linalg.norm(moved[0].position - world.pose_of(name)[:3, 3]) < 0.005  # fitted where it is now
