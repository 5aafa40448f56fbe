"""COCO annotations of one rendered view: masks, tight boxes, RLE, visibility.

The visible mask of a clamp is its id in the renderer's segmentation; its
unoccluded (amodal) mask is drawn here by projecting the clamp mesh with the
view's K and pose, so ``visib_fract = visible pixels / unoccluded pixels``
needs no extra render.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pycocotools import mask as mask_utils

from datagen.config import LabelConfig
from sim.masks import amodal_mask
from sim.records import CATEGORIES, ObjectSpec, View

CATEGORY_ID = {c["name"]: c["id"] for c in CATEGORIES}


def encode_rle(mask: np.ndarray) -> dict[str, Any]:
    """Compressed COCO RLE of a boolean (H, W) mask, JSON-ready (counts as str)."""
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def tight_box(mask: np.ndarray) -> list[float]:
    """[x, y, w, h] of the pixels of a non-empty boolean mask (COCO convention: pixel edges)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return [float(cols[0]), float(rows[0]), float(cols[-1] - cols[0] + 1), float(rows[-1] - rows[0] + 1)]


def view_annotations(
    objects: tuple[ObjectSpec, ...], view: View, object_index: np.ndarray, cfg: LabelConfig
) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """Annotations (without ``id`` / ``image_id``) of the labelled objects in one view.

    Returns
    -------
    annotations : list of dict
        ``category_id``, ``bbox``, ``area``, ``iscrowd``, ``segmentation``,
        ``T_world_object``, ``visib_fract``, ``object_name``.
    skipped : dict
        Number of labelled-category objects left unlabelled, by reason.
    """
    anns: list[dict[str, Any]] = []
    skipped: dict[str, int] = {}
    for i, obj in enumerate(objects):
        if obj.category is None:
            continue
        visible = object_index == i
        n_visible = int(visible.sum())
        n_full = int(amodal_mask(obj, view).sum())
        fract = min(1.0, n_visible / n_full) if n_full else 0.0
        reason = None
        if n_full == 0 and n_visible == 0:
            reason = "outside_view"
        elif n_visible < cfg.min_pixels:
            reason = "too_few_pixels"
        elif fract < cfg.min_visib_fract:
            reason = "mostly_occluded"
        if reason:
            skipped[reason] = skipped.get(reason, 0) + 1
            continue
        anns.append(
            {
                "category_id": CATEGORY_ID[obj.category],
                "bbox": tight_box(visible),
                "area": n_visible,
                "iscrowd": 0,
                "segmentation": encode_rle(visible),
                "T_world_object": np.asarray(obj.T_world_object).tolist(),
                "visib_fract": round(fract, 4),
                "object_name": obj.name,
            }
        )
    return anns, skipped
