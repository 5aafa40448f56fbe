"""ONNX export of the decoded network, checked against PyTorch with onnxruntime.

The exported graph is :class:`detector.model.DecodedNet` at a fixed input size
(the checkpoint's training size unless asked otherwise), batch dynamic, behind
the input conversion ``x = images / 255`` (NHWC -> NCHW), written by PyTorch's
``torch.export``-based exporter (``dynamo=True``; it needs ``onnxscript``; opset
18 is its own, an older one is a version conversion):

    input   images  uint8 (B, H, W, 3), RGB, letterboxed (grey 114 borders): the canvas of
                    ``detector.augment.letterbox`` as it is, so that no conversion runs outside the graph
    output  boxes   float32 (B, N, 4) xyxy in units of the input size: (x1 / W, y1 / H, x2 / W, y2 / H)
            scores  float32 (B, N, C) class probabilities, class k = k-th category by id

Boxes are normalised so that the parity check measures the network, not
float32 rounding: at x ~ 600 px one float32 step is 6e-5 px, so pixel outputs
of two correct runtimes can differ by more than 1e-4 in the last bits.

NMS is left to the caller (``torchvision.ops.batched_nms`` or any other).
The class list, input size and thresholds go into the model's metadata
(``categories``, ``imgsz``, ``post``), with ``input`` (the layout above) and
``checkpoint_sha256``, the SHA-256 of the checkpoint file it was exported from:
``Detector.load`` uses an ONNX model beside a checkpoint only when that matches.
The exporter's per-node debug metadata (Python stack traces, FX names) is
dropped: it is a tenth of the file and names local paths.  The file is only
written if onnxruntime's outputs match PyTorch's within ``atol`` on a drawn
scene and on uniform noise.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import onnxruntime as ort
import torch

from common.files import write_bytes_atomic
from detector.augment import letterbox
from detector.checkpoint import ONNX_INPUT, categories_of, file_sha256, load_checkpoint, net_from_checkpoint
from detector.config import DetectorError
from detector.model import DecodedNet, check_input_size, fuse_batchnorm
from detector.toyset import draw_scene


class Uint8Input(torch.nn.Module):
    """``graph(images.permute(0, 3, 1, 2) / 255)``: the exported graph takes the letterboxed uint8 canvas as it is."""

    def __init__(self, graph: DecodedNet) -> None:
        super().__init__()
        self.decoded = graph

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.decoded(images.permute(0, 3, 1, 2).float() / 255.0)  # type: ignore[no-any-return]


def onnx_session(model: bytes | str, threads: int = 0) -> ort.InferenceSession:
    """A CPU onnxruntime session; ``threads`` > 0 fixes the intra-op thread count."""
    so = ort.SessionOptions()
    if threads > 0:
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
    return ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])


def parity_inputs(imgsz: tuple[int, int], seed: int = 0) -> np.ndarray:
    """Two check inputs, uint8 (2, H, W, 3): a letterboxed drawn scene and uniform noise."""
    rng = np.random.default_rng(seed)
    scene, _ = draw_scene(rng, 640, 480, (3, 6))
    canvas, _, _, _ = letterbox(scene, imgsz)
    noise = rng.integers(0, 256, (imgsz[1], imgsz[0], 3), dtype=np.uint8)
    return np.stack([canvas, noise])


def export_onnx(
    weights: str | Path, out: str | Path, imgsz: tuple[int, int] | None = None, opset: int = 18, atol: float = 1e-4
) -> dict[str, Any]:
    """Export ``weights`` to ``out`` (atomic); returns the parity report (max abs differences, sizes)."""
    ckpt = load_checkpoint(weights)
    sha = file_sha256(weights)
    net = fuse_batchnorm(net_from_checkpoint(ckpt, str(weights)).eval())
    w, h = imgsz or tuple(int(v) for v in ckpt["imgsz"])
    check_input_size(w, h)
    graph = Uint8Input(DecodedNet(net, h, w, normalized=True)).eval()
    x = torch.from_numpy(parity_inputs((w, h)))
    # the example batch is 2, not 1: torch.export specialises a dimension whose example size is 1
    program = torch.onnx.export(
        graph,
        (x,),
        dynamo=True,
        opset_version=opset,
        input_names=["images"],
        output_names=["boxes", "scores"],
        dynamic_shapes=({0: torch.export.Dim("batch", min=1)},),
        verbose=False,
    )
    if program is None:  # only the TorchScript exporter (dynamo=False) returns None
        raise RuntimeError("torch.onnx.export(dynamo=True) returned no ONNXProgram")
    model = program.model_proto
    meta = {
        "format": ckpt["format"],
        "categories": json.dumps([{"id": c.id, "name": c.name} for c in categories_of(ckpt)]),
        "imgsz": json.dumps([w, h]),
        "post": json.dumps(ckpt["post"]),
        "strides": json.dumps(list(net.strides)),
        "input": ONNX_INPUT,
        "checkpoint_sha256": sha,
    }
    for node in model.graph.node:
        del node.metadata_props[:]
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    data = model.SerializeToString()
    with torch.inference_mode():
        ref_boxes, ref_scores = graph(x)
    got_boxes, got_scores = onnx_session(data).run(None, {"images": x.numpy()})
    report = {
        "max_abs_diff_boxes": float(np.abs(got_boxes - ref_boxes.numpy()).max()),
        "max_abs_diff_boxes_px": float((np.abs(got_boxes - ref_boxes.numpy()) * [w, h, w, h]).max()),
        "max_abs_diff_scores": float(np.abs(got_scores - ref_scores.numpy()).max()),
        "imgsz": [w, h],
        "anchors": int(ref_boxes.shape[1]),
        "opset": opset,
        "bytes": len(data),
        "checkpoint_sha256": sha,
    }
    worst = max(
        float(np.abs(got_boxes - ref_boxes.numpy()).max()), float(np.abs(got_scores - ref_scores.numpy()).max())
    )
    if not worst <= atol:
        raise DetectorError(f"ONNX export failed its check: onnxruntime differs from PyTorch by {worst:.3g} > {atol}")
    write_bytes_atomic(Path(out), data)
    return report
