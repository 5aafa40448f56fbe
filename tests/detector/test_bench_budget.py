"""``bench/detector.py --budget small``: the recipe it trains and its bad-input handling (the run itself is a bench)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

from detector.config import DetectorError

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_detector", REPO / "bench" / "detector.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_budget_is_the_default_recipe_at_12_epochs(bench: ModuleType) -> None:
    cfgs = bench.budget_configs([])
    assert (cfgs.train.epochs, cfgs.train.batch, cfgs.train.lr) == (12, 0, 0.002)  # batch 0: chosen at the start
    assert cfgs.model == bench.ModelConfig()


def test_the_small_budget_row_trains_at_batch_4(bench: ModuleType) -> None:
    # the 360 images of the budget's training split, 12 epochs: 1080 steps of 4 (264 of 16)
    assert bench.with_batch(bench.budget_configs([]), 360).train.batch == 4
    assert bench.with_batch(bench.budget_configs(["train.batch=16"]), 360).train.batch == 16


def test_budget_settings_override_the_recipe(bench: ModuleType) -> None:
    cfgs = bench.budget_configs(["train.lr=0.004", "augment.close_mosaic=3", "train.batch=8"])
    assert (cfgs.train.lr, cfgs.augment.close_mosaic, cfgs.train.batch, cfgs.train.epochs) == (0.004, 3, 8, 12)


def test_budget_data_are_the_issue_14_sets(bench: ModuleType) -> None:
    train, test = bench.SMALL_TRAIN, bench.SMALL_TEST
    assert (train.scenes, train.views, train.seed, train.splits) == (40, 10, 4242, (0.9, 0.1, 0.0))
    assert (test.scenes, test.views, test.seed, test.splits) == (12, 5, 97, (0.0, 0.0, 1.0))


def test_unknown_setting_is_refused(bench: ModuleType) -> None:
    with pytest.raises(DetectorError, match="unknown setting 'bogus'"):
        bench.budget_configs(["train.bogus=1"])


def test_cli_refuses_a_bad_setting_before_rendering_anything(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, str(REPO / "bench" / "detector.py"), "--budget", "small", "--set", "model.widths=3"]
        + ["--budget-data", str(tmp_path / "data"), "--budget-out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert out.returncode == 2
    assert "model.widths" in out.stderr or "widths" in out.stderr
    assert not (tmp_path / "data").exists() and not (tmp_path / "run").exists()
