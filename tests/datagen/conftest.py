"""A small real dataset, rendered once per test session and shared by the datagen tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from datagen.config import GenConfig
from datagen.generate import generate
from sim.sampling import SceneConfig, ViewConfig
from sim.workcell import CameraModel

SMALL = GenConfig(
    scenes=4,
    views=3,
    seed=3,
    splits=(0.5, 0.25, 0.25),
    scene=SceneConfig(min_clamps=3, max_clamps=6),
    view=ViewConfig(camera=CameraModel(width=320, height=240)),
)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "small"
    generate(SMALL, out, workers=1)
    return out
