"""Configuration: one small frozen dataclass per component, with the defaults and why.

Every field can be overridden from the CLI as ``--set section.field=value`` (for
example ``--set model.head_width=48 --set augment.mosaic=0.5``); the common
training knobs also have their own flags (``--epochs``, ``--imgsz``, ...).
Checkpoints store all sections as plain dicts, so a loader can rebuild the
network and check that weights and class list fit together.

Defaults are tuned for the clamp data set (640x480 renders, clamps of about
15-30 px) and for training on a 2-core CPU in hours: a few thousand images,
batch 16, about 60 epochs (shorter runs get a smaller batch, see ``TrainConfig.batch``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
from typing import Any

from common.errors import InputError


class DetectorError(InputError):
    """Bad input (files, arguments, weights): the CLI prints it as one line and exits with status 2."""


@dataclass(frozen=True)
class ModelConfig:
    """Network shape.  Changing any field changes the architecture (and the weights it accepts)."""

    # channels at strides 2, 4, 8, 16, 32; small because a 2-core CPU must run a 640x480 image in < 25 ms
    widths: tuple[int, int, int, int, int] = (16, 32, 48, 96, 160)
    # CSP bottlenecks per backbone stage at strides 4, 8, 16, 32 (most depth at stride 8, where clamps live)
    depths: tuple[int, int, int, int] = (1, 2, 2, 1)
    # CSP bottlenecks in each neck block
    neck_depth: int = 1
    # hidden channels of each head branch (box and class), per level
    head_width: int = 48
    # DFL bins per box side: distances 0 .. reg_max - 1 strides (15 * 8 = 120 px per side at stride 8)
    reg_max: int = 16


@dataclass(frozen=True)
class AugmentConfig:
    """Training-time augmentation (validation only letterboxes)."""

    mosaic: float = 1.0  # probability of a 4-image mosaic per sample
    close_mosaic: int = 5  # last epochs trained without mosaic, on whole letterboxed scenes
    scale: float = 0.35  # random zoom in [1 - scale, 1 + scale]; small so clamps stay 10-40 px
    translate: float = 0.1  # random shift, fraction of the input size
    fliplr: float = 0.5  # horizontal flip probability (clamps and rails are left-right symmetric)
    flipud: float = 0.0  # off: views look down at a table, up/down is not symmetric
    hsv_h: float = 0.015  # hue gain (fraction of the hue circle)
    hsv_s: float = 0.6  # saturation gain
    hsv_v: float = 0.35  # value (brightness) gain; lights vary in intensity and colour
    min_box_px: float = 3.0  # boxes narrower or lower than this after cropping are dropped
    min_box_kept: float = 0.25  # boxes keeping less than this fraction of their area after cropping are dropped


@dataclass(frozen=True)
class LossConfig:
    """Task-aligned assignment and loss weights (YOLOv8's published values, TOOD's assigner)."""

    topk: int = 10  # candidate anchors per object kept by the alignment metric
    alpha: float = 0.5  # t = s^alpha * u^beta: weight of the class score in the alignment metric
    beta: float = 6.0  # ... and of the IoU; a high beta favours well-localised anchors
    box: float = 7.5  # gain of the CIoU loss
    cls: float = 0.5  # gain of the BCE class loss
    dfl: float = 1.5  # gain of the distribution focal loss on box sides


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation and bookkeeping of a training run."""

    epochs: int = 60  # a few thousand images x 60 epochs is a few hours on 2 cores
    batch: int = 0  # global batch, split evenly over torchrun processes; 0: picked by detector.train.auto_batch
    imgsz: tuple[int, int] = (640, 480)  # network input (width, height): the renders' native size, no downscaling
    lr: float = 0.002  # AdamW peak learning rate (short schedules converge faster with AdamW than SGD)
    lr_final: float = 0.05  # cosine decays to lr * lr_final
    weight_decay: float = 0.0005  # on conv weights only, not on BN or biases
    warmup_epochs: float = 2.0  # linear warm-up length (at least warmup_min_iters iterations)
    warmup_min_iters: int = 100
    ema_decay: float = 0.9999  # EMA decay d * (1 - exp(-updates / ema_tau))
    ema_tau: float = 1000.0  # iterations until the EMA averages over its full horizon
    grad_clip: float = 10.0  # max gradient norm
    workers: int = 2  # data loader processes (results do not depend on it)
    seed: int = 0
    val_every: int = 1  # validate every N epochs (and always after the last)
    bn_calib_images: int = 64  # training images that re-estimate the EMA weights' BN statistics before validation
    save_every_iters: int = 100  # mid-epoch checkpoint interval (~5 min on 2 cores), so a killed run loses little
    stop_after_iters: int = 0  # if > 0, stop cleanly after this many iterations in this call (resume continues)
    threads: int = 0  # torch CPU threads; 0 = all cores of this machine


