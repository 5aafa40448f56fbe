"""The episode's records: a look's frame for the picture and the recording."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from demo.records import LookFrame
from geometry.transforms import transform_from
from pose.records import ObjectPose


def _pose(x: float) -> ObjectPose:
    T = transform_from(np.eye(3), [x, 0.1, 0.02])
    return ObjectPose(T, 1, 0.9, 40, np.zeros(3), 0.1, True, "fit", np.array([0.0, 0.0, 10.0, 10.0]), 0)


def test_a_look_frame_lists_its_kept_estimates_and_gains_plans_by_replacement() -> None:
    kept, refused = [_pose(0.4), _pose(0.5)], [_pose(0.6)]
    frame = LookFrame(
        rgb=np.zeros((4, 6, 3), np.uint8),
        depth=np.zeros((4, 6), np.float32),
        K=np.eye(3),
        T_base_camera=np.eye(4),
        poses=kept,
        refused=refused,
        truth={"clamp_0": np.eye(4)},
    )
    assert [T[0, 3] for T in frame.estimated] == [0.4, 0.5] and frame.plans == {}
    with pytest.raises(dataclasses.FrozenInstanceError):
        frame.plans = {}  # type: ignore[misc]
    path = np.array([[0.4, 0.1, 0.2], [0.4, 0.1, 0.05]])
    planned = dataclasses.replace(frame, plans={"pick": path})
    assert frame.plans == {} and planned.plans["pick"] is path and planned.poses is kept
