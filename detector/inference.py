"""Inference: post-processing (score threshold + NMS) and the ``Detector`` API for later stages.

    >>> det = Detector.load()          # once: the shipped weights (or a best.pt / exported model.onnx path)
    >>> for bbox_xyxy, score, category_id in det.detect(image_rgb):
    ...     ...

``Detector.load(X.pt)`` runs the ONNX model ``X.onnx`` beside it in onnxruntime
(the faster backend on a CPU) when onnxruntime is installed, the device is the
CPU and the model was exported from exactly that checkpoint (its
``checkpoint_sha256`` metadata is the file's SHA-256; class list, input size and
thresholds equal); otherwise the checkpoint in PyTorch, the reason logged at
debug level.  ``backend="torch"`` forces PyTorch (training and validation use
it), ``backend="onnx"`` requires the ONNX model.

``bbox_xyxy`` is a float array (4,) in pixels of the image passed in,
``category_id`` the dataset's id (not a class index).  Any image size is
accepted: it is letterboxed to the training input size and boxes are mapped
back.  Greyscale, RGBA, uint16 and float [0, 1] images are converted to RGB uint8.
"""

from __future__ import annotations

import importlib.resources
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor
from torchvision.ops import batched_nms

from dataset import Category
from detector import augment, tiles
from detector.boxes import boxes_to_source
from detector.checkpoint import (
    FORMAT,
    ONNX_INPUT,
    categories_of,
    file_sha256,
    load_checkpoint,
    net_from_checkpoint,
    post_of,
)
from detector.config import DetectorError, PostprocessConfig, config_from_dict
from detector.data import check_image
from detector.model import YoloNet, fuse_batchnorm

DEFAULT_WEIGHTS = Path(str(importlib.resources.files("detector") / "weights" / "best.pt"))
"""Where the shipped weights live: package data of ``detector`` (``detector/weights/``), wherever it is installed."""

Detection = tuple[NDArray[np.float32], float, int]
BACKENDS = ("auto", "torch", "onnx")

log = logging.getLogger(__name__)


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
        # only anchors whose best class passes can give a candidate: drop the others first (exact, order kept)
        anchors = (s.amax(dim=1) > conf).nonzero(as_tuple=True)[0]
        b, s = b[anchors], s[anchors]
        if multi_label:
            idx, labels = (s > conf).nonzero(as_tuple=True)
            cand_scores = s[idx, labels]
        else:
            # argmax + gather, not max(dim=1): on the CPU that one enters a parallel region even for a few rows,
            # which costs milliseconds of thread wake-up on a busy machine; both pick the first of equal maxima
            labels = s.argmax(dim=1)
            cand_scores = s.gather(1, labels[:, None]).squeeze(1)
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


class OnnxNet:
    """An exported graph (``detector.export``) run by onnxruntime on the CPU, decoding like ``YoloNet``.

    ``spin`` lets onnxruntime's pool threads busy-wait for work after each run:
    off by default, because on a shared CPU the spinning threads take the cores
    that the letterbox and NMS around the run (and every other process) need.
    """

    def __init__(self, path: str | Path, threads: int = 0, spin: bool = False) -> None:
        import onnxruntime as ort

        so = ort.SessionOptions()
        if threads > 0:
            so.intra_op_num_threads, so.inter_op_num_threads = threads, 1
        so.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
        try:
            self.session = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for unreadable models
            raise DetectorError(f"{path} is not a readable ONNX model ({type(exc).__name__})") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get("format") != FORMAT or not {"categories", "imgsz", "post"} <= set(meta):
            raise DetectorError(f"{path} is not an ONNX model exported by python -m detector export")
        self.categories = tuple(Category(int(c["id"]), str(c["name"])) for c in json.loads(meta["categories"]))
        w, h = json.loads(meta["imgsz"])
        self.imgsz = (int(w), int(h))
        self.post = config_from_dict(PostprocessConfig, json.loads(meta["post"]))
        self.checkpoint_sha256 = meta.get("checkpoint_sha256", "")
        self.uint8_input = meta.get("input") == ONNX_INPUT  # else an older export: float32 NCHW in [0, 1]
        self.scale = np.array([w, h, w, h], dtype=np.float32)

    def run(self, images: Tensor) -> tuple[Tensor, Tensor]:
        """Boxes xyxy input pixels (B, N, 4) and class probabilities (B, N, C) for uint8 images (B, 3, H, W)."""
        if self.uint8_input:
            # (B, 3, H, W) views of (B, H, W, 3) memory, as detect_batch and collate build them: no copy
            feed = np.ascontiguousarray(images.cpu().permute(0, 2, 3, 1).numpy())
        else:
            feed = images.cpu().float().div_(255.0).contiguous().numpy()
        boxes, scores = self.session.run(None, {"images": feed})
        boxes *= self.scale
        return torch.from_numpy(boxes), torch.from_numpy(scores)

    def __call__(self, images: Tensor) -> tuple[Tensor, Tensor]:
        """:meth:`run` for float images (B, 3, H, W) in [0, 1] (``round(255 x)`` for a uint8 graph)."""
        if self.uint8_input:
            return self.run(images.mul(255.0).round_().clamp_(0, 255).to(torch.uint8))
        boxes, scores = self.session.run(None, {"images": images.cpu().float().contiguous().numpy()})
        return torch.from_numpy(boxes * self.scale), torch.from_numpy(scores)


