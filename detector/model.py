"""The network: an RGB tensor in, raw per-anchor predictions out (no files, no data format).

Layout (YOLOv8 family, written here from the papers' descriptions)::

    image (B, 3, H, W) in [0, 1]
      backbone: stem s2 -> [conv s2 + CSP] at strides 4, 8, 16, 32 -> SPPF       C3, C4, C5
      neck (PAN): top-down  up(C5)+C4 -> N4,  up(N4)+C3 -> P3
                  bottom-up down(P3)+N4 -> P4, down(P4)+C5 -> P5
      head: per level, a box branch (4 * reg_max DFL logits) and a class branch (num_classes logits)
    raw (B, N, 4 * reg_max + num_classes), N anchors of strides 8, 16, 32, finest first

CSP block = cross-stage partial block in its C2f form (Wang et al. 2020, YOLOv8):
half of the channels bypass a chain of residual bottlenecks and every
intermediate output is concatenated before a 1x1 fusion.  The head's
branches use depthwise-separable 3x3 convolutions: at stride 8 a 640x480
image has 4800 cells, and full 3x3 convolutions there would cost more than
the whole backbone.
"""

from __future__ import annotations

import math
from typing import TypeVar

import torch
from torch import Tensor, nn

from detector.boxes import decode_ltrb, dfl_expectation, make_anchors
from detector.config import DetectorError, ModelConfig

ModuleT = TypeVar("ModuleT", bound=nn.Module)

STRIDES: tuple[int, int, int] = (8, 16, 32)
"""Strides of the three detection levels (P3, P4, P5) in input pixels."""


