from __future__ import annotations

import dataclasses

import pytest
import torch

from detector.config import DetectorError, ModelConfig
from detector.model import STRIDES, DecodedNet, YoloNet, check_input_size, count_parameters, fuse_batchnorm


def test_default_model_is_small_and_outputs_all_anchors() -> None:
    torch.manual_seed(0)
    net = YoloNet(ModelConfig(), num_classes=2).eval()
    assert count_parameters(net) <= 2_000_000
    x = torch.rand(2, 3, 96, 128)
    raw = net(x)
    n = sum((96 // s) * (128 // s) for s in STRIDES)
    assert raw.shape == (2, n, 4 * 16 + 2)
    points, stride = net.anchors(96, 128)
    boxes, scores = net.decode(raw, points, stride)
    assert boxes.shape == (2, n, 4) and scores.shape == (2, n, 2)
    assert (scores >= 0).all() and (scores <= 1).all()
    assert (boxes[..., 2:] >= boxes[..., :2]).all()


def test_initial_class_scores_follow_the_prior() -> None:
    net = YoloNet(ModelConfig(), num_classes=2).eval()
    with torch.no_grad():
        _, scores = DecodedNet(net, 480, 640)(torch.rand(1, 3, 480, 640))
    # bias = logit(5 / (2 * cells)): far below any detection threshold at the start
    assert float(scores.max()) < 0.05


def test_fused_batchnorm_gives_the_same_outputs() -> None:
    torch.manual_seed(0)
    net = YoloNet(ModelConfig(), num_classes=2)
    with torch.no_grad():  # non-trivial BN statistics
        for m in net.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
    net.eval()
    x = torch.rand(1, 3, 64, 96)
    with torch.no_grad():
        ref = net(x)
        fused = fuse_batchnorm(net)(x)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())
    torch.testing.assert_close(fused, ref, rtol=1e-4, atol=1e-4)


def test_bad_configs_and_sizes_are_rejected() -> None:
    with pytest.raises(DetectorError, match="widths"):
        YoloNet(dataclasses.replace(ModelConfig(), widths=(16, 32, 48)), 2)  # type: ignore[arg-type]
    with pytest.raises(DetectorError, match="reg_max"):
        YoloNet(dataclasses.replace(ModelConfig(), reg_max=1), 2)
    with pytest.raises(DetectorError, match="num_classes"):
        YoloNet(ModelConfig(), 0)
    with pytest.raises(DetectorError, match="multiples of 32"):
        check_input_size(640, 470)
    check_input_size(640, 480)