@dataclass(frozen=True)
class PostprocessConfig:
    """Score threshold and non-maximum suppression."""

    conf: float = 0.25  # minimum class score kept by detect() and image prediction
    eval_conf: float = 0.001  # threshold used for COCO evaluation and split prediction (AP needs the whole curve)
    iou: float = 0.6  # NMS IoU threshold, per class
    max_det: int = 100  # detections per image (COCO's maxDets)
    pre_nms: int = 1000  # highest-scoring candidates fed to NMS


SECTIONS: dict[str, type] = {
    "model": ModelConfig,
    "augment": AugmentConfig,
    "loss": LossConfig,
    "train": TrainConfig,
    "post": PostprocessConfig,
}


def parse_value(text: str, default: Any) -> Any:
    """Parse ``text`` into the type of ``default`` (int, float, bool or a tuple of them)."""
    if isinstance(default, bool):
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise DetectorError(f"expected true or false, got {text!r}")
    if isinstance(default, tuple):
        parts = [p for p in text.replace("x", ",").split(",") if p.strip()]
        if len(parts) != len(default):
            raise DetectorError(f"expected {len(default)} comma-separated values, got {text!r}")
        return tuple(parse_value(p.strip(), d) for p, d in zip(parts, default))
    try:
        return type(default)(text)
    except ValueError:
        raise DetectorError(f"expected a {type(default).__name__}, got {text!r}") from None


def with_overrides(config: Any, values: dict[str, str]) -> Any:
    """Copy of a config dataclass with fields replaced by parsed ``values`` ({field: text})."""
    names = {f.name for f in fields(config)}
    changes = {}
    for key, text in values.items():
        if key not in names:
            raise DetectorError(
                f"unknown setting {key!r} for {type(config).__name__}; known: {', '.join(sorted(names))}"
            )
        try:
            changes[key] = parse_value(text, getattr(config, key))
        except DetectorError as exc:
            raise DetectorError(f"setting {key}: {exc}") from None
    return dataclasses.replace(config, **changes)


def parse_set_options(options: list[str]) -> dict[str, dict[str, str]]:
    """``["model.reg_max=8", ...]`` -> ``{"model": {"reg_max": "8"}}``, checking section names."""
    out: dict[str, dict[str, str]] = {}
    for opt in options:
        key, sep, value = opt.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot or not name:
            raise DetectorError(f"--set expects section.field=value, got {opt!r}")
        if section not in SECTIONS:
            raise DetectorError(f"--set {opt!r}: unknown section {section!r}; known: {', '.join(SECTIONS)}")
        out.setdefault(section, {})[name] = value
    return out


def config_from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Rebuild a config dataclass from its ``asdict`` form (lists back to tuples); unknown keys are an error."""
    names = {f.name: f for f in fields(cls)}
    unknown = set(data) - set(names)
    if unknown:
        raise DetectorError(f"{cls.__name__}: unknown fields {sorted(unknown)} (weights from another version?)")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**kwargs)