class ConvBnAct(nn.Module):
    """k x k convolution (no bias), batch norm, SiLU; ``groups=c_in`` makes it depthwise."""

    def __init__(self, c_in: int, c_out: int, k: int = 1, stride: int = 1, groups: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, k, stride, k // 2, groups=groups, bias=False)
        self.bn = nn.BatchNorm2d(c_out, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        return self.act(self.bn(self.conv(x)))


def dw_separable(c_in: int, c_out: int) -> nn.Sequential:
    """Depthwise 3x3 then pointwise 1x1: about 9 / c_out + 1 / 9 of a full 3x3's cost."""
    return nn.Sequential(ConvBnAct(c_in, c_in, 3, groups=c_in), ConvBnAct(c_in, c_out, 1))


class Bottleneck(nn.Module):
    """Two 3x3 convolutions with a residual connection: ``y = x + f(x)``."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.cv1 = ConvBnAct(c, c, 3)
        self.cv2 = ConvBnAct(c, c, 3)

    def forward(self, x: Tensor) -> Tensor:
        return x + self.cv2(self.cv1(x))


class CSPBlock(nn.Module):
    """C2f: split into two halves, run ``n`` bottlenecks on one, concatenate all, fuse with 1x1."""

    def __init__(self, c_in: int, c_out: int, n: int, shortcut: bool = True) -> None:
        super().__init__()
        self.hidden = c_out // 2
        self.cv1 = ConvBnAct(c_in, 2 * self.hidden, 1)
        self.blocks = nn.ModuleList(
            Bottleneck(self.hidden)
            if shortcut
            else nn.Sequential(ConvBnAct(self.hidden, self.hidden, 3), ConvBnAct(self.hidden, self.hidden, 3))
            for _ in range(n)
        )
        self.cv2 = ConvBnAct((2 + n) * self.hidden, c_out, 1)

    def forward(self, x: Tensor) -> Tensor:
        ys = list(self.cv1(x).split(self.hidden, dim=1))
        for block in self.blocks:
            ys.append(block(ys[-1]))
        return self.cv2(torch.cat(ys, dim=1))


class SPPF(nn.Module):
    """Spatial pyramid pooling (fast): three chained 5x5 max-pools, i.e. 5, 9, 13 px windows at stride 32."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.cv1 = ConvBnAct(c, c // 2, 1)
        self.pool = nn.MaxPool2d(5, 1, 2)
        self.cv2 = ConvBnAct(4 * (c // 2), c, 1)

    def forward(self, x: Tensor) -> Tensor:
        y0 = self.cv1(x)
        y1 = self.pool(y0)
        y2 = self.pool(y1)
        return self.cv2(torch.cat([y0, y1, y2, self.pool(y2)], dim=1))


class Backbone(nn.Module):
    """CSP backbone; returns the stride 8, 16 and 32 feature maps (C3, C4, C5)."""

    def __init__(self, widths: tuple[int, ...], depths: tuple[int, ...]) -> None:
        super().__init__()
        self.stem = ConvBnAct(3, widths[0], 3, 2)
        stages = []
        for i, n in enumerate(depths):
            layers: list[nn.Module] = [ConvBnAct(widths[i], widths[i + 1], 3, 2)]
            if n > 0:
                layers.append(CSPBlock(widths[i + 1], widths[i + 1], n))
            if i == len(depths) - 1:
                layers.append(SPPF(widths[i + 1]))
            stages.append(nn.Sequential(*layers))
        self.stages = nn.ModuleList(stages)

    def forward(self, x: Tensor) -> list[Tensor]:
        x = self.stem(x)
        outs = []
        for stage in self.stages:
            x = stage(x)
            outs.append(x)
        return outs[1:]


class Neck(nn.Module):
    """PAN: a top-down FPN pass (context from stride 32 reaches stride 8) then a bottom-up pass."""

    def __init__(self, c3: int, c4: int, c5: int, n: int) -> None:
        super().__init__()
        self.up = nn.Upsample(scale_factor=2.0, mode="nearest")
        self.td4 = CSPBlock(c5 + c4, c4, n, shortcut=False)
        self.td3 = CSPBlock(c4 + c3, c3, n, shortcut=False)
        self.down3 = ConvBnAct(c3, c3, 3, 2)
        self.bu4 = CSPBlock(c3 + c4, c4, n, shortcut=False)
        self.down4 = ConvBnAct(c4, c4, 3, 2)
        self.bu5 = CSPBlock(c4 + c5, c5, n, shortcut=False)

    def forward(self, feats: list[Tensor]) -> list[Tensor]:
        c3, c4, c5 = feats
        n4 = self.td4(torch.cat([self.up(c5), c4], dim=1))
        p3 = self.td3(torch.cat([self.up(n4), c3], dim=1))
        p4 = self.bu4(torch.cat([self.down3(p3), n4], dim=1))
        p5 = self.bu5(torch.cat([self.down4(p4), c5], dim=1))
        return [p3, p4, p5]


class Head(nn.Module):
    """Decoupled head: per level, separate box and class branches (YOLOX), no objectness."""

    def __init__(self, channels: tuple[int, ...], width: int, reg_max: int, num_classes: int) -> None:
        super().__init__()
        self.reg_max = reg_max
        self.num_classes = num_classes
        self.box = nn.ModuleList(nn.Sequential(dw_separable(c, width), dw_separable(width, width)) for c in channels)
        self.box_out = nn.ModuleList(nn.Conv2d(width, 4 * reg_max, 1) for _ in channels)
        self.cls = nn.ModuleList(nn.Sequential(dw_separable(c, width), dw_separable(width, width)) for c in channels)
        self.cls_out = nn.ModuleList(nn.Conv2d(width, num_classes, 1) for _ in channels)

    def init_bias(self, strides: tuple[int, ...], image_area: float = 640.0 * 480.0) -> None:
        """Start near the data's prior: box logits flat, class scores ~ 5 objects per class per image."""
        for box_out, cls_out, s in zip(self.box_out, self.cls_out, strides):
            assert isinstance(box_out, nn.Conv2d) and isinstance(cls_out, nn.Conv2d)
            nn.init.constant_(box_out.bias, 1.0)  # type: ignore[arg-type]
            # p = 5 / (num_classes * cells); bias = logit(p)
            p = 5.0 / (self.num_classes * image_area / s**2)
            nn.init.constant_(cls_out.bias, math.log(p / (1.0 - p)))  # type: ignore[arg-type]

    def forward(self, feats: list[Tensor]) -> Tensor:
        outs = []
        for x, box, box_out, cls, cls_out in zip(feats, self.box, self.box_out, self.cls, self.cls_out):
            y = torch.cat([box_out(box(x)), cls_out(cls(x))], dim=1)  # (B, 4R + C, H, W)
            outs.append(y.flatten(2))
        return torch.cat(outs, dim=2).permute(0, 2, 1)  # (B, N, 4R + C)


class YoloNet(nn.Module):
    """Backbone + neck + head.

    ``forward`` maps an image batch (B, 3, H, W), RGB in [0, 1], H and W
    multiples of 32, to raw predictions (B, N, 4 * reg_max + num_classes):
    per anchor, DFL logits of the four box sides, then class logits.
    :meth:`decode` turns them into boxes and scores.
    """

    def __init__(self, config: ModelConfig, num_classes: int) -> None:
        super().__init__()
        check_model_config(config)
        if num_classes < 1:
            raise DetectorError(f"num_classes must be >= 1, got {num_classes}")
        self.config = config
        self.num_classes = num_classes
        self.strides = STRIDES
        w = config.widths
        self.backbone = Backbone(w, config.depths)
        self.neck = Neck(w[2], w[3], w[4], config.neck_depth)
        self.head = Head((w[2], w[3], w[4]), config.head_width, config.reg_max, num_classes)
        self.head.init_bias(self.strides)

    def forward(self, images: Tensor) -> Tensor:
        return self.head(self.neck(self.backbone(images)))

    def anchors(self, height: int, width: int, device: torch.device | None = None) -> tuple[Tensor, Tensor]:
        """Anchor points (N, 2) and strides (N, 1) for an input of ``height`` x ``width`` pixels."""
        shapes = [(height // s, width // s) for s in self.strides]
        points, stride = make_anchors(shapes, self.strides)
        return points.to(device), stride.to(device)

    def decode(self, raw: Tensor, points: Tensor, stride: Tensor) -> tuple[Tensor, Tensor]:
        """Boxes xyxy (B, N, 4) in input pixels and class probabilities (B, N, C) from raw predictions."""
        r = self.config.reg_max
        dist = dfl_expectation(raw[..., : 4 * r], r)
        return decode_ltrb(dist, points, stride), raw[..., 4 * r :].sigmoid()


class DecodedNet(nn.Module):
    """``YoloNet`` followed by its decoding at a fixed input size: the exported and benchmarked graph.

    Returns boxes xyxy (B, N, 4), in input pixels or, with ``normalized``, in
    units of the input width and height (``x / W``, ``y / H``), and class
    probabilities (B, N, C).
    """

    points: Tensor
    stride: Tensor
    scale: Tensor

    def __init__(self, net: YoloNet, height: int, width: int, normalized: bool = False) -> None:
        super().__init__()
        self.net = net
        points, stride = net.anchors(height, width)
        self.register_buffer("points", points, persistent=False)
        self.register_buffer("stride", stride, persistent=False)
        scale = torch.tensor([width, height, width, height], dtype=torch.float32) if normalized else torch.ones(4)
        self.register_buffer("scale", scale, persistent=False)

    def forward(self, images: Tensor) -> tuple[Tensor, Tensor]:
        boxes, scores = self.net.decode(self.net(images), self.points, self.stride)
        return boxes / self.scale, scores


def check_model_config(config: ModelConfig) -> None:
    """Raise ``DetectorError`` if the widths, depths or bins cannot build a network."""
    if len(config.widths) != 5 or min(config.widths) < 2 or any(c % 2 for c in config.widths):
        raise DetectorError(f"model.widths: expected 5 even channel counts >= 2, got {config.widths}")
    if len(config.depths) != 4 or min(config.depths) < 0:
        raise DetectorError(f"model.depths: expected 4 counts >= 0, got {config.depths}")
    if config.neck_depth < 1 or config.head_width < 1:
        raise DetectorError(
            f"model.neck_depth and head_width must be >= 1, got {config.neck_depth}, {config.head_width}"
        )
    if config.reg_max < 2:
        raise DetectorError(f"model.reg_max must be >= 2, got {config.reg_max}")


def check_input_size(width: int, height: int) -> None:
    """The input must split evenly into stride-32 cells."""
    s = max(STRIDES)
    if width % s or height % s or width <= 0 or height <= 0:
        raise DetectorError(f"input size {width}x{height}: width and height must be positive multiples of {s}")


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def fuse_batchnorm(model: ModuleT) -> ModuleT:
    """Fold every ``ConvBnAct``'s batch norm into its convolution, in place (eval-mode inference only).

    ``w' = w * g / sqrt(var + eps)``, ``b' = beta - mean * g / sqrt(var + eps)``.
    """
    for m in model.modules():
        if isinstance(m, ConvBnAct) and isinstance(m.bn, nn.BatchNorm2d):
            m.conv = torch.nn.utils.fusion.fuse_conv_bn_eval(m.conv.eval(), m.bn.eval())
            m.bn = nn.Identity()  # type: ignore[assignment]
    return model
