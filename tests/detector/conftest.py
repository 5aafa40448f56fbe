"""Fixtures of the detector tests: drawn data sets in datagen's COCO contract, one overfitted run, one render."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from common.images import read_rgb
from dataset import read_split
from detector.config import AugmentConfig, TrainConfig
from detector.toyset import write_toyset
from detector.train import Configs, run_training
from tests.conftest import REPO


@pytest.fixture(scope="package", autouse=True)
def one_torch_thread():
    """One thread: on a busy 2-core machine two OpenMP threads stall each other; one leaves a core to the rest.

    Training runs set their own ``threads=1`` and restore the count afterwards.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


NO_AUGMENT = AugmentConfig(mosaic=0.0, scale=0.0, translate=0.0, fliplr=0.0, hsv_h=0.0, hsv_s=0.0, hsv_v=0.0)


@pytest.fixture(scope="session")
def toy_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Small 128x96 images: 8 train, 4 val, 4 test; category ids 3 and 7 (not 0-based, not contiguous)."""
    root = tmp_path_factory.mktemp("toy")
    return write_toyset(
        root, {"train": 8, "val": 4, "test": 4}, size=(128, 96), seed=5, category_ids=(3, 7), clamps=(1, 3)
    )


def tiny_configs(**train: object) -> Configs:
    """A quick CPU run on 128x96 images."""
    base = TrainConfig(epochs=2, batch=4, imgsz=(128, 96), workers=0, threads=1, bn_calib_images=4)
    return Configs(train=dataclasses.replace(base, **train), augment=AugmentConfig(mosaic=1.0, close_mosaic=1))


@pytest.fixture(scope="session")
def overfit_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """Train on 8 drawn 320x256 images until they are learnt (about 50 s on one core).

    50 epochs, not fewer: the run is 100 iterations, all of them inside the warm-up, and at 30 epochs
    the outcome was a coin toss of float rounding: AP50 0.85-1.0 over training seeds 0-8 and over CPU
    code paths (``MKL_ENABLE_INSTRUCTIONS=AVX2``, ``ATEN_CPU_CAPABILITY=avx2|default``), which failed a
    0.9 threshold on another machine.  At 50 epochs AP50 was 1.0 and AP 0.82-0.94 in all 14 such runs.
    """
    root = tmp_path_factory.mktemp("overfit")
    data = write_toyset(root / "data", {"train": 8}, size=(320, 256), seed=3)
    configs = Configs(
        train=TrainConfig(epochs=50, batch=4, imgsz=(320, 256), lr=0.01, workers=0, threads=1, val_every=10),
        augment=NO_AUGMENT,
    )
    result = run_training(read_split(data, "train"), read_split(data, "train"), root / "run", configs, progress=False)
    return {"data": data, "run": root / "run", "result": result}


@pytest.fixture(scope="session")
def rendered_image(tmp_path_factory: pytest.TempPathFactory) -> np.ndarray:
    """A 640x480 SAPIEN render: a held-out image when data/clamps-heldout is there, else one rendered now."""
    held_out = sorted((REPO / "data" / "clamps-heldout" / "images" / "test").glob("*.png"))
    if held_out:
        return read_rgb(held_out[0])
    from datagen.config import GenConfig
    from datagen.generate import generate
    from sim.sampling import SceneConfig

    out = tmp_path_factory.mktemp("render") / "one"
    scene = SceneConfig(min_clamps=4, max_clamps=6)
    cfg = GenConfig(scenes=1, views=1, seed=23, splits=(0.0, 0.0, 1.0), depth_noise="none", scene=scene)
    generate(cfg, out, workers=1)
    return read_rgb(next((out / "images" / "test").glob("*.png")))
