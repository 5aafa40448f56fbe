"""Atomic file writing: a reader never sees a half-written file.

Every file is written to a temporary name in the same folder and moved into
place with ``os.replace`` (atomic on POSIX).  Temporary names start with
``.tmp-`` so that an interrupted run's leftovers can be found and removed.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

TMP_PREFIX = ".tmp-"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _tmp_path(path: Path, suffix: str) -> Path:
    fd, name = tempfile.mkstemp(prefix=TMP_PREFIX + path.name + ".", suffix=suffix, dir=path.parent)
    # mkstemp creates 0600 files; give the final file the permissions a plain open() would
    os.fchmod(fd, 0o666 & ~_umask())
    os.close(fd)
    return Path(name)


def write_json_atomic(path: Path, data: Any, indent: int | None = None) -> None:
    """Write ``data`` as JSON to ``path`` atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_path(path, ".json")
    try:
        with open(tmp, "w") as f:
            json.dump(data, f, indent=indent)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def encode_png(image: np.ndarray, compression: int = 3) -> bytes:
    """PNG bytes of an RGB uint8 (H, W, 3) or a uint16 / uint8 (H, W) image."""
    img = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, compression])
    if not ok:
        raise ValueError(f"cannot encode an image of shape {image.shape} and dtype {image.dtype} as PNG")
    return buf.tobytes()


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_path(path, path.suffix)
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_png_atomic(path: Path, image: np.ndarray, compression: int = 3) -> None:
    """Write an RGB uint8 (H, W, 3) or a uint16 (H, W) image as PNG atomically."""
    write_bytes_atomic(path, encode_png(image, compression))


def remove_stale_temporaries(root: Path) -> int:
    """Delete leftovers of interrupted atomic writes under ``root``; returns how many."""
    n = 0
    for p in root.rglob(TMP_PREFIX + "*"):
        p.unlink(missing_ok=True)
        n += 1
    return n


def read_rgb(path: Path) -> np.ndarray:
    """RGB uint8 (H, W, 3) from an image file; ValueError if unreadable."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"cannot read image {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_depth_png(path: Path, scale: float = 0.001) -> np.ndarray:
    """Metric depth (H, W) float32 in metres from a uint16 PNG (0 = no reading)."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise ValueError(f"cannot read a uint16 depth PNG from {path}")
    return img.astype(np.float32) * scale


def read_split(data_dir: Path, split: str) -> tuple[dict[str, Any], dict[int, list[dict[str, Any]]]]:
    """A split's COCO file and its annotations grouped by image id; FileNotFoundError names a missing split."""
    ann_path = data_dir / "annotations" / f"{split}.json"
    if not ann_path.exists():
        raise FileNotFoundError(f"no split {split!r} in {data_dir} (missing {ann_path})")
    coco = json.loads(ann_path.read_text())
    by_image: dict[int, list[dict[str, Any]]] = {}
    for a in coco["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    return coco, by_image
