"""The records of a data set split: plain frozen dataclasses, read by :mod:`dataset.reader` only."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.errors import InputError
from common.images import read_depth_png, read_rgb
from common.types import BoolArray, FloatArray


class DatasetError(InputError):
    """A data set that does not follow the contract, or lacks what a consumer needs."""


@dataclass(frozen=True)
class Category:
    """A class of the data set: its COCO id and name."""

    id: int
    name: str


@dataclass(frozen=True)
class Annotation:
    """One labelled object.

    bbox : (4,) float, ``[x, y, w, h]`` pixels, pixel-edge convention (COCO).
    T_base_object : (4, 4) maps object-frame coordinates (m) into the base frame, or None.
    segmentation : compressed RLE of the visible mask (``counts`` a str), or None.
    """

    id: int
    image_id: int
    category_id: int
    bbox: FloatArray = field(repr=False)
    area: float
    iscrowd: bool = False
    segmentation: dict[str, Any] | None = field(default=None, repr=False)
    T_base_object: FloatArray | None = field(default=None, repr=False)
    visib_fract: float = 1.0
    object_name: str = ""

    @property
    def bbox_xyxy(self) -> FloatArray:
        """(4,) ``[x1, y1, x2, y2]`` pixels, pixel-edge convention."""
        x, y, w, h = self.bbox
        return np.array([x, y, x + w, y + h])

    def mask(self) -> BoolArray:
        """Visible mask (H, W) bool; DatasetError when the file has no segmentation for it."""
        from pycocotools import mask as mask_utils

        if self.segmentation is None:
            raise DatasetError(f"annotation {self.id} has no segmentation (expected an RLE mask)")
        rle = dict(self.segmentation)
        if isinstance(rle.get("counts"), str):
            rle["counts"] = rle["counts"].encode("ascii")
        return np.asarray(mask_utils.decode(rle), dtype=bool)

    def require_pose(self) -> FloatArray:
        """``T_base_object`` (4, 4); DatasetError when the file has none (not a datagen data set)."""
        if self.T_base_object is None:
            raise DatasetError(f"annotation {self.id} has no T_world_object (expected datagen's 6-D truth)")
        return self.T_base_object


@dataclass(frozen=True)
class Camera:
    """The calibrated camera and the depth of one image.

    K : (3, 3) OpenCV intrinsics, pixel-centre convention.
    T_base_camera : (4, 4) maps camera-frame coordinates (m) into the base frame.
    depth_path : the depth PNG; ``depth_scale`` metres per unit, 0 = no reading.
    """

    K: FloatArray = field(repr=False)
    T_base_camera: FloatArray = field(repr=False)
    depth_path: Path
    depth_scale: float = 0.001

    def depth(self) -> NDArray[np.float32]:
        """Metric depth (H, W) float32, m, 0 = no reading."""
        return read_depth_png(self.depth_path, self.depth_scale)


@dataclass(frozen=True)
class ImageRecord:
    """One image of a split, its objects and, for datagen's data, its camera."""

    image_id: int
    path: Path
    width: int
    height: int
    annotations: tuple[Annotation, ...] = ()
    camera: Camera | None = field(default=None, repr=False)
    view: str = "sampled"  # workstation (the fixed, calibrated camera) or sampled
    scene_id: int | None = None

    def rgb(self) -> NDArray[np.uint8]:
        """Colour image (H, W, 3) uint8; common.images.UnreadableImage when the file cannot be decoded."""
        return read_rgb(self.path)

    def require_camera(self) -> Camera:
        """The image's camera; DatasetError when the file gives none (K, T_world_camera, depth_file)."""
        if self.camera is None:
            raise DatasetError(
                f"image {self.image_id} ({self.path.name}) has no K, T_world_camera and depth_file "
                "(expected a data set written by python -m datagen)"
            )
        return self.camera


@dataclass(frozen=True)
class Split:
    """A split: its categories (sorted by id), its images whose files exist, and what was left out.

    ``meta`` is ``DIR/dataset.json`` ({} when absent); ``missing`` the image files
    the annotation file lists but that do not exist.
    """

    root: Path
    name: str
    ann_path: Path
    categories: tuple[Category, ...]
    images: tuple[ImageRecord, ...]
    missing: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict, repr=False)

    def __iter__(self) -> Iterator[ImageRecord]:
        return iter(self.images)

    def __len__(self) -> int:
        return len(self.images)

    @property
    def category_ids(self) -> list[int]:
        return [c.id for c in self.categories]

    @property
    def names(self) -> dict[int, str]:
        """Category name by id."""
        return {c.id: c.name for c in self.categories}

    @property
    def depth_noise(self) -> str:
        """The depth-noise model that made the depth (datagen's config), or "unknown"."""
        return str(self.meta.get("config", {}).get("depth_noise", "unknown"))

    @property
    def seed(self) -> int | None:
        seed = self.meta.get("config", {}).get("seed")
        return None if seed is None else int(seed)
