"""Image files: PNG encoding, atomic PNG writes, RGB and depth reading.

Convention: colour images are RGB uint8 (H, W, 3) everywhere in the toolkit;
OpenCV's BGR stays inside this module.  Depth PNGs are uint16 millimetres
(0 = no reading), as the dataset contract says.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
from numpy.typing import NDArray

from common.errors import InputError
from common.files import write_bytes_atomic


class UnreadableImage(InputError):
    """A file that is missing, unreadable or not an image of the expected kind."""


def encode_png(image: np.ndarray, compression: int = 3) -> bytes:
    """PNG bytes of an RGB uint8 (H, W, 3) or a uint16 / uint8 (H, W) image."""
    img = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, compression])
    if not ok:
        raise ValueError(f"cannot encode an image of shape {image.shape} and dtype {image.dtype} as PNG")
    return buf.tobytes()


def write_png_atomic(path: str | os.PathLike[str], image: np.ndarray, compression: int = 3) -> None:
    """Write an RGB uint8 (H, W, 3) or a uint16 (H, W) image as PNG atomically."""
    write_bytes_atomic(path, encode_png(image, compression))


def _decode(path: str | os.PathLike[str], flags: int) -> np.ndarray | None:
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError:
        return None
    return None if data.size == 0 else cv2.imdecode(data, flags)


def read_rgb(path: str | os.PathLike[str]) -> NDArray[np.uint8]:
    """RGB uint8 (H, W, 3) from an image file (grey becomes 3 channels, alpha is dropped, 16-bit scaled to 8).

    Raises
    ------
    UnreadableImage
        The file is missing, unreadable or not an image.
    """
    bgr = _decode(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise UnreadableImage(f"cannot read image {path}: missing, unreadable or not an image")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def read_depth_png(path: str | os.PathLike[str], scale: float = 0.001) -> NDArray[np.float32]:
    """Metric depth (H, W) float32 in metres from a uint16 PNG (0 = no reading); UnreadableImage otherwise."""
    img = _decode(path, cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise UnreadableImage(f"cannot read a uint16 depth PNG from {path}")
    return img.astype(np.float32) * scale
