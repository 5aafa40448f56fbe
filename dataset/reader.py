"""Reading a split of a data set into records: the structure is checked once, here.

Bad input.  Structural faults of the annotation file (missing keys, duplicate
ids, an annotation pointing at an unlisted image or category, a malformed box
or matrix) raise ``DatasetError`` naming the file and the fault, before any
work starts.  Image files that do not exist are left out with a warning and
listed in ``Split.missing``; a split none of whose files exist is an error.
Whether a file decodes is only known when it is read (``ImageRecord.rgb``).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from common.types import FloatArray
from dataset.records import Annotation, Camera, Category, DatasetError, ImageRecord, Split

log = logging.getLogger("dataset")

__all__ = ["DatasetError", "read_split"]


def read_split(root: str | Path, split: str) -> Split:
    """Read and check ``root/annotations/<split>.json`` (and ``root/dataset.json`` if present)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"data folder {root} does not exist (expected the output of python -m datagen)")
    path = root / "annotations" / f"{split}.json"
    if not path.is_file():
        have = sorted(p.stem for p in (root / "annotations").glob("*.json"))
        raise DatasetError(f"no split {split!r} in {root}: {path} does not exist (splits found: {have or 'none'})")
    coco = _read_json(path)
    _require(coco, ("images", "annotations", "categories"), "the annotation file", path)
    categories = _categories(coco["categories"], path)
    by_image = _annotations(coco["annotations"], {c.id for c in categories}, path)
    images, missing = _images(coco["images"], by_image, root, path)
    meta = _read_json(root / "dataset.json") if (root / "dataset.json").is_file() else {}
    return Split(root, split, path, categories, images, missing, meta if isinstance(meta, dict) else {})


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: not a readable JSON file ({exc})") from None


def _require(obj: Any, keys: tuple[str, ...], what: str, path: Path) -> None:
    if not isinstance(obj, dict) or any(k not in obj for k in keys):
        got = sorted(obj) if isinstance(obj, dict) else type(obj).__name__
        raise DatasetError(f"{path}: {what} must have keys {list(keys)}, got {got}")


def _matrix(value: Any, shape: tuple[int, int], what: str, path: Path) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise DatasetError(f"{path}: {what} must be a finite {shape[0]}x{shape[1]} matrix, got {value!r:.60}")
    return arr


def _categories(cats: Any, path: Path) -> tuple[Category, ...]:
    """Categories sorted by id."""
    if not isinstance(cats, list) or not cats:
        raise DatasetError(f"{path}: expected a non-empty 'categories' list")
    for c in cats:
        _require(c, ("id", "name"), "each category", path)
    out = tuple(sorted((Category(int(c["id"]), str(c["name"])) for c in cats), key=lambda c: c.id))
    if len({c.id for c in out}) != len(out):
        raise DatasetError(f"{path}: duplicate category ids {[c.id for c in out]}")
    return out


def _annotations(anns: Any, category_ids: set[int], path: Path) -> dict[int, list[Annotation]]:
    """The annotations grouped by image id, in file order."""
    if not isinstance(anns, list):
        raise DatasetError(f"{path}: 'annotations' must be a list")
    by_image: dict[int, list[Annotation]] = {}
    seen: set[int] = set()
    for a in anns:
        ann = _annotation(a, category_ids, path)
        if ann.id in seen:
            raise DatasetError(f"{path}: annotation id {ann.id} is listed twice")
        seen.add(ann.id)
        by_image.setdefault(ann.image_id, []).append(ann)
    return by_image


def _annotation(a: Any, category_ids: set[int], path: Path) -> Annotation:
    _require(a, ("id", "image_id", "category_id", "bbox"), "each annotation", path)
    if int(a["category_id"]) not in category_ids:
        raise DatasetError(
            f"{path}: annotation {a['id']} has category_id {a['category_id']}, expected one of {sorted(category_ids)}"
        )
    bbox = a["bbox"]
    if not (isinstance(bbox, list) and len(bbox) == 4 and all(isinstance(v, int | float) for v in bbox)):
        raise DatasetError(f"{path}: annotation {a['id']}: bbox must be [x, y, w, h], got {bbox!r}")
    T = a.get("T_world_object")
    return Annotation(
        id=int(a["id"]),
        image_id=int(a["image_id"]),
        category_id=int(a["category_id"]),
        bbox=np.asarray(bbox, dtype=np.float64),
        area=float(a.get("area", bbox[2] * bbox[3])),
        iscrowd=bool(a.get("iscrowd", 0)),
        segmentation=a.get("segmentation"),
        T_base_object=None if T is None else _matrix(T, (4, 4), f"annotation {a['id']} T_world_object", path),
        visib_fract=float(a.get("visib_fract", 1.0)),
        object_name=str(a.get("object_name", "")),
    )


def _images(
    ims: Any, by_image: dict[int, list[Annotation]], root: Path, path: Path
) -> tuple[tuple[ImageRecord, ...], tuple[str, ...]]:
    """The records of the images whose files exist (sorted by id), and the files that do not."""
    if not isinstance(ims, list):
        raise DatasetError(f"{path}: 'images' must be a list")
    records: dict[int, ImageRecord] = {}
    missing: list[str] = []
    listed: set[int] = set()
    for im in ims:
        rec = _image(im, by_image, root, path)
        if rec.image_id in listed:
            raise DatasetError(f"{path}: image id {rec.image_id} is listed twice")
        listed.add(rec.image_id)
        if rec.path.is_file():
            records[rec.image_id] = rec
        else:
            missing.append(str(rec.path))
    orphans = sorted(set(by_image) - listed)
    if orphans:
        first = by_image[orphans[0]][0]
        raise DatasetError(
            f"{path}: annotation {first.id} refers to image {first.image_id}, which the file does not list"
            " (annotations and images do not match)"
        )
    if missing:
        log.warning(
            "%s: %d of %d image files are missing, left out (first: %s)", path, len(missing), len(ims), missing[0]
        )
    if ims and not records:
        raise DatasetError(f"{path}: none of the {len(ims)} image files exist (first expected: {missing[0]})")
    return tuple(records[i] for i in sorted(records)), tuple(missing)


def _image(im: Any, by_image: dict[int, list[Annotation]], root: Path, path: Path) -> ImageRecord:
    _require(im, ("id", "file_name", "width", "height"), "each image", path)
    image_id, width, height = int(im["id"]), int(im["width"]), int(im["height"])
    if width <= 0 or height <= 0:
        raise DatasetError(f"{path}: image {image_id} has size {width}x{height}")
    file = Path(im["file_name"])
    camera = None
    if "K" in im or "T_world_camera" in im or "depth_file" in im:
        _require(im, ("K", "T_world_camera", "depth_file"), f"image {image_id} (a camera)", path)
        camera = Camera(
            _matrix(im["K"], (3, 3), f"image {image_id} K", path),
            _matrix(im["T_world_camera"], (4, 4), f"image {image_id} T_world_camera", path),
            root / im["depth_file"],
            float(im.get("depth_scale", 0.001)),
        )
    return ImageRecord(
        image_id=image_id,
        path=file if file.is_absolute() else root / file,
        width=width,
        height=height,
        annotations=tuple(by_image.get(image_id, ())),
        camera=camera,
        view=str(im.get("view", "sampled")),
        scene_id=None if im.get("scene_id") is None else int(im["scene_id"]),
    )
