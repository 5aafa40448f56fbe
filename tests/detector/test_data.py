from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np

from dataset import read_split
from detector.config import AugmentConfig
from detector.data import EvalDataset, TrainDataset, box_targets, collate


def copy_data(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def edit_annotations(root: Path, split: str, change) -> None:
    path = root / "annotations" / f"{split}.json"
    coco = json.loads(path.read_text())
    change(coco)
    path.write_text(json.dumps(coco))


def test_split_reads_categories_from_the_file(toy_data: Path) -> None:
    split = read_split(toy_data, "train")
    assert [(c.id, c.name) for c in split.categories] == [(3, "clamp_on_rail"), (7, "clamp_off_rail")]
    coco = json.loads((toy_data / "annotations" / "train.json").read_text())
    assert len(split.images) == len(coco["images"]) == 8
    targets = [box_targets(r, split.categories) for r in split.images]
    assert sum(len(boxes) for boxes, _ in targets) == len(coco["annotations"])
    first = coco["annotations"][0]
    boxes, labels = next(t for r, t in zip(split.images, targets) if r.image_id == first["image_id"])
    x, y, w, h = first["bbox"]
    assert [x, y, x + w, y + h] in boxes.tolist()
    # class index = rank of the category id
    k = boxes.tolist().index([x, y, x + w, y + h])
    assert labels[k] == {3: 0, 7: 1}[first["category_id"]]


def test_crowd_and_degenerate_boxes_are_not_trained_on(toy_data: Path, tmp_path: Path) -> None:
    root = copy_data(toy_data, tmp_path / "d")

    def change(coco: dict) -> None:
        a, b, c = coco["annotations"][:3]
        a["iscrowd"] = 1
        b["bbox"] = [-5.0, 3.0, 5.5, 9.0]  # 0.5 px wide once clipped to the image
        c["bbox"] = [120.0, 90.0, 20.0, 20.0]  # clipped to [120, 90, 128, 96]

    edit_annotations(root, "train", change)
    split = read_split(root, "train")
    n_anns = len(json.loads((root / "annotations" / "train.json").read_text())["annotations"])
    assert sum(len(box_targets(r, split.categories)[0]) for r in split.images) == n_anns - 2
    c = json.loads((root / "annotations" / "train.json").read_text())["annotations"][2]
    boxes, _ = box_targets(next(r for r in split.images if r.image_id == c["image_id"]), split.categories)
    assert [120.0, 90.0, 128.0, 96.0] in boxes.tolist()


def test_corrupt_and_resized_images_are_skipped_when_read(toy_data: Path, tmp_path: Path) -> None:
    root = copy_data(toy_data, tmp_path / "d")
    split = read_split(root, "train")
    split.images[0].path.write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    cv2.imwrite(str(split.images[1].path), np.zeros((50, 60, 3), np.uint8))
    ds = EvalDataset(split.images, (128, 96))
    batch = collate([ds[i] for i in range(4)])
    assert batch["images"].shape == (2, 3, 96, 128)
    reasons = dict(batch["skipped"])
    assert reasons[str(split.images[0].path)] == "unreadable or corrupt"
    assert "60x50 differs from the annotation's 128x96" in reasons[str(split.images[1].path)]
    train = TrainDataset(split, (128, 96), AugmentConfig(), seed=0)
    items = [train[i] for i in range(8)]
    assert [it["image"] is None for it in items[:3]] == [True, True, False]
    assert collate(items[:2])["images"] is None


def test_training_samples_depend_only_on_seed_epoch_and_index(toy_data: Path) -> None:
    split = read_split(toy_data, "train")
    a = TrainDataset(split, (128, 96), AugmentConfig(), seed=1)
    b = TrainDataset(split, (128, 96), AugmentConfig(), seed=1)
    b[5], b[2]  # noqa: B018 - reading other items first changes nothing
    for ds in (a, b):
        ds.set_epoch(3, mosaic=True)
    x, y = a[4], b[4]
    assert (x["image"] == y["image"]).all() and (x["boxes"] == y["boxes"]).all() and (x["labels"] == y["labels"]).all()
    a.set_epoch(4, mosaic=True)
    assert not (a[4]["image"] == x["image"]).all()
    for i in range(8):
        it = a[i]
        assert it["image"].shape == (96, 128, 3) and it["boxes"].dtype == np.float32
        assert (
            (it["boxes"][:, [0, 1]] >= 0).all() and (it["boxes"][:, 2] <= 128).all() and (it["boxes"][:, 3] <= 96).all()
        )
        assert len(it["boxes"]) == len(it["labels"])


def test_images_without_objects_are_kept_and_batch(toy_data: Path, tmp_path: Path) -> None:
    root = copy_data(toy_data, tmp_path / "d")
    edit_annotations(root, "val", lambda c: c.update(annotations=[]))
    split = read_split(root, "val")
    assert len(split.images) == 4 and all(len(box_targets(r, split.categories)[0]) == 0 for r in split.images)
    batch = collate([TrainDataset(split, (128, 96), AugmentConfig(), 0)[i] for i in range(4)])
    assert batch["targets"]["boxes"].shape == (4, 0, 4) and batch["targets"]["mask"].shape == (4, 0)


def test_loader_workers_do_not_deadlock_after_opencv_ran_threaded(toy_data: Path) -> None:
    """A parent that used OpenCV's thread pool, then forks loader workers (each epoch does)."""
    import torch

    cv2.setNumThreads(2)
    big = np.random.default_rng(0).integers(0, 256, (1200, 1600, 3), dtype=np.uint8)
    for _ in range(3):
        cv2.resize(big, (800, 600))
        cv2.warpAffine(big, np.eye(2, 3), (1600, 1200))
    ds = EvalDataset(read_split(toy_data, "val").images, (128, 96))
    loader = torch.utils.data.DataLoader(ds, batch_size=2, num_workers=2, collate_fn=collate, timeout=60)
    assert sum(len(b["meta"]) for b in loader) == 4


def test_images_of_another_size_are_fitted_with_their_boxes(toy_data: Path, tmp_path: Path) -> None:
    root = copy_data(toy_data, tmp_path / "d")
    coco = json.loads((root / "annotations" / "train.json").read_text())
    im = coco["images"][0]
    path = root / im["file_name"]
    cv2.imwrite(str(path), cv2.resize(cv2.imread(str(path)), (256, 192), interpolation=cv2.INTER_NEAREST))
    im.update(width=256, height=192)
    for a in coco["annotations"]:
        if a["image_id"] == im["id"]:
            a["bbox"] = [2 * v for v in a["bbox"]]
    (root / "annotations" / "train.json").write_text(json.dumps(coco))
    big = read_split(root, "train")
    small = read_split(toy_data, "train")
    assert big.images[0].width == 256
    item = EvalDataset(big.images, (128, 96))[0]
    assert item["scale"] == 0.5 and item["pad"] == (0.0, 0.0) and item["size"] == (256, 192)
    flat = AugmentConfig(mosaic=0.0, scale=0.0, translate=0.0, fliplr=0.0, hsv_h=0.0, hsv_s=0.0, hsv_v=0.0)
    got = TrainDataset(big, (128, 96), flat, 0)[0]
    ref = TrainDataset(small, (128, 96), flat, 0)[0]
    np.testing.assert_allclose(got["boxes"], ref["boxes"], atol=1e-4)
    assert np.abs(got["image"].astype(int) - ref["image"].astype(int)).mean() < 3
