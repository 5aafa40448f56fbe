from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from dataset import Category
from detector.checkpoint import load_checkpoint, make_checkpoint, net_from_checkpoint
from detector.config import DetectorError, ModelConfig, PostprocessConfig
from detector.export import export_onnx, onnx_session
from detector.model import DecodedNet, YoloNet


def check_parity(weights: Path, out: Path, imgsz: tuple[int, int]) -> float:
    """Independent check: onnxruntime vs the unfused PyTorch network on a batch of 3 new inputs."""
    report = export_onnx(weights, out, imgsz)
    assert report["max_abs_diff_boxes"] <= 1e-4 and report["max_abs_diff_scores"] <= 1e-4
    net = net_from_checkpoint(load_checkpoint(weights), str(weights)).eval()
    # the graph takes the letterboxed uint8 canvas (B, H, W, 3); PyTorch gets it as floats (B, 3, H, W) / 255
    images = np.random.default_rng(3).integers(0, 256, (3, imgsz[1], imgsz[0], 3), dtype=np.uint8)
    x = torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255.0
    with torch.no_grad():
        ref_boxes, ref_scores = DecodedNet(net, imgsz[1], imgsz[0], normalized=True)(x)
    boxes, scores = onnx_session(str(out)).run(None, {"images": images})
    assert boxes.shape == (3, ref_boxes.shape[1], 4) and scores.shape == (3, ref_boxes.shape[1], 2)
    diff = max(np.abs(boxes - ref_boxes.numpy()).max(), np.abs(scores - ref_scores.numpy()).max())
    assert diff <= 1e-4
    return float(diff)


def test_onnx_matches_pytorch_and_carries_the_class_list(tmp_path: Path) -> None:
    torch.manual_seed(0)
    net = YoloNet(ModelConfig(), 2)
    cats = (Category(3, "clamp_on_rail"), Category(7, "clamp_off_rail"))
    torch.save(make_checkpoint(net, net.state_dict(), cats, (128, 96), PostprocessConfig()), tmp_path / "w.pt")
    check_parity(tmp_path / "w.pt", tmp_path / "m.onnx", (128, 96))
    meta = {p.key: p.value for p in onnx.load(str(tmp_path / "m.onnx")).metadata_props}
    assert json.loads(meta["categories"]) == [{"id": 3, "name": "clamp_on_rail"}, {"id": 7, "name": "clamp_off_rail"}]
    assert json.loads(meta["imgsz"]) == [128, 96]
    assert meta["input"] == "uint8 NHWC RGB"
    assert meta["checkpoint_sha256"] == hashlib.sha256((tmp_path / "w.pt").read_bytes()).hexdigest()
    with pytest.raises(DetectorError, match="multiples of 32"):
        export_onnx(tmp_path / "w.pt", tmp_path / "bad.onnx", (100, 96))
    assert not (tmp_path / "bad.onnx").exists()


@pytest.mark.slow
def test_trained_weights_export_within_tolerance_at_640x480(overfit_run: dict, tmp_path: Path) -> None:
    check_parity(overfit_run["run"] / "best.pt", tmp_path / "m.onnx", (640, 480))


@pytest.mark.slow
def test_detector_api_gives_the_same_detections_from_onnx(overfit_run: dict, tmp_path: Path) -> None:
    from common.images import read_rgb
    from detector.__main__ import main
    from detector.inference import Detector

    weights = overfit_run["run"] / "best.pt"
    assert main(["export", "--weights", str(weights), "--out", str(tmp_path / "m.onnx")]) == 0
    pt, ox = Detector.load(weights, "cpu"), Detector.load(tmp_path / "m.onnx")
    assert ox.categories == pt.categories and ox.imgsz == pt.imgsz and ox.post == pt.post
    for path in sorted((overfit_run["data"] / "images" / "train").glob("*.png"))[:3]:
        image = read_rgb(path)
        a, b = pt.detect(image), ox.detect(image)
        assert len(a) == len(b) > 0
        for (box_a, score_a, id_a), (box_b, score_b, id_b) in zip(a, b):
            np.testing.assert_allclose(box_a, box_b, atol=1e-3)
            assert abs(score_a - score_b) < 1e-4 and id_a == id_b
    with pytest.raises(DetectorError, match="not a readable ONNX"):
        (tmp_path / "bad.onnx").write_bytes(b"nonsense")
        Detector.load(tmp_path / "bad.onnx")
