"""The data set as the detector sees it: training boxes per image, and batches.

The split comes from :func:`dataset.read_split` (the one reader of the
contract; the detector never parses it).  Depth and poses are not used.  Class
index ``k`` (0 .. C-1) is the k-th category in increasing id order.

Bad input.  Files that cannot be decoded or whose size differs from the
annotation's are skipped when read, with a warning, and counted by the caller
(training goes on).  Crowd annotations and boxes smaller than 1 px are ignored
for training (COCO evaluation handles them itself).  Images without objects are
kept: they teach the background.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from common.images import UnreadableImage, read_rgb
from dataset import Annotation, Category, ImageRecord, Split
from detector import augment
from detector.config import AugmentConfig, DetectorError

log = logging.getLogger("detector")


def box_targets(image: ImageRecord, categories: Sequence[Category]) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """The image's training boxes (n, 4) xyxy source pixels, clipped to the image, and class indices (n,).

    Class index ``k`` is the k-th of ``categories`` (sorted by id); crowd boxes and
    boxes under 1 px after clipping are left out.
    """
    index = {c.id: k for k, c in enumerate(categories)}
    boxes, labels = [], []
    for a in image.annotations:
        box = _clipped(a, image)
        if box is not None:
            boxes.append(box)
            labels.append(index[a.category_id])
    return np.asarray(boxes, dtype=np.float32).reshape(-1, 4), np.asarray(labels, dtype=np.int64)


def _clipped(a: Annotation, image: ImageRecord) -> list[float] | None:
    x, y, w, h = (float(v) for v in a.bbox)
    x1, y1 = max(x, 0.0), max(y, 0.0)
    x2, y2 = min(x + w, float(image.width)), min(y + h, float(image.height))
    if a.iscrowd or x2 - x1 < 1.0 or y2 - y1 < 1.0:
        return None
    return [x1, y1, x2, y2]


def check_same_categories(a: tuple[Category, ...], b: tuple[Category, ...], what_a: str, what_b: str) -> None:
    """Raise ``DetectorError`` unless both category lists have the same ids and names."""
    if tuple(a) != tuple(b):
        fmt = ", ".join
        raise DetectorError(
            f"category mismatch: {what_a} has [{fmt(f'{c.id}:{c.name}' for c in a)}], "
            f"{what_b} has [{fmt(f'{c.id}:{c.name}' for c in b)}]"
        )


def check_image(image: Any) -> NDArray[np.uint8]:
    """Accept (H, W), (H, W, 1), (H, W, 3) or (H, W, 4) images, uint8, uint16 or float in [0, 1]; return RGB uint8."""
    if not isinstance(image, np.ndarray):
        raise DetectorError(f"expected an image as a numpy array, got {type(image).__name__}")
    if image.ndim == 2:
        image = image[..., None]
    if image.ndim != 3 or image.shape[2] not in (1, 3, 4) or min(image.shape[:2]) < 1:
        raise DetectorError(f"expected an image of shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got {image.shape}")
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif np.issubdtype(image.dtype, np.floating):
        if not np.all(np.isfinite(image)) or image.min() < 0.0 or image.max() > 1.0:
            raise DetectorError("expected float image values in [0, 1]")
        image = np.round(image * 255.0).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise DetectorError(f"expected a uint8, uint16 or float image, got dtype {image.dtype}")
    if image.shape[2] == 1:
        image = np.repeat(image, 3, axis=2)
    return np.ascontiguousarray(image[..., :3])


def load_record_image(rec: ImageRecord) -> tuple[NDArray[np.uint8] | None, str]:
    """The record's image, or None and why it is unusable ("unreadable" or "size ...")."""
    try:
        img = read_rgb(rec.path)
    except UnreadableImage:
        return None, "unreadable or corrupt"
    if img.shape[:2] != (rec.height, rec.width):
        return None, f"size {img.shape[1]}x{img.shape[0]} differs from the annotation's {rec.width}x{rec.height}"
    return img, ""


