"""Checkpoint files: what they hold, atomic writing, and checked loading.

A checkpoint is a ``torch.save`` dict of plain types and tensors (loadable with
``weights_only=True``)::

    format        "tidybot-detector/1"
    model_config  ModelConfig as a dict: rebuilds the network
    categories    [{"id", "name"}, ...] in class-index order: the class list the weights predict
    imgsz         [width, height] the network was trained at
    weights       state dict used for inference (the EMA weights)
    post          PostprocessConfig as a dict
    metrics       validation metrics of these weights ({} if none)
    run           configs, data folder and arguments of the training run
    state         (last.pt only) model, EMA, optimiser, epoch, iteration ...: what resume needs

``best.pt`` holds everything but ``state`` (a few MB); ``last.pt`` holds all.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch

from common.files import atomic_write
from dataset import Category
from detector.config import DetectorError, ModelConfig, PostprocessConfig, config_from_dict
from detector.model import YoloNet

FORMAT = "tidybot-detector/1"
ONNX_INPUT = "uint8 NHWC RGB"
"""``input`` metadata of the ONNX models ``detector.export`` writes: the letterboxed canvas (B, H, W, 3) as it is.

Older exports carry no ``input`` key and take float32 (B, 3, H, W) in [0, 1]."""


def atomic_torch_save(path: Path, obj: Any) -> None:
    """``torch.save`` through :func:`common.files.atomic_write`: a kill never leaves half a checkpoint."""
    with atomic_write(path) as f:
        torch.save(obj, f)


def make_checkpoint(
    net: YoloNet,
    weights: dict[str, torch.Tensor],
    categories: tuple[Category, ...],
    imgsz: tuple[int, int],
    post: PostprocessConfig,
    metrics: dict[str, Any] | None = None,
    run: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The inference part of a checkpoint (see the module docstring)."""
    return {
        "format": FORMAT,
        "model_config": asdict(net.config),
        "categories": [{"id": c.id, "name": c.name} for c in categories],
        "imgsz": list(imgsz),
        "weights": {k: v.detach().cpu().clone() for k, v in weights.items()},
        "post": asdict(post),
        "metrics": metrics or {},
        "run": run or {},
    }


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint and check its format; ``DetectorError`` if it is not one of ours."""
    path = Path(path)
    if not path.is_file():
        raise DetectorError(f"weights file {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a foreign pickle, a truncated file, a text file ...
        lines = [ln.strip() for ln in str(exc).splitlines()]
        foreign = next((ln for ln in lines if "Unsupported global" in ln), "")
        why = f"it pickles classes of another program: {foreign[:160]}" if foreign else f"{type(exc).__name__}"
        raise DetectorError(f"{path} is not a readable {FORMAT} checkpoint ({why})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        got = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise DetectorError(f"{path} is not a {FORMAT} checkpoint (format: {got!r})")
    for key in ("model_config", "categories", "imgsz", "weights", "post"):
        if key not in ckpt:
            raise DetectorError(f"{path}: checkpoint lacks {key!r}")
    return ckpt


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes: what an exported ONNX model records of the checkpoint it came from."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def categories_of(ckpt: dict[str, Any]) -> tuple[Category, ...]:
    return tuple(Category(int(c["id"]), str(c["name"])) for c in ckpt["categories"])


def check_state_dict(net: torch.nn.Module, weights: dict[str, torch.Tensor], source: str) -> None:
    """Raise ``DetectorError`` naming the first tensors whose names or shapes differ from ``net``'s."""
    expected = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    got = {k: tuple(v.shape) for k, v in weights.items()}
    missing = sorted(set(expected) - set(got))
    extra = sorted(set(got) - set(expected))
    shapes = [k for k in expected if k in got and expected[k] != got[k]]
    if missing or extra or shapes:
        parts = []
        if shapes:
            k = shapes[0]
            parts.append(f"{len(shapes)} tensors differ in shape (first {k}: {got[k]} vs {expected[k]})")
        if missing:
            parts.append(f"{len(missing)} tensors missing (first {missing[0]})")
        if extra:
            parts.append(f"{len(extra)} unexpected tensors (first {extra[0]})")
        raise DetectorError(f"{source}: weights do not fit the architecture they declare: {'; '.join(parts)}")


def net_from_checkpoint(ckpt: dict[str, Any], source: str) -> YoloNet:
    """Rebuild the network the checkpoint declares and load its weights, checking both."""
    config = config_from_dict(ModelConfig, ckpt["model_config"])
    categories = categories_of(ckpt)
    net = YoloNet(config, len(categories))
    check_state_dict(net, ckpt["weights"], source)
    net.load_state_dict(ckpt["weights"])
    return net


def post_of(ckpt: dict[str, Any]) -> PostprocessConfig:
    return config_from_dict(PostprocessConfig, ckpt["post"])  # type: ignore[no-any-return]
