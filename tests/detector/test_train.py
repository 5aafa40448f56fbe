from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch

from dataset import DatasetError, Split, read_split
from detector.checkpoint import load_checkpoint
from detector.config import DetectorError, TrainConfig
from detector.toyset import write_toyset
from detector.train import auto_batch, epoch_order, learning_rate, run_training, warmup_iters

from .conftest import tiny_configs


def test_learning_rate_warms_up_then_follows_the_cosine() -> None:
    lr, f, total, warm = 0.01, 0.05, 100, 10
    assert learning_rate(0, total, warm, lr, f) == pytest.approx(lr * 0.1 * 1.0)
    assert learning_rate(9, total, warm, lr, f) == pytest.approx(
        lr * (f + (1 - f) * 0.5 * (1 + math.cos(math.pi * 0.09)))
    )
    assert learning_rate(50, total, warm, lr, f) == pytest.approx(lr * (f + (1 - f) * 0.5))
    assert learning_rate(100, total, warm, lr, f) == pytest.approx(lr * f)
    steps = [learning_rate(t, total, warm, lr, f) for t in range(total)]
    assert steps.index(max(steps)) == warm - 1


def test_warmup_length_is_bounded_by_the_run() -> None:
    cfg = TrainConfig(epochs=60, warmup_epochs=2.0, warmup_min_iters=100)
    assert warmup_iters(cfg, 200) == 400  # two epochs
    assert warmup_iters(cfg, 10) == 100  # at least 100 iterations
    assert warmup_iters(TrainConfig(epochs=4), 10) == 10  # at most a quarter of the run


def test_epoch_order_is_a_seeded_permutation() -> None:
    a = epoch_order(50, 0, 3)
    assert sorted(a.tolist()) == list(range(50))
    assert (a == epoch_order(50, 0, 3)).all() and not (a == epoch_order(50, 0, 4)).all()
    assert not (a == epoch_order(50, 1, 3)).all()


def splits(data: Path, train: str = "train", val: str = "val") -> tuple[Split, Split]:
    return read_split(data, train), read_split(data, val)


def read_losses(path: Path) -> list[tuple[str, ...]]:
    with path.open() as f:
        return [(r["epoch"], r["loss"], r["box"], r["cls"], r["dfl"], r["AP"]) for r in csv.DictReader(f)]


def test_resume_after_a_stop_mid_epoch_gives_the_same_model(toy_data: Path, tmp_path: Path) -> None:
    straight = run_training(*splits(toy_data), tmp_path / "a", tiny_configs(), progress=False)
    assert not straight["stopped"]
    # same seed, stopped after 1 iteration (mid-epoch, 2 iterations per epoch), then resumed twice
    stopped = run_training(*splits(toy_data), tmp_path / "b", tiny_configs(stop_after_iters=1), progress=False)
    assert stopped == {"stopped": True, "epoch": 0, "iter": 1}
    state = load_checkpoint(tmp_path / "b" / "last.pt")["state"]
    assert (state["epoch"], state["iter"]) == (0, 1)
    again = run_training(
        *splits(toy_data), tmp_path / "b", resume=True, explicit={"train": {"stop_after_iters": 2}}, progress=False
    )
    assert again["stopped"] and (again["epoch"], again["iter"]) == (1, 1)
    run_training(
        *splits(toy_data), tmp_path / "b", resume=True, explicit={"train": {"stop_after_iters": 0}}, progress=False
    )
    a, b = load_checkpoint(tmp_path / "a" / "last.pt"), load_checkpoint(tmp_path / "b" / "last.pt")
    for key in ("model", "ema"):
        for name, tensor in a["state"][key].items():
            assert torch.equal(tensor, b["state"][key][name]), f"{key}.{name} differs after resume"
    for name, tensor in a["weights"].items():
        assert torch.equal(tensor, b["weights"][name])
    assert read_losses(tmp_path / "a" / "metrics.csv") == read_losses(tmp_path / "b" / "metrics.csv")
    assert len(read_losses(tmp_path / "a" / "metrics.csv")) == 2
    for name in ("best.pt", "last.pt", "metrics.csv", "curves.png", "args.json"):
        assert (tmp_path / "b" / name).is_file()
    best = load_checkpoint(tmp_path / "a" / "best.pt")
    assert "state" not in best and best["categories"] == [
        {"id": 3, "name": "clamp_on_rail"},
        {"id": 7, "name": "clamp_off_rail"},
    ]
    assert set(best["metrics"]) >= {"AP", "AP50", "AP_small", "AR100", "per_class", "epoch"}