class TrainDataset(torch.utils.data.Dataset):
    """Augmented training samples.

    A sample's randomness comes from ``(seed, epoch, index)`` only, so a run
    gives the same batches whatever the number of loader workers, and a
    resumed run the same batches as an uninterrupted one.  Call
    :meth:`set_epoch` before iterating over an epoch.

    Each item is a dict: ``image`` uint8 (H, W, 3) RGB at the input size,
    ``boxes`` float32 (n, 4) xyxy input pixels, ``labels`` int64 (n,),
    ``file`` (str); or ``image`` None and ``error`` (str) if unreadable.
    """

    def __init__(self, split: Split, imgsz: tuple[int, int], config: AugmentConfig, seed: int) -> None:
        single_threaded_opencv()
        self.records = split.images
        self.targets = [box_targets(im, split.categories) for im in split.images]
        self.imgsz = imgsz
        self.config = config
        self.seed = seed
        self.epoch = 0
        self.mosaic = config.mosaic > 0

    def set_epoch(self, epoch: int, mosaic: bool) -> None:
        self.epoch = epoch
        self.mosaic = mosaic and self.config.mosaic > 0

    def __len__(self) -> int:
        return len(self.records)

    def _fitted(self, index: int) -> tuple[NDArray[np.uint8] | None, NDArray[np.float32], NDArray[np.int64], str]:
        img, why = load_record_image(self.records[index])
        boxes, labels = self.targets[index]
        if img is None:
            return None, boxes, labels, why
        img, r = augment.resize_keep_aspect(img, self.imgsz)
        return img, boxes * np.float32(r), labels, ""

    def __getitem__(self, index: int) -> dict[str, Any]:
        cfg, (w, h) = self.config, self.imgsz
        rng = np.random.default_rng((self.seed, self.epoch, index))
        img, boxes, labels, why = self._fitted(index)
        file = str(self.records[index].path)
        if img is None:
            return {"image": None, "error": why, "file": file}
        if self.mosaic and rng.random() < cfg.mosaic:
            imgs, bxs, lbs = [img], [boxes], [labels]
            for other in rng.integers(0, len(self.records), 3):
                o_img, o_boxes, o_labels, _ = self._fitted(int(other))
                if o_img is None:  # an unreadable partner leaves its quadrant grey
                    o_img, o_boxes, o_labels = np.full((h, w, 3), augment.PAD_VALUE, np.uint8), boxes[:0], labels[:0]
                imgs.append(o_img)
                bxs.append(o_boxes)
                lbs.append(o_labels)
            order = rng.permutation(4)  # the primary image lands in a random quadrant
            centre = (rng.uniform(0.5 * w, 1.5 * w), rng.uniform(0.5 * h, 1.5 * h))
            canvas, boxes, src = augment.mosaic_canvas(
                [imgs[k] for k in order], [bxs[k] for k in order], centre, (w, h)
            )
            labels = np.concatenate([lbs[k] for k in order])
        else:
            canvas, r, px, py = augment.letterbox(img, (w, h))
            boxes = boxes + np.array([px, py, px, py], dtype=np.float32)
            centre = (w / 2, h / 2)
        zoom = rng.uniform(1 - cfg.scale, 1 + cfg.scale)
        shift = (rng.uniform(-cfg.translate, cfg.translate) * w, rng.uniform(-cfg.translate, cfg.translate) * h)
        out, boxes = augment.zoom_shift(canvas, boxes, centre, (w, h), zoom, shift)
        boxes, keep = augment.clip_and_filter(boxes, (w, h), cfg.min_box_px, cfg.min_box_kept)
        labels = labels[keep]
        if rng.random() < cfg.fliplr:
            out, boxes = augment.flip_lr(out, boxes)
        if rng.random() < cfg.flipud:
            out, boxes = augment.flip_ud(out, boxes)
        if cfg.hsv_h or cfg.hsv_s or cfg.hsv_v:
            out = augment.hsv_jitter(out, (cfg.hsv_h, cfg.hsv_s, cfg.hsv_v), rng)
        return {"image": out, "boxes": boxes, "labels": labels, "file": file}


class EvalDataset(torch.utils.data.Dataset):
    """Letterboxed images with what is needed to map detections back.

    Items: ``image`` uint8 (H, W, 3) at the input size (or None and ``error``),
    ``image_id``, ``file``, ``scale`` r, ``pad`` (pad_x, pad_y), ``size`` (width, height) of the source.
    """

    def __init__(self, records: Sequence[ImageRecord], imgsz: tuple[int, int]) -> None:
        single_threaded_opencv()
        self.records = records
        self.imgsz = imgsz

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, index: int) -> dict[str, Any]:
        rec = self.records[index]
        img, why = load_record_image(rec)
        if img is None:
            return {"image": None, "error": why, "file": str(rec.path), "image_id": rec.image_id}
        out, r, px, py = augment.letterbox(img, self.imgsz)
        return {
            "image": out,
            "image_id": rec.image_id,
            "file": str(rec.path),
            "scale": r,
            "pad": (px, py),
            "size": (rec.width, rec.height),
        }


def collate(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack usable items into a batch; unreadable ones go to ``skipped`` as (file, why).

    Returns ``images`` uint8 (B, 3, H, W) (channels-last memory), ``targets``
    (``boxes`` (B, M, 4), ``labels`` (B, M), ``mask`` (B, M), padded to the
    largest M) when items have boxes, ``meta`` (the other keys per item) and ``skipped``.
    """
    good = [it for it in items if it["image"] is not None]
    batch: dict[str, Any] = {"skipped": [(it["file"], it["error"]) for it in items if it["image"] is None]}
    if not good:
        batch["images"] = None
        return batch
    # (B, H, W, 3) -> (B, 3, H, W) view: channels-last strides, what oneDNN convolutions prefer
    batch["images"] = torch.from_numpy(np.stack([it["image"] for it in good])).permute(0, 3, 1, 2)
    if "boxes" in good[0]:
        m = max(len(it["boxes"]) for it in good)
        boxes = torch.zeros(len(good), m, 4)
        labels = torch.zeros(len(good), m, dtype=torch.int64)
        mask = torch.zeros(len(good), m, dtype=torch.bool)
        for i, it in enumerate(good):
            n = len(it["boxes"])
            boxes[i, :n] = torch.from_numpy(it["boxes"])
            labels[i, :n] = torch.from_numpy(it["labels"])
            mask[i, :n] = True
        batch["targets"] = {"boxes": boxes, "labels": labels, "mask": mask}
    batch["meta"] = [{k: v for k, v in it.items() if k not in ("image", "boxes", "labels")} for it in good]
    return batch


def targets_to(targets: dict[str, Tensor], device: torch.device) -> dict[str, Tensor]:
    return {k: v.to(device, non_blocking=True) for k, v in targets.items()}


def single_threaded_opencv() -> None:
    """Run OpenCV on the calling thread only, in this process and the loader workers forked from it.

    Called by the datasets, in the parent, before any worker exists: a child
    forked while OpenCV's thread pool is alive deadlocks when it touches the
    pool (it waits for threads that only exist in the parent).  The cores
    belong to torch anyway; the images are small.
    """
    cv2.setNumThreads(1)