def matching_onnx(weights: Path, ckpt: dict[str, Any], device: torch.device) -> tuple[OnnxNet | None, str]:
    """The ONNX model beside checkpoint ``weights`` if it may stand in for it, else None and why not.

    It may when it runs here (CPU device, onnxruntime installed, readable) and
    was exported from this very file: recorded SHA-256, class list, input size
    and thresholds equal the checkpoint's.
    """
    path = weights.with_suffix(".onnx")
    if device.type != "cpu":
        return None, f"device {device}: the ONNX model {path.name} runs on the CPU only"
    if not path.is_file():
        return None, f"no exported model {path}"
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return None, "onnxruntime is not installed"
    try:
        net = OnnxNet(path, threads=torch.get_num_threads())
    except DetectorError as exc:
        return None, str(exc)
    sha = file_sha256(weights)
    if net.checkpoint_sha256 != sha:
        recorded = net.checkpoint_sha256[:12] or "none"
        return None, f"{path} was exported from another checkpoint (sha256 {recorded}, {weights.name} is {sha[:12]})"
    for what, got, want in (
        ("class list", net.categories, categories_of(ckpt)),
        ("input size", net.imgsz, tuple(int(v) for v in ckpt["imgsz"])),
        ("thresholds", net.post, post_of(ckpt)),
    ):
        if got != want:
            return None, f"{path}: {what} {got} differs from the checkpoint's {want}"
    return net, ""


