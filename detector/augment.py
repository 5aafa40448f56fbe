"""Image and box transforms: letterbox, mosaic, zoom/shift, flip, colour jitter.

Pure functions on numpy arrays: images are (H, W, 3) uint8 RGB, boxes (n, 4)
float32 xyxy pixels of the image they come with, randomness from a
``numpy.random.Generator`` passed in.  Geometric transforms are zoom and
shift only (no rotation or shear), so transformed boxes stay tight.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from detector.boxes import letterbox_params

PAD_VALUE = 114
"""Grey of letterbox borders and empty mosaic space."""

Image = NDArray[np.uint8]
Boxes = NDArray[np.float32]


def resize_keep_aspect(image: Image, dst_wh: tuple[int, int]) -> tuple[Image, float]:
    """Resize by ``r = min(W_dst / W, H_dst / H)`` (area filter when shrinking); returns the image and ``r``."""
    h, w = image.shape[:2]
    r, _, _ = letterbox_params((w, h), dst_wh)
    if r == 1.0:
        return image, r
    size = (round(w * r), round(h * r))
    interp = cv2.INTER_AREA if r < 1.0 else cv2.INTER_LINEAR
    return np.asarray(cv2.resize(image, size, interpolation=interp), dtype=np.uint8), r


def letterbox(image: Image, dst_wh: tuple[int, int]) -> tuple[Image, float, float, float]:
    """Fit ``image`` into a ``dst_wh`` canvas keeping its aspect, centred on grey.

    Returns the canvas and ``(r, pad_x, pad_y)`` with ``x_dst = r * x_src + pad_x``.
    """
    resized, r = resize_keep_aspect(image, dst_wh)
    _, pad_x, pad_y = letterbox_params((image.shape[1], image.shape[0]), dst_wh)
    out = np.full((dst_wh[1], dst_wh[0], 3), PAD_VALUE, dtype=np.uint8)
    x0, y0 = int(pad_x), int(pad_y)
    out[y0 : y0 + resized.shape[0], x0 : x0 + resized.shape[1]] = resized
    return out, r, float(x0), float(y0)


def mosaic_canvas(
    images: list[Image], boxes: list[Boxes], centre: tuple[float, float], dst_wh: tuple[int, int]
) -> tuple[Image, Boxes, NDArray[np.int64]]:
    """Tile four images (already resized to fit ``dst_wh``) around ``centre`` on a 2W x 2H canvas.

    Image 0 has its bottom-right corner at the centre, 1 its bottom-left, 2 its
    top-right, 3 its top-left.  Returns the canvas, all boxes in canvas pixels,
    and the index of the source image of each box.
    """
    w, h = dst_wh
    canvas = np.full((2 * h, 2 * w, 3), PAD_VALUE, dtype=np.uint8)
    xc, yc = int(centre[0]), int(centre[1])
    out_boxes, sources = [], []
    for k, (img, bx) in enumerate(zip(images, boxes)):
        ih, iw = img.shape[:2]
        x0 = xc - iw if k in (0, 2) else xc
        y0 = yc - ih if k in (0, 1) else yc
        # intersection of the image's placement with the canvas
        cx0, cy0, cx1, cy1 = max(x0, 0), max(y0, 0), min(x0 + iw, 2 * w), min(y0 + ih, 2 * h)
        if cx1 > cx0 and cy1 > cy0:
            canvas[cy0:cy1, cx0:cx1] = img[cy0 - y0 : cy1 - y0, cx0 - x0 : cx1 - x0]
        out_boxes.append(bx + np.array([x0, y0, x0, y0], dtype=np.float32))
        sources.append(np.full(len(bx), k, dtype=np.int64))
    return canvas, np.concatenate(out_boxes).astype(np.float32), np.concatenate(sources)


def zoom_shift(
    image: Image,
    boxes: Boxes,
    centre: tuple[float, float],
    dst_wh: tuple[int, int],
    zoom: float,
    shift: tuple[float, float],
) -> tuple[Image, Boxes]:
    """Crop a ``dst_wh`` view: ``p_out = zoom * (p - centre) + (W / 2, H / 2) + shift``; boxes follow, unclipped."""
    tx = dst_wh[0] / 2 + shift[0] - zoom * centre[0]
    ty = dst_wh[1] / 2 + shift[1] - zoom * centre[1]
    m = np.array([[zoom, 0.0, tx], [0.0, zoom, ty]], dtype=np.float64)
    out = cv2.warpAffine(
        image, m, dst_wh, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(PAD_VALUE,) * 3
    )
    moved = boxes * np.float32(zoom) + np.array([tx, ty, tx, ty], dtype=np.float32)
    return np.asarray(out, dtype=np.uint8), moved.astype(np.float32)


def clip_and_filter(
    boxes: Boxes, wh: tuple[int, int], min_px: float, min_kept: float
) -> tuple[Boxes, NDArray[np.bool_]]:
    """Clip boxes to the image; keep those at least ``min_px`` wide and high that kept ``min_kept`` of their area."""
    clipped = boxes.copy()
    clipped[:, 0::2] = clipped[:, 0::2].clip(0, wh[0])
    clipped[:, 1::2] = clipped[:, 1::2].clip(0, wh[1])
    cw, ch = clipped[:, 2] - clipped[:, 0], clipped[:, 3] - clipped[:, 1]
    area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    keep = (cw >= min_px) & (ch >= min_px) & (cw * ch >= min_kept * np.maximum(area, 1e-9))
    return clipped[keep], keep


def flip_lr(image: Image, boxes: Boxes) -> tuple[Image, Boxes]:
    """Mirror left-right: ``x' = W - x`` (x1 and x2 swap)."""
    w = image.shape[1]
    out = boxes.copy()
    out[:, 0], out[:, 2] = w - boxes[:, 2], w - boxes[:, 0]
    return np.ascontiguousarray(image[:, ::-1]), out


def flip_ud(image: Image, boxes: Boxes) -> tuple[Image, Boxes]:
    """Mirror up-down: ``y' = H - y``."""
    h = image.shape[0]
    out = boxes.copy()
    out[:, 1], out[:, 3] = h - boxes[:, 3], h - boxes[:, 1]
    return np.ascontiguousarray(image[::-1]), out


def hsv_jitter(image: Image, gains: tuple[float, float, float], rng: np.random.Generator) -> Image:
    """Random hue rotation by up to ``gains[0]`` of the circle, saturation and value scaled by [1 - g, 1 + g]."""
    factors = rng.uniform(-1.0, 1.0, 3) * np.asarray(gains) + 1.0
    hue, sat, val = cv2.split(cv2.cvtColor(image, cv2.COLOR_RGB2HSV))
    x = np.arange(256, dtype=np.float64)
    # OpenCV's 8-bit hue runs over 0..179: h' = (h + 180 * dh) mod 180
    lut_h = ((x + 180.0 * (factors[0] - 1.0)) % 180).astype(np.uint8)
    lut_s = np.clip(x * factors[1], 0, 255).astype(np.uint8)
    lut_v = np.clip(x * factors[2], 0, 255).astype(np.uint8)
    hsv = cv2.merge((cv2.LUT(hue, lut_h), cv2.LUT(sat, lut_s), cv2.LUT(val, lut_v)))
    return np.asarray(cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), dtype=np.uint8)
