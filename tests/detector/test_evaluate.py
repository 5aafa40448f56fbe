from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from detector.__main__ import main
from detector.evaluate import STAT_NAMES, coco_metrics, confusion_matrix, load_coco


def test_confusion_matrix_on_a_hand_made_image() -> None:
    gts = [(np.array([[0, 0, 10, 10], [20, 20, 30, 30], [40, 40, 50, 50]], np.float32), np.array([0, 1, 1]))]
    dets = [
        (
            np.array(
                [[1, 1, 10, 10], [20, 20, 30, 31], [60, 60, 70, 70], [0, 0, 10, 10], [40, 40, 50, 50]], np.float32
            ),
            np.array([0.9, 0.8, 0.7, 0.6, 0.1], np.float32),  # the last is below the score threshold
            np.array([0, 0, 1, 1, 1]),
        )
    ]
    cm = confusion_matrix(gts, dets, num_classes=2, conf=0.25, iou=0.5)
    # matching by decreasing IoU: gt0 (class 0) takes det3 (IoU 1, predicted 1), so det0 (IoU 0.81, 0)
    # is a false positive; gt1 (1) takes det1 (predicted 0); gt2 is missed; det2 (1) is a false positive
    assert cm.tolist() == [[0, 1, 0], [1, 0, 1], [1, 1, 0]]


def perfect_results(gt: COCO, drop_category: int | None = None) -> list[dict]:
    return [
        {"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"], "score": 1.0}
        for a in gt.dataset["annotations"]
        if a["category_id"] != drop_category
    ]


def test_coco_metrics_of_perfect_and_half_missing_results(toy_data: Path) -> None:
    gt = load_coco(toy_data / "annotations" / "val.json")
    ids = gt.getImgIds()
    perfect = coco_metrics(gt, perfect_results(gt), ids)
    assert perfect["AP"] == pytest.approx(1.0) and perfect["AP50"] == pytest.approx(1.0)
    assert perfect["per_class"]["clamp_on_rail"]["id"] == 3
    assert all(pc["AP"] == pytest.approx(1.0) for pc in perfect["per_class"].values())
    half = coco_metrics(gt, perfect_results(gt, drop_category=7), ids)
    assert half["per_class"]["clamp_off_rail"]["AP"] == 0.0
    assert half["per_class"]["clamp_on_rail"]["AP"] == pytest.approx(1.0)
    assert half["AP"] == pytest.approx(0.5)
    nothing = coco_metrics(gt, [], ids)
    assert all(nothing[name] in (0.0, -1.0) for name in STAT_NAMES) and nothing["AP"] == 0.0


@pytest.mark.slow
def test_eval_numbers_equal_a_direct_pycocotools_run(overfit_run: dict, tmp_path: Path) -> None:
    weights, data = overfit_run["run"] / "best.pt", overfit_run["data"]
    common = ["--weights", str(weights), "--data", str(data), "--split", "train", "--no-progress"]
    assert main(["predict", *common, "--out", str(tmp_path / "preds.json")]) == 0
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        assert main(["eval", *common, "--json", str(tmp_path / "m.json"), "--plots", str(tmp_path)]) == 0
    ours = json.loads((tmp_path / "m.json").read_text())
    assert (tmp_path / "best_train_confusion.png").stat().st_size > 1000
    assert f"AP50       {ours['AP50']:.4f}" in printed.getvalue()
    preds = json.loads((tmp_path / "preds.json").read_text())
    assert preds and all(set(p) == {"image_id", "category_id", "bbox", "score"} for p in preds)
    assert {p["category_id"] for p in preds} <= {1, 2}
    per_image = np.bincount([p["image_id"] for p in preds])
    assert per_image.max() <= 100
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(data / "annotations" / "train.json"))
        ev = COCOeval(gt, gt.loadRes(str(tmp_path / "preds.json")), iouType="bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    for name, value in zip(STAT_NAMES, ev.stats):
        assert ours[name] == pytest.approx(float(value), abs=1e-12), name
    # not a vacuous comparison: the overfit model finds clamps (its quality is test_overfit's business)
    assert ours["AP50"] > 0.0
    # the confusion matrix counts every ground truth in its class's row, and every detection the
    # detector keeps at post.conf in its predicted class's column; both hold for any model, good or bad
    cm = np.array(ours["confusion"])
    cats = sorted(c["id"] for c in gt.dataset["categories"])
    n_gt = [sum(a["category_id"] == c for a in gt.dataset["annotations"]) for c in cats]
    assert cm[:2].sum(axis=1).tolist() == n_gt
    conf = 0.25  # PostprocessConfig.conf; preds.json rounds scores to 5 decimals
    for k, c in enumerate(cats):
        kept = [p["score"] for p in preds if p["category_id"] == c]
        assert sum(s >= conf + 1e-5 for s in kept) <= cm[:, k].sum() <= sum(s >= conf - 1e-5 for s in kept)