class Detector:
    """A trained network with its class list, input size and thresholds; see the module docstring.

    The network is a ``YoloNet`` (PyTorch, CPU or CUDA) or an ``OnnxNet``
    (onnxruntime, CPU; the faster one on a small CPU).
    """

    def __init__(
        self,
        net: YoloNet | OnnxNet,
        categories: tuple[Category, ...],
        imgsz: tuple[int, int],
        post: PostprocessConfig,
        device: str | torch.device = "cpu",
        source: str = "",
    ) -> None:
        self.device = torch.device(device)
        self.categories = categories
        self.category_ids = torch.tensor([c.id for c in categories])
        self.imgsz = imgsz
        self.post = post
        self.source = source
        self.backend = "torch" if isinstance(net, YoloNet) else "onnx"
        self.net: YoloNet | OnnxNet
        if isinstance(net, YoloNet):
            self.net = fuse_batchnorm(net.eval()).to(self.device).to(memory_format=torch.channels_last)
            self.points, self.stride = net.anchors(imgsz[1], imgsz[0], self.device)
        else:
            self.net = net
            self.device = torch.device("cpu")

    @classmethod
    def load(cls, weights: str | Path = DEFAULT_WEIGHTS, device: str | None = None, backend: str = "auto") -> Detector:
        """Load a checkpoint or an exported ``.onnx`` (checked: format, architecture, class list).

        Checkpoints run on CUDA when present unless ``device`` says otherwise; ONNX models on the CPU.
        ``backend``: ``"auto"`` runs a checkpoint's matching ``.onnx`` twin when there is one (see the
        module docstring), ``"torch"`` always the checkpoint in PyTorch, ``"onnx"`` the twin or an error.
        """
        if backend not in BACKENDS:
            raise DetectorError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
        if device is not None and device.startswith("cuda") and not torch.cuda.is_available():
            raise DetectorError(f"device {device!r}: CUDA is not available on this machine")
        if Path(weights).suffix.lower() == ".onnx":
            if backend == "torch":
                raise DetectorError(f"backend 'torch' needs a checkpoint (.pt), got the ONNX model {weights}")
            if not Path(weights).is_file():
                raise DetectorError(f"ONNX model {weights} does not exist")
            onnx_net = OnnxNet(weights, threads=torch.get_num_threads())
            return cls(onnx_net, onnx_net.categories, onnx_net.imgsz, onnx_net.post, "cpu", str(weights))
        ckpt = load_checkpoint(weights)
        dev = device or ("cuda" if torch.cuda.is_available() else "cpu")
        w, h = (int(v) for v in ckpt["imgsz"])
        if backend != "torch":
            twin, why = matching_onnx(Path(weights), ckpt, torch.device(dev))
            if twin is not None:
                log.debug(
                    "%s: running its exported twin %s in onnxruntime", weights, Path(weights).with_suffix(".onnx")
                )
                return cls(twin, categories_of(ckpt), (w, h), post_of(ckpt), "cpu", str(weights))
            if backend == "onnx":
                raise DetectorError(f"backend 'onnx' for {weights}: {why}")
            log.debug("%s: PyTorch backend: %s", weights, why)
        net = net_from_checkpoint(ckpt, str(weights))
        return cls(net, categories_of(ckpt), (w, h), post_of(ckpt), dev, str(weights))

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Decoded boxes xyxy input pixels (B, N, 4) and scores (B, N, C) for float images (B, 3, H, W) in [0, 1]."""
        if isinstance(self.net, YoloNet):
            return self.net.decode(self.net(x), self.points, self.stride)
        return self.net(x)

    @torch.inference_mode()
    def predict_input(
        self, images: Tensor, conf: float, iou: float | None = None, multi_label: bool = True, agnostic: bool = False
    ) -> list[tuple[Tensor, Tensor, Tensor]]:
        """Detections (boxes xyxy input pixels, scores, class indices) for a letterboxed uint8 batch (B, 3, H, W)."""
        if isinstance(self.net, OnnxNet):
            boxes, scores = self.net.run(images)  # the graph converts the uint8 canvas itself
        else:
            # one pass uint8 -> float32 / 255; a (B, 3, H, W) view of NHWC memory stays channels-last
            x = torch.div(images.to(self.device), 255.0).contiguous(memory_format=torch.channels_last)
            boxes, scores = self.forward(x)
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

    def detect_zoomed(self, image_rgb: Any, conf: float | None = None, zoom: float = 2.0) -> list[Detection]:
        """:meth:`detect` on the whole image and on overlapping windows of ``1 / zoom`` its size, each
        enlarged to the input size (:mod:`detector.tiles`): small, far objects the whole image misses."""
        rgb = check_image(image_rgb)
        height, width = rgb.shape[:2]
        wins = tiles.windows(width, height, zoom)
        crops = [np.ascontiguousarray(rgb[y0:y1, x0:x1]) for x0, y0, x1, y1 in wins]
        found = self.detect_batch([rgb, *crops], conf)
        passes = [found[0]] + [tiles.uncut(d, w, width, height) for d, w in zip(found[1:], wins)]
        return tiles.merge(passes, self.post.iou)

    def detect_batch(
        self, images: list[Any], conf: float | None = None, iou: float | None = None, agnostic: bool = True
    ) -> list[list[Detection]]:
        """:meth:`detect` for several images of any sizes at once."""
        prepared, maps = [], []
        for image in images:
            rgb = check_image(image)
            if rgb.shape[:2] == (self.imgsz[1], self.imgsz[0]) and rgb.flags.writeable:
                canvas, r, px, py = rgb, 1.0, 0.0, 0.0  # already the input size: read as it is, no copy
            else:
                canvas, r, px, py = augment.letterbox(rgb, self.imgsz)
            prepared.append(canvas)
            maps.append((r, px, py, (rgb.shape[1], rgb.shape[0])))
        stacked = prepared[0][None] if len(prepared) == 1 else np.stack(prepared)
        batch = torch.from_numpy(np.ascontiguousarray(stacked)).permute(0, 3, 1, 2)
        c = self.post.conf if conf is None else conf
        dets = self.predict_input(batch, c, iou, multi_label=not agnostic, agnostic=agnostic)
        out = []
        for (boxes, scores, labels), (r, px, py, wh) in zip(dets, maps):
            src = boxes_to_source(boxes, r, px, py, wh).numpy().astype(np.float32)
            ids = self.category_ids[labels].tolist()
            out.append([(src[i], float(scores[i]), int(ids[i])) for i in range(len(ids))])
        return out
