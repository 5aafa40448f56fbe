"""A small drawn data set in datagen's COCO contract, for tests, benchmarks and smoke runs.

Not a substitute for datagen's renders: numpy / OpenCV drawings of a
wood-grain table crossed by grey metal rails with holes, dark rounded
rectangles of 15-30 px as clamps (``clamp_on_rail`` when centred on a rail,
``clamp_off_rail`` on wood), unlabelled coloured distractors, a light
gradient and sensor noise.  As in the real task, the class depends on the
context around the clamp.  Written as::

    OUT/images/<split>/<image_id:06d>.png
    OUT/annotations/<split>.json     images[] (id, file_name, width, height, scene_id),
                                     annotations[] (bbox tight on the drawn mask, area = mask pixels),
                                     categories[] with the ids asked for
    OUT/dataset.json                 the arguments

Depth files are not written (the detector never reads them).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from common.files import write_text_atomic

CATEGORY_NAMES = ("clamp_on_rail", "clamp_off_rail")


def wood_background(rng: np.random.Generator, w: int, h: int) -> NDArray[np.float32]:
    """(h, w, 3) float RGB in [0, 255]: grain along x, ``g = sin(f y + a sin(k x) + noise)``."""
    base = np.array([150, 105, 65], np.float32) * rng.uniform(0.75, 1.2, 3).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    noise = cv2.resize(rng.normal(0, 1, (h // 16 + 1, w // 16 + 1)).astype(np.float32), (w, h))
    phase = rng.uniform(0, 2 * np.pi)
    grain = np.sin(yy * rng.uniform(0.15, 0.35) + 2.5 * np.sin(xx * rng.uniform(0.005, 0.02) + phase) + 1.5 * noise)
    shade = 1.0 + 0.12 * grain + 0.05 * rng.normal(0, 1, (h, w)).astype(np.float32)
    return base[None, None, :] * shade[..., None]


def draw_rails(img: NDArray[np.float32], rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """Paint 1-2 horizontal or vertical rails with a row of holes; returns (axis, centre, half width) each."""
    h, w = img.shape[:2]
    rails: list[tuple[str, float, float]] = []
    axis = "h" if rng.random() < 0.5 else "v"
    length = h if axis == "h" else w
    for _ in range(int(rng.integers(1, 3))):
        half = float(rng.uniform(9, 13))
        c = float(rng.uniform(0.2, 0.8) * length)
        if any(abs(c - o) < 4 * half for _, o, _ in rails):
            continue
        grey = rng.uniform(150, 200)
        lo, hi = int(c - half), int(c + half)
        if axis == "h":
            img[lo:hi, :] = grey + rng.normal(0, 4, (hi - lo, w, 1))
            for x in np.arange(rng.uniform(5, 15), w, 24):
                cv2.circle(img, (int(x), int(c)), 3, (40, 40, 45), -1, cv2.LINE_AA)
        else:
            img[:, lo:hi] = grey + rng.normal(0, 4, (h, hi - lo, 1))
            for y in np.arange(rng.uniform(5, 15), h, 24):
                cv2.circle(img, (int(c), int(y)), 3, (40, 40, 45), -1, cv2.LINE_AA)
        rails.append((axis, c, half))
    return rails


def clamp_polygon(cx: float, cy: float, length: float, width: float, angle: float) -> NDArray[np.int32]:
    """Rounded rectangle outline (corner radius width / 3) centred on (cx, cy), rotated by ``angle`` rad."""
    r = width / 3
    hx, hy = length / 2 - r, width / 2 - r
    pts = []
    for (sx, sy), a0 in zip(((1, 1), (-1, 1), (-1, -1), (1, -1)), (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi)):
        for a in np.linspace(a0, a0 + 0.5 * np.pi, 5):
            pts.append((sx * hx + r * np.cos(a), sy * hy + r * np.sin(a)))
    p = np.asarray(pts)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return np.round(p @ rot.T + [cx, cy]).astype(np.int32)


def draw_scene(
    rng: np.random.Generator, w: int, h: int, n_clamps: tuple[int, int]
) -> tuple[NDArray[np.uint8], list[tuple[int, NDArray[np.bool_]]]]:
    """One image (h, w, 3) uint8 RGB and its objects as (class index, mask (h, w))."""
    img = wood_background(rng, w, h)
    rails = draw_rails(img, rng)
    for _ in range(int(rng.integers(0, 4))):  # distractors, unlabelled
        colour = rng.uniform(30, 230, 3).tolist()
        at = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        if rng.random() < 0.5:
            cv2.circle(img, at, int(rng.uniform(6, 18)), colour, -1, cv2.LINE_AA)
        else:
            s = int(rng.uniform(8, 24))
            cv2.rectangle(img, (at[0] - s, at[1] - s // 2), (at[0] + s, at[1] + s // 2), colour, -1)
    occupied = np.zeros((h, w), bool)
    objects: list[tuple[int, NDArray[np.bool_]]] = []
    for _ in range(int(rng.integers(n_clamps[0], n_clamps[1] + 1))):
        for _attempt in range(20):
            length = rng.uniform(15, 30)
            width = length * rng.uniform(0.45, 0.65)
            on_rail = bool(rails) and rng.random() < 0.5
            if on_rail:
                axis, c, _ = rails[int(rng.integers(len(rails)))]
                along = rng.uniform(length, (w if axis == "h" else h) - length)
                cx, cy = (float(along), c) if axis == "h" else (c, float(along))
                angle = (0.0 if axis == "h" else np.pi / 2) + rng.normal(0, 0.05)
            else:
                cx, cy = float(rng.uniform(length, w - length)), float(rng.uniform(length, h - length))
                if any(abs((cy if a == "h" else cx) - c) < hw + length for a, c, hw in rails):
                    continue
                angle = rng.uniform(0, np.pi)
            mask = np.zeros((h, w), np.uint8)
            poly = clamp_polygon(cx, cy, length, width, angle)
            cv2.fillPoly(mask, [poly], 1)
            m = mask.astype(bool)
            if (m & occupied).any() or m.sum() < 30:
                continue
            occupied |= cv2.dilate(mask, np.ones((5, 5), np.uint8)).astype(bool)
            dark = rng.uniform(15, 45)
            img[m] = dark + rng.normal(0, 3, (int(m.sum()), 1))
            cv2.polylines(img, [poly], True, (dark + 35,) * 3, 1, cv2.LINE_AA)  # a rim highlight
            objects.append((0 if on_rail else 1, m))
            break
    # light gradient and sensor noise
    gx = np.linspace(-1, 1, w, dtype=np.float32)[None, :] * rng.uniform(-0.2, 0.2)
    gy = np.linspace(-1, 1, h, dtype=np.float32)[:, None] * rng.uniform(-0.2, 0.2)
    lit = img * (rng.uniform(0.8, 1.15) + gx + gy)[..., None] + rng.normal(0, 3, img.shape)
    return np.clip(lit, 0, 255).astype(np.uint8), objects


def mask_bbox(mask: NDArray[np.bool_]) -> list[float]:
    """COCO [x, y, w, h] tight on the mask's pixels."""
    ys, xs = np.nonzero(mask)
    return [float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)]


