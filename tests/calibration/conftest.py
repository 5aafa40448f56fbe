"""One small real SAPIEN capture, rendered once per test session and shared by the calibration tests.

SAPIEN's first frame costs seconds per process (shader compilation), so every
test that needs rendered images uses :func:`sim_capture`; tests that only
need geometry build synthetic pose pairs with seeded generators instead.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from calibration.capture import Capture, CaptureConfig, simulate, write_capture
from calibration.render import CaptureScene, RenderConfig

N_POSES = 8
SEED = 5


@dataclass
class SimCapture:
    """A rendered capture on disk and in memory, with its scene for extra renders."""

    config: CaptureConfig
    capture: Capture
    scene: CaptureScene
    out: Path  # directory written by write_capture

    @property
    def ground_truth(self) -> dict:
        return json.loads((self.out / "ground_truth.json").read_text())

    @property
    def T_base_camera(self) -> np.ndarray:
        return np.asarray(self.ground_truth["T_base_camera"])


@pytest.fixture(scope="session")
def sim_capture(tmp_path_factory: pytest.TempPathFactory) -> SimCapture:
    # supersample 2 (not 3): half the render time, corners still within 0.1 px on average
    config = CaptureConfig(n_poses=N_POSES, seed=SEED, render=RenderConfig(supersample=2))
    scene = CaptureScene(config.board, config.plate, config.camera, config=config.render, seed=SEED)
    capture = simulate(config, scene=scene, progress=False)
    out = tmp_path_factory.mktemp("calibration") / "capture"
    write_capture(capture, config, out)
    return SimCapture(config, capture, scene, out)
