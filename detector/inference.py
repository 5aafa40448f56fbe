"""Inference: post-processing (score threshold + NMS) and the ``Detector`` API for later stages.

    >>> det = Detector.load("assets/detector/best.pt")          # once
    >>> for bbox_xyxy, score, category_id in det.detect(image_rgb):
    ...     ...

``bbox_xyxy`` is a float array (4,) in pixels of the image passed in,
``category_id`` the dataset's id (not a class index).  Any image size is
accepted: it is letterboxed to the training input size and boxes are mapped
back.  Greyscale, RGBA, uint16 and float [0, 1] images are converted to RGB uint8.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor
from torchvision.ops import batched_nms

from detector import augment
from detector.boxes import boxes_to_source
from detector.checkpoint import categories_of, load_checkpoint, net_from_checkpoint, post_of
from detector.config import DetectorError, PostprocessConfig
from detector.data import Category, check_image
from detector.model import YoloNet, fuse_batchnorm

DEFAULT_WEIGHTS = Path(__file__).resolve().parents[1] / "assets" / "detector" / "best.pt"
"""Where the shipped weights live."""

Detection = tuple[NDArray[np.float32], float, int]


def postprocess(
    boxes: Tensor,
    scores: Tensor,
    conf: float,
    iou: float,
    max_det: int = 100,
    pre_nms: int = 1000,
    multi_label: bool = True,
    agnostic: bool = False,
) -> list[tuple[Tensor, Tensor, Tensor]]:
    """Threshold, keep the best ``pre_nms`` candidates, NMS, keep the best ``max_det``.

    Parameters
    ----------
    boxes : Tensor, shape (B, N, 4)
        Decoded boxes, xyxy pixels.
    scores : Tensor, shape (B, N, C)
        Class probabilities.
    multi_label : bool
        True: every (anchor, class) pair above ``conf`` is a candidate (COCO
        evaluation); False: only each anchor's best class.
    agnostic : bool
        True: NMS across classes (one box per object); False: per class.

    Returns
    -------
    list of (boxes (K, 4), scores (K,), labels (K,) int64), one per image, by decreasing score.
    """
    out = []
    for b, s in zip(boxes, scores):
        if multi_label:
            idx, labels = (s > conf).nonzero(as_tuple=True)
            cand_scores = s[idx, labels]
        else:
            cand_scores, labels = s.max(dim=1)
            idx = (cand_scores > conf).nonzero(as_tuple=True)[0]
            cand_scores, labels = cand_scores[idx], labels[idx]
        if cand_scores.numel() > pre_nms:
            top = cand_scores.topk(pre_nms).indices
            idx, labels, cand_scores = idx[top], labels[top], cand_scores[top]
        cand_boxes = b[idx]
        groups = torch.zeros_like(labels) if agnostic else labels
        keep = batched_nms(cand_boxes, cand_scores, groups, iou)[:max_det]
        out.append((cand_boxes[keep], cand_scores[keep], labels[keep]))
    return out


class Detector:
    """A trained network with its class list, input size and thresholds; see the module docstring."""

    def __init__(
        self,
        net: YoloNet,
        categories: tuple[Category, ...],
        imgsz: tuple[int, int],
        post: PostprocessConfig,
        device: str | torch.device = "cpu",
        source: str = "",
    ) -> None:
        self.device = torch.device(device)
        self.net: YoloNet = fuse_batchnorm(net.eval()).to(self.device).to(memory_format=torch.channels_last)
        self.categories = categories
        self.category_ids = torch.tensor([c.id for c in categories])
        self.imgsz = imgsz
        self.post = post
        self.source = source
        self.points, self.stride = net.anchors(imgsz[1], imgsz[0], self.device)

    @classmethod
    def load(cls, weights: str | Path = DEFAULT_WEIGHTS, device: str | None = None) -> Detector:
        """Load a checkpoint (checked: format, architecture, class list); CUDA if present unless ``device``."""
        if device is not None and device.startswith("cuda") and not torch.cuda.is_available():
            raise DetectorError(f"device {device!r}: CUDA is not available on this machine")
        ckpt = load_checkpoint(weights)
        net = net_from_checkpoint(ckpt, str(weights))
        dev = device or ("cuda" if torch.cuda.is_available() else "cpu")
        w, h = (int(v) for v in ckpt["imgsz"])
        return cls(net, categories_of(ckpt), (w, h), post_of(ckpt), dev, str(weights))

    @torch.inference_mode()
    def predict_input(
        self, images: Tensor, conf: float, iou: float | None = None, multi_label: bool = True, agnostic: bool = False
    ) -> list[tuple[Tensor, Tensor, Tensor]]:
        """Detections (boxes xyxy input pixels, scores, class indices) for a letterboxed uint8 batch (B, 3, H, W)."""
        x = images.to(self.device).float().div_(255.0).contiguous(memory_format=torch.channels_last)
        boxes, scores = self.net.decode(self.net(x), self.points, self.stride)
        p = self.post
        dets = postprocess(
            boxes, scores, conf, p.iou if iou is None else iou, p.max_det, p.pre_nms, multi_label, agnostic
        )
        return [(b.cpu(), s.cpu(), lab.cpu()) for b, s, lab in dets]

    def detect(
        self, image_rgb: Any, conf: float | None = None, iou: float | None = None, agnostic: bool = True
    ) -> list[Detection]:
        """Detections ``(bbox_xyxy (4,), score, category_id)`` in ``image_rgb``'s pixels, best first.

        ``conf`` defaults to the checkpoint's ``post.conf``.  With ``agnostic``
        (default) each object yields one box with its most likely class, as a
        picking robot wants; ``agnostic=False`` gives COCO-style per-class output.
        """
        return self.detect_batch([image_rgb], conf, iou, agnostic)[0]

    def detect_batch(
        self, images: list[Any], conf: float | None = None, iou: float | None = None, agnostic: bool = True
    ) -> list[list[Detection]]:
        """:meth:`detect` for several images of any sizes at once."""
        prepared, maps = [], []
        for image in images:
            rgb = check_image(image)
            canvas, r, px, py = augment.letterbox(rgb, self.imgsz)
            prepared.append(canvas)
            maps.append((r, px, py, (rgb.shape[1], rgb.shape[0])))
        batch = torch.from_numpy(np.stack(prepared)).permute(0, 3, 1, 2)
        c = self.post.conf if conf is None else conf
        dets = self.predict_input(batch, c, iou, multi_label=not agnostic, agnostic=agnostic)
        out = []
        for (boxes, scores, labels), (r, px, py, wh) in zip(dets, maps):
            src = boxes_to_source(boxes, r, px, py, wh).numpy().astype(np.float32)
            ids = self.category_ids[labels].tolist()
            out.append([(src[i], float(scores[i]), int(ids[i])) for i in range(len(ids))])
        return out
