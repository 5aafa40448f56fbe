from __future__ import annotations

import logging
import shutil
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from torchvision.ops import nms

from dataset import Category
from detector.config import DetectorError, ModelConfig, PostprocessConfig
from detector.inference import DEFAULT_WEIGHTS, Detector, postprocess
from detector.model import YoloNet


def random_predictions(seed: int, n: int = 400, c: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    xy = torch.rand(1, n, 2, generator=g) * 200
    wh = torch.rand(1, n, 2, generator=g) * 40 + 5
    boxes = torch.cat([xy, xy + wh], dim=-1)
    return boxes, torch.rand(1, n, c, generator=g)


def reference_nms(boxes, scores, conf, iou, max_det, multi_label, agnostic):
    """Per-class torchvision.ops.nms in a plain loop, sorted by score, truncated."""
    b, s = boxes[0], scores[0]
    if multi_label:
        idx, lab = (s > conf).nonzero(as_tuple=True)
        cand = [(b[i], s[i, k], k) for i, k in zip(idx.tolist(), lab.tolist())]
    else:
        best, lab = s.max(1)
        cand = [(b[i], best[i], int(lab[i])) for i in range(len(b)) if best[i] > conf]
    kept = []
    groups = {0} if agnostic else {k for _, _, k in cand}
    for g in groups:
        mine = [c for c in cand if agnostic or c[2] == g]
        if not mine:
            continue
        keep = nms(torch.stack([c[0] for c in mine]), torch.stack([c[1] for c in mine]), iou)
        kept += [mine[i] for i in keep.tolist()]
    kept.sort(key=lambda c: -float(c[1]))
    return kept[:max_det]


@pytest.mark.parametrize("multi_label,agnostic", [(True, False), (False, False), (False, True)])
def test_postprocess_equals_per_class_torchvision_nms(multi_label: bool, agnostic: bool) -> None:
    for seed in range(3):
        boxes, scores = random_predictions(seed)
        ((got_b, got_s, got_l),) = postprocess(
            boxes, scores, 0.3, 0.5, max_det=50, multi_label=multi_label, agnostic=agnostic
        )
        ref = reference_nms(boxes, scores, 0.3, 0.5, 50, multi_label, agnostic)
        assert len(got_s) == len(ref) > 10
        torch.testing.assert_close(got_b, torch.stack([r[0] for r in ref]))
        torch.testing.assert_close(got_s, torch.stack([r[1] for r in ref]))
        if not agnostic:
            assert got_l.tolist() == [r[2] for r in ref]


def test_postprocess_limits_and_thresholds() -> None:
    boxes, scores = random_predictions(7, n=3000, c=2)
    ((b, s, _),) = postprocess(boxes, scores, 0.001, 0.9, max_det=100, pre_nms=1000)
    assert len(s) == 100 and (s[:-1] >= s[1:]).all()
    ((b, s, _),) = postprocess(boxes, scores, 0.999, 0.5)
    assert (s > 0.999).all()
    ((b, s, labels),) = postprocess(boxes, torch.zeros_like(scores), 0.1, 0.5)
    assert b.shape == (0, 4) and s.shape == (0,) and labels.shape == (0,)


def make_detector() -> Detector:
    torch.manual_seed(0)
    net = YoloNet(ModelConfig(), 2)
    cats = (Category(3, "clamp_on_rail"), Category(7, "clamp_off_rail"))
    return Detector(net, cats, (128, 96), PostprocessConfig())


def test_detect_accepts_greyscale_rgba_float_and_other_sizes() -> None:
    det = make_detector()
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (96, 128, 3), dtype=np.uint8)
    ref = det.detect(rgb, conf=0.0)
    assert ref and all(cid in (3, 7) for _, _, cid in ref)
    for box, score, _ in ref:
        assert box.shape == (4,) and 0 <= box[0] <= box[2] <= 128 and 0 <= box[1] <= box[3] <= 96 and 0 <= score <= 1
    rgba = np.concatenate([rgb, np.full((96, 128, 1), 255, np.uint8)], axis=2)
    assert [d[1] for d in det.detect(rgba, conf=0.0)] == [d[1] for d in ref]
    as_float = det.detect(rgb.astype(np.float32) / 255.0, conf=0.0)
    np.testing.assert_allclose([d[1] for d in as_float], [d[1] for d in ref], atol=1e-6)
    grey = rng.integers(0, 256, (96, 128), dtype=np.uint8)
    grey_scores = [d[1] for d in det.detect(grey, conf=0.0)]
    assert grey_scores == [d[1] for d in det.detect(np.repeat(grey[..., None], 3, axis=2), conf=0.0)]
    uint16 = grey.astype(np.uint16) * 257
    assert [d[1] for d in det.detect(uint16, conf=0.0)] == grey_scores
    # a 2x larger image: boxes come back in its own pixels
    big = np.kron(rgb, np.ones((2, 2, 1), np.uint8))
    for box, _, _ in det.detect(big, conf=0.0):
        assert box[2] <= 256 and box[3] <= 192
    tall = rng.integers(0, 256, (300, 100, 3), dtype=np.uint8)
    for box, _, _ in det.detect(tall, conf=0.0):
        assert box[2] <= 100 and box[3] <= 300


