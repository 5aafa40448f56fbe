"""detector: a compact YOLO-style clamp detector, trained on the synthetic set on a CPU.

What it owns: the network, its training (``python -m detector train``), COCO
evaluation, prediction, ONNX export, and the ``Detector`` API that the pose
and demo stages use (``Detector.load(weights).detect(image_rgb)``).  It reads
datagen's COCO output (issue 2's contract) and nothing else of datagen; it
must not touch rotation, camera or pose maths (``geometry/`` and ``pose/`` own
those) and never reads depth.

Notation
--------
- Boxes are ``xyxy`` = (x1, y1, x2, y2) in pixels; COCO files use (x, y, w, h).
  Names say which image the pixels belong to: *source* (the file) or *input*
  (the letterboxed network input, ``x_input = r * x_source + pad_x``).
- ``category_id`` is the data set's id (read from the annotation file, never
  hard-coded); a *class index* 0 .. C-1 is its rank in increasing id order.
- Images are RGB uint8 (H, W, 3) arrays; network inputs are float (B, 3, H, W) in [0, 1].
- ``N`` anchors (cell centres), ``M`` objects, ``C`` classes, ``R = reg_max`` bins.

Design
------
An anchor-free single-stage detector (YOLOv8 / YOLOX family, written from
their papers): CSP backbone, PAN neck, decoupled head with distribution-focal
box sides, task-aligned assignment, CIoU + BCE + DFL loss, EMA weights, AdamW
with warm-up and cosine decay, mosaic / zoom / shift / flip / HSV augmentation.
About 1.1 M parameters and 2.5 GFLOPs at 640x480.

Input size and strides.  The renders are 640x480 and clamps cover about
15-30 px, so the network runs at the native 640x480 (a rectangular input,
25 % cheaper than 640x640; downscaling would shrink clamps below 10 px).
Detection levels have strides 8, 16 and 32.  Stride 8 puts 2-4 cells across
the smallest clamp, enough positive anchors for the assigner (and the
candidate region is enlarged to one cell, so even a 6 px box gets one);
stride 4 would quadruple the cost of the largest maps (the head at stride 8
already dominates) for objects that stride 8 resolves.  Strides 16 and 32
cover clamps seen from close up (up to ~240 px per box side with 16 DFL
bins), and the top-down path carries their wide context (a rail around the
clamp decides ``clamp_on_rail`` vs ``clamp_off_rail``) down to stride 8.

Modules
-------
config      one frozen dataclass per component, CLI overrides, ``DetectorError``
boxes       anchors, ltrb encoding, DFL decoding, letterbox maths
model       the network (``YoloNet``)
loss        task-aligned assigner, CIoU / BCE / DFL loss
augment     letterbox, mosaic, zoom / shift, flips, HSV jitter (numpy / OpenCV)
data        COCO reading and checks, training / evaluation datasets, batching
train       the training loop, EMA, schedule, checkpoints, resume, DDP
checkpoint  checkpoint contents, atomic writes, checked loading
inference   post-processing (threshold + torchvision batched NMS), ``Detector``
evaluate    pycocotools metrics, per-class AP, confusion matrix
export      ONNX export checked against PyTorch with onnxruntime
toyset      a small drawn data set in the same COCO contract, for tests and smoke runs
"""

from __future__ import annotations

from typing import Any

from detector.config import DetectorError

__all__ = ["DEFAULT_WEIGHTS", "Detector", "DetectorError"]


def __getattr__(name: str) -> Any:
    # torch is imported on first use: ``import detector`` and the CLI's argument checks stay fast
    if name in ("Detector", "DEFAULT_WEIGHTS"):
        from detector import inference

        return getattr(inference, name)
    raise AttributeError(f"module 'detector' has no attribute {name!r}")
