"""A contact sheet of a dataset split: images with their boxes, masks and class names."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_utils

from common.images import read_rgb, write_png_atomic
from datagen.io import read_split

COLORS = {1: (255, 140, 0), 2: (0, 200, 255)}
"""Drawing colour (RGB) per category id; others get white."""


def draw_annotations(rgb: np.ndarray, anns: list[dict], names: dict[int, str]) -> np.ndarray:
    """A copy of ``rgb`` (H, W, 3) with each annotation's mask tinted, box drawn and class written."""
    out = rgb.astype(np.float32)
    for a in anns:
        tint = np.array(COLORS.get(a["category_id"], (255, 255, 255)), np.float32)
        m = mask_utils.decode({"size": a["segmentation"]["size"], "counts": a["segmentation"]["counts"].encode()})
        out[m.astype(bool)] = 0.5 * out[m.astype(bool)] + 0.5 * tint
    img = np.clip(out, 0, 255).astype(np.uint8)
    for a in anns:
        x, y, w, h = (int(round(v)) for v in a["bbox"])
        rgb_color = [float(c) for c in COLORS.get(a["category_id"], (255, 255, 255))]
        cv2.rectangle(img, (x, y), (x + w - 1, y + h - 1), rgb_color, 1)
        label = names.get(a["category_id"], str(a["category_id"])).replace("clamp_", "")
        cv2.putText(img, label, (x, max(8, y - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.35, rgb_color, 1, cv2.LINE_AA)
    return img


def contact_sheet(
    data_dir: Path, split: str = "train", n: int = 16, columns: int = 4, scale: float = 0.5
) -> np.ndarray:
    """RGB uint8 sheet of the first ``n`` images of ``split`` with their labels drawn."""
    coco, by_image = read_split(data_dir, split)
    names = {c["id"]: c["name"] for c in coco["categories"]}
    tiles = []
    for im in coco["images"][:n]:
        tile = draw_annotations(read_rgb(data_dir / im["file_name"]), by_image.get(im["id"], []), names)
        tile = cv2.resize(tile, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        cv2.putText(
            tile, f"#{im['id']} {im.get('view', '')}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1
        )
        tiles.append(tile)
    if not tiles:
        raise ValueError(f"split {split!r} of {data_dir} has no images")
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