def test_detect_rejects_bad_arrays_with_clear_errors() -> None:
    det = make_detector()
    with pytest.raises(DetectorError, match="shape"):
        det.detect(np.zeros((4, 96, 128, 3), np.uint8))
    with pytest.raises(DetectorError, match="shape"):
        det.detect(np.zeros((96, 128, 2), np.uint8))
    with pytest.raises(DetectorError, match=r"\[0, 1\]"):
        det.detect(np.full((96, 128, 3), 2.0, np.float32))
    with pytest.raises(DetectorError, match="dtype"):
        det.detect(np.zeros((96, 128, 3), np.int64))
    with pytest.raises(DetectorError, match="numpy"):
        det.detect([[1, 2, 3]])


def assert_same_detections(a: list, b: list) -> None:
    assert len(a) == len(b) > 0
    for (box_a, score_a, id_a), (box_b, score_b, id_b) in zip(a, b):
        np.testing.assert_allclose(box_a, box_b, atol=1e-3, rtol=0)
        assert abs(score_a - score_b) < 1e-4 and id_a == id_b


def test_the_shipped_weights_run_their_onnx_twin_with_the_detections_of_pytorch(rendered_image: np.ndarray) -> None:
    auto, pt = Detector.load(device="cpu"), Detector.load(device="cpu", backend="torch")
    assert auto.backend == "onnx" and pt.backend == "torch"
    assert auto.categories == pt.categories and auto.imgsz == pt.imgsz and auto.post == pt.post
    assert_same_detections(auto.detect(rendered_image), pt.detect(rendered_image))
    # another size goes through the letterbox; the COCO-style per-class output agrees too
    small = rendered_image[::2, ::2].copy()
    assert_same_detections(auto.detect(small, agnostic=False), pt.detect(small, agnostic=False))


def test_a_stale_or_foreign_onnx_twin_is_ignored(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    weights = tmp_path / "best.pt"
    shutil.copy(DEFAULT_WEIGHTS, weights)
    shutil.copy(DEFAULT_WEIGHTS.with_suffix(".onnx"), tmp_path / "best.onnx")
    assert Detector.load(weights, "cpu").backend == "onnx"  # a byte-identical copy is the same checkpoint
    model = onnx.load(str(tmp_path / "best.onnx"))
    entry = next(p for p in model.metadata_props if p.key == "checkpoint_sha256")
    entry.value = "0" * 64
    onnx.save(model, str(tmp_path / "best.onnx"))
    with caplog.at_level(logging.DEBUG, logger="detector.inference"):
        det = Detector.load(weights, "cpu")
    assert det.backend == "torch" and "exported from another checkpoint" in caplog.text
    with pytest.raises(DetectorError, match="exported from another checkpoint"):
        Detector.load(weights, "cpu", backend="onnx")
    (tmp_path / "best.onnx").write_bytes(b"nonsense")
    assert Detector.load(weights, "cpu").backend == "torch"
    (tmp_path / "best.onnx").unlink()
    assert Detector.load(weights, "cpu").backend == "torch"
    with pytest.raises(DetectorError, match="backend 'gpu'"):
        Detector.load(weights, "cpu", backend="gpu")