def write_toyset(
    out: str | Path,
    splits: dict[str, int] | None = None,
    size: tuple[int, int] = (320, 256),
    seed: int = 0,
    category_ids: tuple[int, int] = (1, 2),
    clamps: tuple[int, int] = (2, 6),
) -> Path:
    """Write a drawn data set with ``splits`` ({name: images}) of ``size`` (width, height); returns ``out``."""
    out = Path(out)
    splits = splits or {"train": 16, "val": 8}
    w, h = size
    image_id, ann_id = 1, 1
    categories = [{"id": int(i), "name": n} for i, n in zip(category_ids, CATEGORY_NAMES)]
    for k, (split, count) in enumerate(splits.items()):
        rng = np.random.default_rng((seed, k))
        images: list[dict[str, Any]] = []
        annotations: list[dict[str, Any]] = []
        (out / "images" / split).mkdir(parents=True, exist_ok=True)
        for _ in range(count):
            img, objects = draw_scene(rng, w, h, clamps)
            file_name = f"images/{split}/{image_id:06d}.png"
            cv2.imwrite(str(out / file_name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            images.append({"id": image_id, "file_name": file_name, "width": w, "height": h, "scene_id": image_id})
            for cls, mask in objects:
                annotations.append(
                    {
                        "id": ann_id,
                        "image_id": image_id,
                        "category_id": categories[cls]["id"],
                        "bbox": mask_bbox(mask),
                        "area": float(mask.sum()),
                        "iscrowd": 0,
                    }
                )
                ann_id += 1
            image_id += 1
        coco = {"images": images, "annotations": annotations, "categories": categories}
        write_text_atomic(out / "annotations" / f"{split}.json", json.dumps(coco))
    meta = {"generator": "detector.toyset", "seed": seed, "size": list(size), "splits": splits, "clamps": list(clamps)}
    write_text_atomic(out / "dataset.json", json.dumps(meta, indent=2) + "\n")
    return out
