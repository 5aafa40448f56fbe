"""The detector path: a real (untrained) network checkpoint through ``--weights``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dataset import read_split
from pose.cli import main
from pose.pipeline import detector_detections, load_detector


@pytest.fixture(scope="module")
def untrained_weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint of the detector's network with seeded random weights and a low score threshold."""
    pytest.importorskip("detector", reason="the detector package is not importable")
    import torch

    from dataset import Category
    from detector.checkpoint import atomic_torch_save, make_checkpoint
    from detector.config import ModelConfig, PostprocessConfig
    from detector.model import YoloNet

    torch.manual_seed(0)
    net = YoloNet(ModelConfig(), 2)
    cats = (Category(1, "clamp_on_rail"), Category(2, "clamp_off_rail"))
    ckpt = make_checkpoint(net, net.state_dict(), cats, (640, 480), PostprocessConfig(conf=1e-6, max_det=8))
    path = tmp_path_factory.mktemp("det") / "untrained.pt"
    atomic_torch_save(path, ckpt)
    return path


def test_detector_boxes_reach_the_estimator(untrained_weights: Path, rendered: Path, tmp_path: Path) -> None:
    det = load_detector(untrained_weights)
    frame = read_split(rendered, "test").images[0]
    dets = detector_detections(det, frame.rgb())
    assert dets and all(d.bbox_xyxy.shape == (4,) and d.category_id in (1, 2) for d in dets)
    out = tmp_path / "e.json"
    argv = ["eval", "--data", str(rendered), "--weights", str(untrained_weights), "--gt-boxes", "--gt-camera"]
    assert main([*argv, "--method", "robust", "--json", str(out), "--limit", "1", "--no-progress"]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["boxes"] for r in rows] == ["truth", "detector"]
    d = rows[1]
    assert d["detections"] == len(dets) and d["truths"] == len(frame.annotations)
    # every detector box either matched a clamp, matched none, or was skipped with a reason
    assert d["n"] + d["skipped"] <= d["detections"] and d["unmatched_detections"] <= d["detections"]
    assert np.isfinite(rows[0]["position_mm"]["median"])
