"""Image files: RGB and depth PNGs round trip exactly, unreadable files are one clear error."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from common.images import UnreadableImage, read_depth_png, read_rgb, write_png_atomic


def test_rgb_and_depth_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, (7, 9, 3), dtype=np.uint8)
    rgb[0, 0] = (255, 0, 0)  # red stays red: no BGR swap leaks out
    write_png_atomic(tmp_path / "c.png", rgb)
    back = read_rgb(tmp_path / "c.png")
    np.testing.assert_array_equal(back, rgb)
    assert tuple(back[0, 0]) == (255, 0, 0)
    mm = rng.integers(0, 5000, (7, 9), dtype=np.uint16)
    write_png_atomic(tmp_path / "d.png", mm)
    np.testing.assert_array_equal(read_depth_png(tmp_path / "d.png"), mm.astype(np.float32) * 0.001)
    grey = rng.integers(0, 256, (4, 5), dtype=np.uint8)
    write_png_atomic(tmp_path / "g.png", grey)
    np.testing.assert_array_equal(read_rgb(tmp_path / "g.png"), np.repeat(grey[..., None], 3, axis=2))


def test_unreadable_files(tmp_path: Path) -> None:
    (tmp_path / "empty.png").write_bytes(b"")
    (tmp_path / "text.png").write_text("not an image")
    for name in ("missing.png", "empty.png", "text.png"):
        with pytest.raises(UnreadableImage, match=f"cannot read image .*{name}"):
            read_rgb(tmp_path / name)
    write_png_atomic(tmp_path / "rgb.png", np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(UnreadableImage, match="uint16 depth PNG"):
        read_depth_png(tmp_path / "rgb.png")


def test_read_rgb_converts_rgba_and_16_bit(tmp_path: Path) -> None:
    bgra = np.zeros((10, 12, 4), np.uint8)
    bgra[..., 2] = 200  # red in OpenCV's BGR order
    bgra[..., 3] = 255
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    out = read_rgb(tmp_path / "a.png")
    assert out.shape == (10, 12, 3) and (out[..., 0] == 200).all() and (out[..., 1:] == 0).all()
    cv2.imwrite(str(tmp_path / "w.png"), np.full((10, 12), 40000, np.uint16))
    out = read_rgb(tmp_path / "w.png")
    assert out.dtype == np.uint8 and out.shape == (10, 12, 3) and (out == 40000 >> 8).all()
