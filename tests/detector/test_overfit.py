from __future__ import annotations

import csv

import pytest


@pytest.mark.slow
def test_tiny_dataset_is_learnt(overfit_run: dict) -> None:
    """8 drawn images, no augmentation: the loss falls and AP50 on those images passes 0.9 (about a minute).

    The thresholds keep a wide margin on every CPU tried (AP50 1.0, AP >= 0.82; see the fixture).
    """
    with (overfit_run["run"] / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 50
    losses = [float(r["loss"]) for r in rows]
    assert losses[-1] < 0.3 * losses[0]
    assert sum(losses[-5:]) < sum(losses[5:10])
    best = overfit_run["result"]["best"]
    assert best["AP50"] > 0.9, best
    assert best["AP"] > 0.5, best
    final = float(rows[-1]["AP50"])
    assert final > 0.9
