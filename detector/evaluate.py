"""Evaluation: predictions over a split, COCO metrics from pycocotools, per-class AP, confusion matrix.

COCO numbers are pycocotools' own (``COCOeval``, iouType "bbox", maxDets 100):
AP = mean over IoU 0.50:0.95, AP50, AP75, AP_small (area < 32^2 px, area as in
the annotation file: the visible-mask pixel count), AR100.  A value of -1
means "undefined" (no ground truth of that kind), as in pycocotools.

Confusion matrix at IoU 0.5: detections with score >= ``conf`` are matched
one-to-one to ground-truth boxes, class-agnostically, greedily by decreasing
IoU; row = true class, column = predicted class, the last row / column is
"background" (false positives / missed objects).
"""

from __future__ import annotations

import contextlib
import copy
import io
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval
from torchvision.ops import box_convert, box_iou
from tqdm import tqdm

from dataset import ImageRecord, Split
from detector.boxes import boxes_to_source
from detector.config import DetectorError
from detector.data import EvalDataset, box_targets, collate
from detector.inference import Detector

log = logging.getLogger("detector")

STAT_NAMES = (
    "AP",
    "AP50",
    "AP75",
    "AP_small",
    "AP_medium",
    "AP_large",
    "AR1",
    "AR10",
    "AR100",
    "AR_small",
    "AR_medium",
    "AR_large",
)
"""The twelve numbers of ``COCOeval.summarize()``, in its order."""


def predict_records(
    detector: Detector,
    records: Sequence[ImageRecord],
    conf: float,
    batch: int = 8,
    workers: int = 0,
    progress: bool = True,
    desc: str = "predict",
) -> tuple[dict[int, tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]], list[tuple[str, str]]]:
    """Detections per image id, (boxes (K, 4) xyxy source pixels, scores (K,), class indices (K,)).

    COCO-style: multi-label candidates, per-class NMS, at most ``post.max_det``.
    Returns the detections and the (file, why) of images that could not be read.
    """
    loader = torch.utils.data.DataLoader(
        EvalDataset(records, detector.imgsz),
        batch_size=batch,
        num_workers=workers,
        collate_fn=collate,
    )
    out: dict[int, tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]] = {}
    skipped: list[tuple[str, str]] = []
    for b in tqdm(loader, desc=desc, unit="batch", disable=not progress, leave=False):
        for file, why in b["skipped"]:
            log.warning("skipped image %s: %s", file, why)
        skipped.extend(b["skipped"])
        if b["images"] is None:
            continue
        dets = detector.predict_input(b["images"], conf, multi_label=True, agnostic=False)
        for (boxes, scores, labels), meta in zip(dets, b["meta"]):
            (pad_x, pad_y), size = meta["pad"], meta["size"]
            src = boxes_to_source(boxes, meta["scale"], pad_x, pad_y, size)
            out[meta["image_id"]] = (src.numpy(), scores.numpy(), labels.numpy())
    return out, skipped


def coco_results(
    dets: dict[int, tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]], category_ids: list[int]
) -> list[dict[str, Any]]:
    """COCO results list: ``image_id``, ``category_id`` (the dataset's), ``bbox`` [x, y, w, h] px, ``score``."""
    results = []
    for image_id, (boxes, scores, labels) in sorted(dets.items()):
        xywh = box_convert(torch.from_numpy(boxes), "xyxy", "xywh").numpy()
        for box, score, label in zip(xywh, scores, labels):
            results.append(
                {
                    "image_id": int(image_id),
                    "category_id": int(category_ids[int(label)]),
                    "bbox": [round(float(v), 3) for v in box],
                    "score": round(float(score), 5),
                }
            )
    return results


def load_coco(ann_path: Path) -> COCO:
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress
        return COCO(str(ann_path))


def coco_metrics(gt: COCO, results: list[dict[str, Any]], image_ids: list[int]) -> dict[str, Any]:
    """pycocotools bbox evaluation restricted to ``image_ids``: the twelve stats and AP / AP50 per category.

    Returns ``{name: value for STAT_NAMES}`` plus ``per_class``: ``{category name: {"id", "AP", "AP50"}}``.
    """
    cats = gt.loadCats(gt.getCatIds())
    if not results:
        has_gt = len(gt.getAnnIds(imgIds=image_ids, iscrowd=False)) > 0
        value = 0.0 if has_gt else -1.0
        metrics: dict[str, Any] = {name: value for name in STAT_NAMES}
        metrics["per_class"] = {c["name"]: {"id": c["id"], "AP": value, "AP50": value} for c in cats}
        return metrics
    with contextlib.redirect_stdout(io.StringIO()):
        dt = gt.loadRes(copy.deepcopy(results))  # loadRes adds keys to the dicts it is given
        ev = COCOeval(gt, dt, iouType="bbox")
        ev.params.imgIds = sorted(image_ids)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    metrics = {name: float(v) for name, v in zip(STAT_NAMES, ev.stats)}
    precision = ev.eval["precision"]  # (T iou thresholds, R recall points, K categories, A areas, M maxDets)
    per_class = {}
    for k, cat_id in enumerate(ev.params.catIds):
        p = precision[:, :, k, 0, -1]
        p50 = precision[0, :, k, 0, -1]
        name = gt.loadCats([cat_id])[0]["name"]
        per_class[name] = {
            "id": int(cat_id),
            "AP": float(p[p > -1].mean()) if (p > -1).any() else -1.0,
            "AP50": float(p50[p50 > -1].mean()) if (p50 > -1).any() else -1.0,
        }
    metrics["per_class"] = per_class
    return metrics


