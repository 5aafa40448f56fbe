"""Shared fixtures: one small real SAPIEN-rendered dataset and a synthetic camera."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datagen.config import GenConfig
from datagen.generate import generate
from geometry.camera import intrinsics_from_fov, look_at
from sim.sampling import SceneConfig

RENDERED = GenConfig(
    scenes=3,
    views=3,
    seed=11,  # no development or benchmark data uses this seed
    splits=(0.0, 0.0, 1.0),
    depth_noise="none",
    scene=SceneConfig(min_clamps=4, max_clamps=7),
)


@pytest.fixture(scope="session")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3-scene, 9-image test split rendered with SAPIEN (noise-free depth, 640x480)."""
    out = tmp_path_factory.mktemp("pose_ds") / "rendered"
    generate(RENDERED, out, workers=1)
    return out


@pytest.fixture()
def camera() -> tuple[np.ndarray, np.ndarray]:
    """K (3, 3) of a 640x480 camera with 45 deg vertical field of view and T_base_camera (4, 4) looking at the table."""
    return intrinsics_from_fov(640, 480, 45.0), look_at((0.2, 0.45, 0.55), (0.5, 0.05, 0.0))
