"""Zoomed windows: the detector run again on overlapping parts of an image, each enlarged to the input size.

A clamp 0.8 m from the workstation camera spans about 15 px of a 640 x 480 image.
In a window of half the image's width and height, letterboxed to the network's
input, it spans twice as many: the sizes the detector sees most clamps at in
training.  Windows overlap by half (at zoom 2), so a box cut by a window's inner
edge is dropped: the neighbouring window sees that object whole.  The boxes of
every window and of the whole image are merged by class-agnostic NMS, the
highest score kept.

Boxes are ``(bbox_xyxy (4,), score, category_id)`` in pixels of the whole image
(pixel-edge convention), as :meth:`detector.Detector.detect` gives them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torchvision.ops import nms

Detection = tuple[NDArray[np.float32], float, int]
CUT_MARGIN_PX = 2.0
"""A box within this distance of a window's inner edge is cut by it (px)."""


def windows(width: int, height: int, zoom: float) -> NDArray[np.int64]:
    """Windows (n, 4) ``x0, y0, x1, y1`` px, each ``1 / zoom`` of the image's size, covering it with
    neighbours at most half a window apart (row by row)."""
    if zoom < 1.0:
        raise ValueError(f"zoom {zoom}: expected at least 1")
    w, h = round(width / zoom), round(height / zoom)
    xs = np.linspace(0, width - w, math.ceil((width - w) / (w / 2)) + 1).round().astype(np.int64)
    ys = np.linspace(0, height - h, math.ceil((height - h) / (h / 2)) + 1).round().astype(np.int64)
    return np.array([(x, y, x + w, y + h) for y in ys for x in xs], dtype=np.int64)


def uncut(dets: list[Detection], window: NDArray[np.int64], width: int, height: int) -> list[Detection]:
    """The detections of a window's crop moved into the whole image's pixels, without those its inner
    edges cut (an edge on the image's border cuts nothing)."""
    x0, y0, x1, y1 = (float(v) for v in window)
    out = []
    for box, score, category in dets:
        b = box + np.array([x0, y0, x0, y0], dtype=np.float32)
        cut = (
            (x0 > 0 and b[0] <= x0 + CUT_MARGIN_PX)
            or (y0 > 0 and b[1] <= y0 + CUT_MARGIN_PX)
            or (x1 < width and b[2] >= x1 - CUT_MARGIN_PX)
            or (y1 < height and b[3] >= y1 - CUT_MARGIN_PX)
        )
        if not cut:
            out.append((b, score, category))
    return out


def merge(passes: list[list[Detection]], iou: float) -> list[Detection]:
    """One box per object from several passes over one image: class-agnostic NMS at ``iou``, best first."""
    every: list[Any] = [d for dets in passes for d in dets]
    if not every:
        return []
    boxes = torch.from_numpy(np.stack([d[0] for d in every]).astype(np.float32))
    scores = torch.tensor([d[1] for d in every], dtype=torch.float32)
    return [every[i] for i in nms(boxes, scores, iou).tolist()]
