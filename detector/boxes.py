"""Box geometry: anchor points, distance (ltrb) encoding, DFL decoding, letterbox mapping.

Boxes are ``xyxy`` = (x1, y1, x2, y2) in pixels of the network input unless a
name says otherwise; COCO boxes are ``xywh`` = (x, y, w, h).  An anchor point is
the centre of a feature-map cell, ``((j + 0.5) * s, (i + 0.5) * s)`` for cell
(row i, column j) at stride ``s``.  A box is encoded at an anchor as its four
distances to the anchor, left, top, right, bottom (``ltrb``), in stride units.
"""

from __future__ import annotations

import torch
from torch import Tensor


def make_anchors(shapes: list[tuple[int, int]], strides: tuple[int, ...]) -> tuple[Tensor, Tensor]:
    """Anchor points of all levels, finest first.

    Parameters
    ----------
    shapes : list of (H_l, W_l)
        Feature-map sizes, one per level.
    strides : tuple of int
        Stride of each level in input pixels.

    Returns
    -------
    points : Tensor, shape (N, 2)
        Anchor centres (x, y) in input pixels, levels concatenated row-major; N = sum H_l * W_l.
    stride : Tensor, shape (N, 1)
        Stride of each anchor's level.
    """
    pts, strs = [], []
    for (h, w), s in zip(shapes, strides):
        ys = (torch.arange(h, dtype=torch.float32) + 0.5) * s
        xs = (torch.arange(w, dtype=torch.float32) + 0.5) * s
        yy, xx = torch.meshgrid(ys, xs, indexing="ij")
        pts.append(torch.stack([xx.reshape(-1), yy.reshape(-1)], dim=-1))
        strs.append(torch.full((h * w, 1), float(s)))
    return torch.cat(pts), torch.cat(strs)


def encode_ltrb(boxes: Tensor, points: Tensor, stride: Tensor) -> Tensor:
    """Distances (..., 4) from anchor ``points`` (..., 2) to box sides, in stride units.

    ``l = (x - x1) / s``, ``t = (y - y1) / s``, ``r = (x2 - x) / s``, ``b = (y2 - y) / s``;
    negative where the anchor lies outside the box.
    """
    lt = (points - boxes[..., :2]) / stride
    rb = (boxes[..., 2:] - points) / stride
    return torch.cat([lt, rb], dim=-1)


def decode_ltrb(dist: Tensor, points: Tensor, stride: Tensor) -> Tensor:
    """Boxes xyxy (..., 4) from ``ltrb`` distances in stride units; inverse of :func:`encode_ltrb`."""
    lt, rb = dist[..., :2], dist[..., 2:]
    return torch.cat([points - lt * stride, points + rb * stride], dim=-1)


def dfl_expectation(logits: Tensor, reg_max: int) -> Tensor:
    """Expected distance (..., 4) from per-side bin logits (..., 4 * reg_max).

    Each side is a discrete distribution over 0 .. reg_max - 1 stride units
    (distribution focal loss, Li et al. 2020): ``d = sum_k softmax(z)_k * k``.
    """
    prob = logits.reshape(*logits.shape[:-1], 4, reg_max).softmax(dim=-1)
    bins = torch.arange(reg_max, dtype=prob.dtype, device=prob.device)
    return (prob * bins).sum(dim=-1)


def letterbox_params(src_wh: tuple[int, int], dst_wh: tuple[int, int]) -> tuple[float, float, float]:
    """Scale and padding that fit an image of ``src_wh`` into ``dst_wh`` keeping its aspect.

    Returns ``(r, pad_x, pad_y)`` with ``x_dst = r * x_src + pad_x`` (same for y);
    ``r = min(W_dst / W_src, H_dst / H_src)``, the image centred in the canvas.
    """
    r = min(dst_wh[0] / src_wh[0], dst_wh[1] / src_wh[1])
    new_w, new_h = round(src_wh[0] * r), round(src_wh[1] * r)
    return r, (dst_wh[0] - new_w) / 2.0, (dst_wh[1] - new_h) / 2.0


def boxes_to_source(boxes: Tensor, r: float, pad_x: float, pad_y: float, src_wh: tuple[int, int]) -> Tensor:
    """Map xyxy boxes (..., 4) from letterboxed input pixels back to the source image, clipped to it.

    ``x_src = (x_dst - pad_x) / r``.
    """
    pad = torch.tensor([pad_x, pad_y, pad_x, pad_y], dtype=boxes.dtype, device=boxes.device)
    out = (boxes - pad) / r
    out[..., 0::2] = out[..., 0::2].clamp(0, src_wh[0])
    out[..., 1::2] = out[..., 1::2].clamp(0, src_wh[1])
    return out
