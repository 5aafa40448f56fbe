"""Reading a datagen dataset (issue 2's output contract) for estimation and evaluation.

``DIR/annotations/<split>.json`` is COCO with, per image, ``K``, ``T_world_camera``,
``depth_file`` and ``depth_scale``, and per annotation ``bbox`` [x, y, w, h] (pixel
edges), ``segmentation`` (RLE) and ``T_world_object``; the world frame is the
robot base frame.  ``DIR/dataset.json`` says which depth-noise model made the depth.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.images import read_depth_png, read_rgb
from common.types import FloatArray
from pose.errors import PoseError


@dataclass(frozen=True)
class GroundTruth:
    """One labelled clamp: COCO box as xyxy (4,) pixels, category, ``T_base_object`` (4, 4), RLE mask."""

    annotation_id: int
    bbox_xyxy: FloatArray
    category_id: int
    T_base_object: FloatArray
    segmentation: dict[str, Any]
    visib_fract: float

    def mask(self) -> NDArray[np.bool_]:
        """Visible mask (H, W) bool."""
        from pycocotools import mask as mask_utils

        rle = dict(self.segmentation)
        if isinstance(rle.get("counts"), str):
            rle["counts"] = rle["counts"].encode("ascii")
        return np.asarray(mask_utils.decode(rle), dtype=bool)


@dataclass(frozen=True)
class Frame:
    """One image of the split with its camera and labels (depth and colour read on demand)."""

    image_id: int
    root: Path
    file_name: str
    depth_file: str
    depth_scale: float
    width: int
    height: int
    K: FloatArray
    T_base_camera: FloatArray
    labels: tuple[GroundTruth, ...] = field(default=())
    view: str = "sampled"  # workstation (the fixed, calibrated camera) or sampled

    def rgb(self) -> NDArray[np.uint8]:
        """Colour image (H, W, 3) uint8."""
        return read_rgb(self.root / self.file_name)

    def depth(self) -> NDArray[np.float32]:
        """Metric depth (H, W) m, 0 = no reading."""
        return read_depth_png(self.root / self.depth_file, self.depth_scale)


@dataclass(frozen=True)
class Split:
    """A split of a dataset: its frames, category names and depth-noise model."""

    root: Path
    name: str
    frames: tuple[Frame, ...]
    categories: dict[int, str]
    depth_noise: str
    seed: int | None

    def __iter__(self) -> Iterator[Frame]:
        return iter(self.frames)

    def __len__(self) -> int:
        return len(self.frames)


def _matrix(value: Any, shape: tuple[int, int], what: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise PoseError(f"{what}: expected a {shape[0]}x{shape[1]} matrix, got shape {arr.shape}")
    return arr


def load_split(root: str | Path, split: str) -> Split:
    """Read ``root/annotations/<split>.json`` (and ``root/dataset.json`` if present); PoseError if unusable."""
    root = Path(root)
    ann_path = root / "annotations" / f"{split}.json"
    if not ann_path.is_file():
        raise PoseError(f"no split {split!r} in {root} (expected {ann_path}, written by `python -m datagen`)")
    try:
        coco = json.loads(ann_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PoseError(f"cannot read {ann_path}: {exc}") from None
    meta: dict[str, Any] = {}
    if (root / "dataset.json").is_file():
        try:
            meta = json.loads((root / "dataset.json").read_text())
        except json.JSONDecodeError:
            meta = {}
    by_image: dict[int, list[GroundTruth]] = {}
    try:
        for a in coco["annotations"]:
            x, y, w, h = (float(v) for v in a["bbox"])
            by_image.setdefault(int(a["image_id"]), []).append(
                GroundTruth(
                    int(a["id"]),
                    np.array([x, y, x + w, y + h]),
                    int(a["category_id"]),
                    _matrix(a["T_world_object"], (4, 4), f"annotation {a['id']} T_world_object"),
                    a.get("segmentation", {}),
                    float(a.get("visib_fract", 1.0)),
                )
            )
        frames = tuple(
            Frame(
                int(im["id"]),
                root,
                im["file_name"],
                im["depth_file"],
                float(im.get("depth_scale", 0.001)),
                int(im["width"]),
                int(im["height"]),
                _matrix(im["K"], (3, 3), f"image {im['id']} K"),
                _matrix(im["T_world_camera"], (4, 4), f"image {im['id']} T_world_camera"),
                tuple(by_image.get(int(im["id"]), [])),
                str(im.get("view", "sampled")),
            )
            for im in coco["images"]
        )
        categories = {int(c["id"]): str(c["name"]) for c in coco["categories"]}
    except (KeyError, TypeError, ValueError) as exc:
        raise PoseError(f"{ann_path} does not follow the datagen COCO contract: {exc!r}") from None
    if not frames:
        raise PoseError(f"split {split!r} of {root} has no images")
    config = meta.get("config", {})
    return Split(root, split, frames, categories, str(config.get("depth_noise", "unknown")), config.get("seed"))