def confusion_matrix(
    gts: list[tuple[NDArray[np.float32], NDArray[np.int64]]],
    dets: list[tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.int64]]],
    num_classes: int,
    conf: float = 0.25,
    iou: float = 0.5,
) -> NDArray[np.int64]:
    """(C + 1, C + 1) counts, rows true class, columns predicted class, index C = background.

    Parameters
    ----------
    gts : list of (boxes (n, 4) xyxy, class indices (n,)), one per image
    dets : list of (boxes (k, 4) xyxy, scores (k,), class indices (k,)), same images
    """
    c = num_classes
    cm = np.zeros((c + 1, c + 1), dtype=np.int64)
    for (g_boxes, g_labels), (d_boxes, d_scores, d_labels) in zip(gts, dets):
        keep = d_scores >= conf
        d_boxes, d_labels = d_boxes[keep], d_labels[keep]
        matched_g = np.zeros(len(g_labels), dtype=bool)
        matched_d = np.zeros(len(d_labels), dtype=bool)
        if len(g_labels) and len(d_labels):
            ious = box_iou(torch.from_numpy(g_boxes), torch.from_numpy(d_boxes)).numpy()
            gi, di = np.nonzero(ious >= iou)
            for k in np.argsort(-ious[gi, di], kind="stable"):
                g, d = gi[k], di[k]
                if not matched_g[g] and not matched_d[d]:
                    matched_g[g] = matched_d[d] = True
                    cm[g_labels[g], d_labels[d]] += 1
        np.add.at(cm, (g_labels[~matched_g], c), 1)
        np.add.at(cm, (c, d_labels[~matched_d]), 1)
    return cm


def plot_confusion(cm: NDArray[np.int64], names: list[str], path: Path, title: str = "") -> None:
    """PNG of the confusion matrix: counts in the cells, colour = fraction of the row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from common.files import write_bytes_atomic

    labels = [*names, "background"]
    frac = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(1.6 * len(labels) + 2, 1.4 * len(labels) + 1.5))
    ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            ax.text(j, i, str(cm[i, j]), ha="center", va="center", color="white" if frac[i, j] > 0.5 else "black")
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title or "confusion matrix at IoU 0.5")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())


def evaluate_split(
    detector: Detector, split: Split, batch: int = 8, workers: int = 0, progress: bool = True
) -> tuple[dict[str, Any], list[dict[str, Any]], NDArray[np.int64]]:
    """COCO metrics, results list and confusion matrix of ``detector`` on ``split``.

    Images that cannot be read are left out of the evaluation and counted in
    ``metrics["skipped_images"]`` (with the files missing from the start).
    """
    if not split.images:
        raise DetectorError(f"{split.ann_path}: no images to evaluate")
    dets, skipped = predict_records(
        detector, split.images, detector.post.eval_conf, batch, workers, progress, f"eval {split.name}"
    )
    if not dets:
        raise DetectorError(f"{split.ann_path}: none of the {len(split.images)} images could be read")
    results = coco_results(dets, split.category_ids)
    metrics = coco_metrics(load_coco(split.ann_path), results, list(dets))
    by_id = {r.image_id: r for r in split.images}
    ids = sorted(dets)
    cm = confusion_matrix(
        [box_targets(by_id[i], split.categories) for i in ids],
        [dets[i] for i in ids],
        len(split.categories),
        detector.post.conf,
    )
    metrics["images"] = len(ids)
    metrics["skipped_images"] = len(skipped) + len(split.missing)
    metrics["confusion"] = cm.tolist()
    return metrics, results, cm


def format_metrics(metrics: dict[str, Any]) -> str:
    """Human-readable table of the COCO stats and per-class AP."""

    def fmt(v: float) -> str:
        return "n/a" if v < 0 else f"{v:.4f}"

    lines = [f"{name:<10} {fmt(metrics[name])}" for name in ("AP", "AP50", "AP75", "AP_small", "AR100")]
    for name, pc in metrics.get("per_class", {}).items():
        lines.append(f"class {pc['id']} {name}: AP {fmt(pc['AP'])}  AP50 {fmt(pc['AP50'])}")
    lines.append(f"images {metrics.get('images', 0)}, skipped {metrics.get('skipped_images', 0)}")
    return "\n".join(lines)
