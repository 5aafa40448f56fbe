"""Matching, error statistics and the table."""

from __future__ import annotations

import numpy as np
import pytest

from dataset import Annotation
from geometry.transforms import rotation_about_axis, rotation_about_z, transform_from
from pose.evaluate import Tally, box_iou, format_table, match_boxes, stats, summarize
from pose.records import ObjectPose, Skipped


def test_box_iou() -> None:
    a = np.array([[0.0, 0.0, 10.0, 10.0]])
    b = np.array([[0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0], [20.0, 20.0, 30.0, 30.0]])
    np.testing.assert_allclose(box_iou(a, b), [[1.0, 1.0 / 3.0, 0.0]])


def test_match_boxes_is_greedy_by_score_and_one_to_one() -> None:
    truth = np.array([[0.0, 0.0, 10.0, 10.0], [100.0, 100.0, 110.0, 110.0]])
    boxes = np.array([[1.0, 0.0, 11.0, 10.0], [0.0, 0.0, 10.0, 10.0], [50.0, 50.0, 60.0, 60.0]])
    assert match_boxes(boxes, np.array([0.9, 0.5, 0.8]), truth) == [0, -1, -1]
    assert match_boxes(boxes, np.array([0.1, 0.5, 0.8]), truth) == [-1, 0, -1]
    assert match_boxes(np.zeros((0, 4)), np.zeros(0), truth) == []


def test_stats() -> None:
    s = stats([1.0, 2.0, 3.0, 4.0], 1000.0)
    assert s == {"mean": 2500.0, "median": 2500.0, "p95": pytest.approx(3850.0, abs=1e-9)}
    assert stats([]) == {"mean": None, "median": None, "p95": None}


def _truth(T: np.ndarray) -> Annotation:
    return Annotation(1, 1, 2, np.zeros(4), 0.0, T_base_object=T)


def _pose(T: np.ndarray, has_yaw: bool = True) -> ObjectPose:
    return ObjectPose(T, 2, 1.0, 10, np.zeros(3), 0.0, has_yaw, "robust", np.zeros(4), 0)


def test_tally_errors_and_yaw_exclusion() -> None:
    t = Tally()
    G = transform_from(rotation_about_z(0.2), [0.5, 0.0, 0.01])
    t.add(_pose(transform_from(rotation_about_z(0.25), [0.501, -0.002, 0.01])), _truth(G))
    # a clamp standing on its end (x axis vertical): position counts, yaw does not
    V = transform_from(rotation_about_axis([0.0, 1.0, 0.0], -np.pi / 2), [0.3, 0.1, 0.02])
    t.add(_pose(V), _truth(V))
    t.add(_pose(np.eye(4), has_yaw=False), _truth(G))
    t.skip(Skipped(0, "only 3 depth points above the support surface (need 12)"))
    t.skip(Skipped(1, "only 5 depth points above the support surface (need 12)"))
    s = summarize(t)
    assert s["n"] == 3 and s["n_yaw"] == 1 and s["skipped"] == 2
    assert s["skip_reasons"] == {"only # depth points above the support surface (need ##)": 2}
    assert abs(s["yaw_deg"]["median"] - np.degrees(0.05)) < 1e-9
    assert abs(s["axis_mm"]["y"]["median"] - 0.0) < 1e-12 and abs(s["axis_mm"]["y"]["mean"] - 2.0 / 3.0) < 1e-9
    row = {"noise": "kinect", "boxes": "truth", "method": "robust", **s}
    text = format_table([row])
    assert "kinect" in text and "robust" in text and text.count("\n") == 3
