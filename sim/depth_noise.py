"""Depth-sensor noise model applied to rendered metric depth.

``kinect`` imitates a structured-light / time-of-flight RGB-D camera:

- axial noise with a range-dependent standard deviation
  ``sigma_z(z) = 1.2 mm + 1.9 mm * (z - 0.4 m)^2 / m^2`` (Nguyen, Izadi and
  Lovell 2012, Kinect axial noise model), plus a lateral jitter of the sample
  position (``sigma = 0.5`` px, which smears depth edges);
- missing readings at depth discontinuities (neighbour jump > 2 cm; each such
  pixel is lost with probability 0.7), random dropout of 0.2 % of the pixels,
  and nothing closer than 0.25 m or beyond 3.5 m;
- quantisation to the 1 mm steps of the uint16 depth files.

Labels never see this: they come from the noise-free render.
"""

from __future__ import annotations

import cv2
import numpy as np

MODELS = ("none", "kinect")


def axial_sigma(z: np.ndarray) -> np.ndarray:
    """Standard deviation (m) of the axial depth noise at depth ``z`` (m)."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def apply_depth_noise(depth: np.ndarray, model: str, rng: np.random.Generator) -> np.ndarray:
    """Noisy copy of a metric depth image (H, W) float32 m; 0 stays 'no reading'."""
    if model == "none":
        return depth.copy()
    if model != "kinect":
        raise ValueError(f"unknown depth noise model {model!r}; expected one of {MODELS}")
    h, w = depth.shape
    valid = depth > 0
    # lateral jitter: resample depth at positions displaced by ~0.5 px (nearest, so no mixed depths)
    mx, my = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    mx += rng.normal(0.0, 0.5, (h, w)).astype(np.float32)
    my += rng.normal(0.0, 0.5, (h, w)).astype(np.float32)
    out = cv2.remap(depth, mx, my, interpolation=cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    valid = out > 0
    out = out + rng.normal(0.0, 1.0, (h, w)).astype(np.float32) * axial_sigma(out).astype(np.float32)
    # depth discontinuities: largest jump to a 4-neighbour
    pad = np.pad(depth, 1, mode="edge")
    jump = np.max(
        np.abs(np.stack([pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]]) - depth[None]), axis=0
    )
    lost = (jump > 0.02) & (rng.random((h, w)) < 0.7)
    lost |= rng.random((h, w)) < 0.002
    lost |= (out < 0.25) | (out > 3.5)
    out[~valid | lost] = 0.0
    return (np.round(out * 1000.0) / 1000.0).astype(np.float32)