def test_a_different_seed_gives_a_different_model(toy_data: Path, tmp_path: Path) -> None:
    run_training(*splits(toy_data), tmp_path / "s0", tiny_configs(epochs=1), progress=False)
    run_training(*splits(toy_data), tmp_path / "s1", tiny_configs(epochs=1, seed=1), progress=False)
    w0 = load_checkpoint(tmp_path / "s0" / "last.pt")["state"]["model"]
    w1 = load_checkpoint(tmp_path / "s1" / "last.pt")["state"]["model"]
    assert not torch.equal(w0["backbone.stem.conv.weight"], w1["backbone.stem.conv.weight"])


def test_run_folders_are_protected(toy_data: Path, tmp_path: Path) -> None:
    with pytest.raises(DetectorError, match="nothing to resume"):
        run_training(*splits(toy_data), tmp_path / "r", tiny_configs(), resume=True, progress=False)
    run_training(*splits(toy_data), tmp_path / "r", tiny_configs(epochs=1), progress=False)
    with pytest.raises(DetectorError, match="already holds a training run"):
        run_training(*splits(toy_data), tmp_path / "r", tiny_configs(epochs=1), progress=False)
    with pytest.raises(DetectorError, match=r"train.batch = 2 differs from the saved 4"):
        run_training(*splits(toy_data), tmp_path / "r", resume=True, explicit={"train": {"batch": 2}}, progress=False)
    other = write_toyset(tmp_path / "other", {"train": 8, "val": 4}, size=(128, 96), seed=5, category_ids=(3, 7))
    with pytest.raises(
        DetectorError, match=r"trained on .* \(splits train, val\), not on .*other \(splits train, val\)"
    ):
        run_training(*splits(other), tmp_path / "r", resume=True, progress=False)
    with pytest.raises(DetectorError, match=r"\(splits train, val\), not on .* \(splits train, test\)"):
        run_training(*splits(toy_data, val="test"), tmp_path / "r", resume=True, progress=False)
    # a finished run resumes to nothing new
    done = run_training(*splits(toy_data), tmp_path / "r", resume=True, progress=False)
    assert not done["stopped"] and len(done["history"]) == 1


def test_bad_training_arguments(toy_data: Path, tmp_path: Path) -> None:
    with pytest.raises(DetectorError, match="multiples of 32"):
        run_training(*splits(toy_data), tmp_path / "x", tiny_configs(imgsz=(100, 96)), progress=False)
    with pytest.raises(DetectorError, match="fewer than --batch 16"):
        run_training(*splits(toy_data), tmp_path / "x", tiny_configs(batch=16), progress=False)
    with pytest.raises(DatasetError, match="no split 'holdout'"):
        run_training(*splits(toy_data, val="holdout"), tmp_path / "x", tiny_configs(), progress=False)


def test_a_step_starved_run_is_told_to_use_a_smaller_batch(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    data = write_toyset(tmp_path / "toy12", {"train": 12, "val": 4}, size=(128, 96), seed=3)
    with caplog.at_level("WARNING", logger="detector"):
        run_training(*splits(data), tmp_path / "b12", tiny_configs(epochs=1, batch=12), progress=False)
    assert "only 1 optimiser steps: a run this short learns faster with a smaller --batch" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="detector"):
        run_training(*splits(data), tmp_path / "b4", tiny_configs(epochs=1, batch=4), progress=False)  # 3 steps
    assert "optimiser steps" not in caplog.text


def test_auto_batch_keeps_a_run_above_1000_steps() -> None:
    assert auto_batch(360, 12) == 4  # the small budget: 264 steps of 16, 540 of 8, 1080 of 4
    assert auto_batch(1000, 12) == 8  # 744 steps of 16, 1500 of 8
    assert auto_batch(2000, 30) == 16  # make train-detector: 3750 steps of 16
    assert auto_batch(100, 1) == 4  # nothing reaches 1000: the smallest
    assert auto_batch(360, 12, world=8) == 8  # divisible by the torchrun processes: 16 or 8
    assert auto_batch(360, 12, world=16) == 16
    assert auto_batch(360, 12, world=3) == 12


def test_a_run_without_a_batch_gets_one_and_saves_it(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    data = write_toyset(tmp_path / "toy12", {"train": 12, "val": 4}, size=(128, 96), seed=3)
    with caplog.at_level("INFO", logger="detector"):
        run_training(*splits(data), tmp_path / "auto", tiny_configs(epochs=1, batch=0), progress=False)
    assert "batch 4 (chosen for 12 images x 1 epochs" in caplog.text and "optimiser steps" not in caplog.text
    assert load_checkpoint(tmp_path / "auto" / "last.pt")["run"]["configs"]["train"]["batch"] == 4
