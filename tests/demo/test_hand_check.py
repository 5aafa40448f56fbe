"""The hand's check of a doubtful target: a real World, its wrist camera and the pose fit."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim import workcell as wc
from tests.demo.test_cleanup import estimate


@pytest.mark.slow
def test_the_hand_refuses_a_box_and_confirms_a_clamp(tmp_path: Path) -> None:
    from demo import bench
    from demo.cleanup import Cleanup, LookConfig
    from demo.perception import Calibration, Perception
    from demo.pipeline import episode_world
    from sim import robot

    # seed 2039, episode 66: the workstation camera's fit took distractor_0, a dark box, for a clamp
    world = episode_world(bench.episode_config(bench.BenchConfig(episodes=67, seed=2039), 66))
    perception = Perception(Calibration(world.model.K(), wc.workstation_camera_pose(), tmp_path))
    cleanup = Cleanup(world, perception, {}, "via", LookConfig())
    cleanup.go_home()
    at = np.eye(4)
    at[:3, 3] = [0.4128, -0.3287, 0.0114]  # that estimate's place, 3 mm from the box's centre
    assert not cleanup.checked(replace(estimate(0.86, 0.002, 0.7), T_base_object=at))
    assert cleanup.looks[-1]["camera"] == "check" and cleanup.looks[-1]["confirmed"] is False
    assert cleanup.refused == set()  # no clamp refused: the accounting saw the box for what it is
    clamp = world.pose_of("clamp_loose_0")
    assert cleanup.checked(replace(estimate(0.86, 0.002, 0.7), T_base_object=clamp))
    assert cleanup.looks[-1]["confirmed"] is True and near_any(cleanup.confirmed_places, clamp[:3, 3])
    np.testing.assert_allclose(world.qpos()[:7], robot.HOME_QPOS[:7], atol=0.02)  # home again, out of the view
    empty = np.eye(4)
    empty[:3, 3] = [0.75, 0.1, 0.0114]  # bare table: the view shows nothing there, no evidence against it
    loose = [o.T_world_object[:2, 3] for o in world.spec.objects if o.shape not in ("table", "rail", "bin")]
    assert min(np.linalg.norm(xy - empty[:2, 3]) for xy in loose) > 0.15
    assert cleanup.checked(replace(estimate(0.86, 0.002, 0.7), T_base_object=empty))
    assert cleanup.looks[-1]["estimates"] == [] and cleanup.looks[-1]["confirmed"] is True


def near_any(places: list[np.ndarray], p: np.ndarray) -> bool:
    return any(np.linalg.norm(q - p) < 1e-9 for q in places)
