"""A contact sheet of a dataset split: images with their boxes, masks and class names."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from common.images import write_png_atomic
from dataset import Annotation, DatasetError, read_split

COLORS = {1: (255, 140, 0), 2: (0, 200, 255)}
"""Drawing colour (RGB) per category id; others get white."""


def draw_annotations(rgb: np.ndarray, anns: Sequence[Annotation], names: dict[int, str]) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3) with each annotation's mask tinted, box drawn and class written."""
    out = rgb.astype(np.float32)
    for a in anns:
        tint = np.array(COLORS.get(a.category_id, (255, 255, 255)), np.float32)
        m = a.mask()
        out[m] = 0.5 * out[m] + 0.5 * tint
    img = np.clip(out, 0, 255).astype(np.uint8)
    for a in anns:
        x, y, w, h = (int(round(v)) for v in a.bbox)
        rgb_color = [float(c) for c in COLORS.get(a.category_id, (255, 255, 255))]
        cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), rgb_color, 1)
        label = names.get(a.category_id, str(a.category_id)).replace("clamp_", "")
        cv2.putText(img, label, (x, max(8, y - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.35, rgb_color, 1, cv2.LINE_AA)
    return img


def contact_sheet(
    data_dir: Path, split: str = "train", n: int = 16, columns: int = 4, scale: float = 0.5
) -> np.ndarray:
    """RGB uint8 sheet of the first ``n`` images of ``split`` with their labels drawn."""
    records = read_split(data_dir, split)
    tiles = []
    for im in records.images[:n]:
        tile = draw_annotations(im.rgb(), im.annotations, records.names)
        tile = cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        cv2.putText(tile, f"#{im.image_id} {im.view}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        tiles.append(tile)
    if not tiles:
        raise DatasetError(f"split {split!r} of {data_dir} has no images")
    h, w = tiles[0].shape[:2]
    rows = (len(tiles) + columns - 1) // columns
    sheet = np.zeros((rows * h, columns * w, 3), np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = t
    return sheet


def write_contact_sheet(data_dir: Path, out: Path, split: str = "train", n: int = 16) -> Path:
    """Write the contact sheet PNG and return its path."""
    write_png_atomic(out, contact_sheet(data_dir, split, n))
    return out
