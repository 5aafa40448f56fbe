"""Zoomed windows: the grid, boxes cut by inner edges, the merge, and the detector run through them."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchvision.ops import box_iou

from detector.inference import Detector
from detector.tiles import merge, uncut, windows


def box(*xyxy: float) -> np.ndarray:
    return np.array(xyxy, dtype=np.float32)


def test_windows_cover_the_image_half_a_window_apart() -> None:
    w = windows(640, 480, 2.0)
    assert w.shape == (9, 4)
    np.testing.assert_array_equal(np.unique(w[:, 0]), [0, 160, 320])
    np.testing.assert_array_equal(np.unique(w[:, 1]), [0, 120, 240])
    assert np.all(w[:, 2] - w[:, 0] == 320) and np.all(w[:, 3] - w[:, 1] == 240)
    np.testing.assert_array_equal(windows(640, 480, 1.0), [[0, 0, 640, 480]])
    assert len(windows(640, 480, 3.0)) == 30  # 213 x 160 px windows at most 107 x 80 px apart: 6 x 5
    with pytest.raises(ValueError, match="at least 1"):
        windows(640, 480, 0.5)


def test_boxes_cut_by_an_inner_edge_are_dropped_the_others_moved_into_the_image() -> None:
    inner = np.array([160, 120, 480, 360])
    dets = [(box(1, 50, 30, 80), 0.9, 2), (box(100, 50, 130, 80), 0.8, 1), (box(290, 200, 319, 239), 0.7, 2)]
    (kept,) = uncut(dets, inner, 640, 480)
    np.testing.assert_array_equal(kept[0], [260, 170, 290, 200])
    assert kept[1:] == (0.8, 1)
    corner = np.array([0, 0, 320, 240])  # its left and top edges are the image's: they cut nothing
    assert len(uncut([(box(0, 0, 20, 30), 0.9, 2)], corner, 640, 480)) == 1
    assert uncut([(box(300, 10, 319, 30), 0.9, 2)], corner, 640, 480) == []


def test_merge_keeps_the_best_box_of_each_object() -> None:
    a = [(box(10, 10, 40, 30), 0.6, 2), (box(100, 100, 130, 120), 0.9, 1)]
    b = [(box(11, 10, 41, 31), 0.8, 1)]
    out = merge([a, b], 0.6)
    assert [d[1] for d in out] == [0.9, 0.8] and out[1][2] == 1
    assert merge([[], []], 0.6) == []


def test_detect_zoomed_keeps_what_the_whole_image_finds(rendered_image: np.ndarray) -> None:
    det = Detector.load(device="cpu")
    whole = [d for d in det.detect(rendered_image) if d[1] >= 0.5]
    zoomed = det.detect_zoomed(rendered_image)
    assert len(whole) > 0 and len(zoomed) >= len(whole)
    iou = box_iou(torch_boxes([d[0] for d in whole]), torch_boxes([d[0] for d in zoomed]))
    assert bool((iou.max(dim=1).values > 0.5).all())  # every strong box of the whole image is still there
    assert all(0 <= d[0][0] < d[0][2] <= 640 and 0 <= d[0][1] < d[0][3] <= 480 for d in zoomed)


def torch_boxes(boxes: list[np.ndarray]) -> torch.Tensor:
    return torch.from_numpy(np.stack(boxes))
