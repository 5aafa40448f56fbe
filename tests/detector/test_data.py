from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from detector.config import AugmentConfig, DetectorError
from detector.data import EvalDataset, TrainDataset, collate, load_split, read_image


def copy_data(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def edit_annotations(root: Path, split: str, change) -> None:
    path = root / "annotations" / f"{split}.json"
    coco = json.loads(path.read_text())
    change(coco)
    path.write_text(json.dumps(coco))


def test_split_reads_categories_from_the_file(toy_data: Path) -> None:
    split = load_split(toy_data, "train")
    assert [(c.id, c.name) for c in split.categories] == [(3, "clamp_on_rail"), (7, "clamp_off_rail")]
    coco = json.loads((toy_data / "annotations" / "train.json").read_text())
    assert len(split.records) == len(coco["images"]) == 8
    n_boxes = sum(len(r.boxes) for r in split.records)
    assert n_boxes == len(coco["annotations"])
    first = coco["annotations"][0]
    rec = next(r for r in split.records if r.image_id == first["image_id"])
    x, y, w, h = first["bbox"]
    assert [x, y, x + w, y + h] in rec.boxes.tolist()
    # class index = rank of the category id
    k = rec.boxes.tolist().index([x, y, x + w, y + h])
    assert rec.labels[k] == {3: 0, 7: 1}[first["category_id"]]


@pytest.mark.parametrize(
    "change,message",
    [
        (lambda c: c["annotations"].append({**c["annotations"][0], "id": 999, "image_id": 4242}), "image 4242"),
        (lambda c: c["annotations"].append({**c["annotations"][0], "id": 999, "category_id": 5}), "category_id 5"),
        (lambda c: c["images"].append(c["images"][0]), "listed twice"),
        (lambda c: c.pop("categories"), "keys"),
        (lambda c: c["annotations"][0].update(bbox=[1, 2, 3]), "bbox"),
        (lambda c: c.update(categories=[]), "categories"),
    ],
)
def test_inconsistent_annotation_files_are_refused(toy_data: Path, tmp_path: Path, change, message: str) -> None:
    root = copy_data(toy_data, tmp_path / "d")
    edit_annotations(root, "train", change)
    with pytest.raises(DetectorError, match=message):
        load_split(root, "train")


def test_missing_folder_split_and_bad_json(toy_data: Path, tmp_path: Path) -> None:
    with pytest.raises(DetectorError, match="does not exist"):
        load_split(tmp_path / "nothing", "train")
    with pytest.raises(DetectorError, match=r"splits found: \['test', 'train', 'val'\]"):
        load_split(toy_data, "holdout")
    root = copy_data(toy_data, tmp_path / "d")
    (root / "annotations" / "val.json").write_text("{not json")
    with pytest.raises(DetectorError, match="not a readable JSON"):
        load_split(root, "val")


def test_missing_files_are_left_out_and_counted(toy_data: Path, tmp_path: Path, caplog) -> None:
    root = copy_data(toy_data, tmp_path / "d")
    gone = sorted((root / "images" / "train").glob("*.png"))[:2]
    for p in gone:
        p.unlink()
    with caplog.at_level(logging.WARNING, logger="detector"):
        split = load_split(root, "train")
    assert len(split.records) == 6 and sorted(split.missing) == sorted(str(p) for p in gone)
    assert "2 of 8 image files are missing" in caplog.text
    for p in (root / "images" / "train").glob("*.png"):
        p.unlink()
    with pytest.raises(DetectorError, match="none of the 8 image files exist"):
        load_split(root, "train")


def test_corrupt_and_resized_images_are_skipped_when_read(toy_data: Path, tmp_path: Path) -> None:
    root = copy_data(toy_data, tmp_path / "d")
    split = load_split(root, "train")
    split.records[0].path.write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    cv2.imwrite(str(split.records[1].path), np.zeros((50, 60, 3), np.uint8))
    ds = EvalDataset(split.records, (128, 96))
    batch = collate([ds[i] for i in range(4)])
    assert batch["images"].shape == (2, 3, 96, 128)
    reasons = dict(batch["skipped"])
    assert reasons[str(split.records[0].path)] == "unreadable or corrupt"
    assert "60x50 differs from the annotation's 128x96" in reasons[str(split.records[1].path)]
    train = TrainDataset(split, (128, 96), AugmentConfig(), seed=0)
    items = [train[i] for i in range(8)]
    assert [it["image"] is None for it in items[:3]] == [True, True, False]
    assert collate(items[:2])["images"] is None


def test_read_image_converts_grey_rgba_and_16_bit(tmp_path: Path) -> None:
    grey = (np.arange(12 * 10) % 256).astype(np.uint8).reshape(10, 12)
    cv2.imwrite(str(tmp_path / "g.png"), grey)
    out = read_image(tmp_path / "g.png")
    assert out is not None and out.shape == (10, 12, 3) and (out == grey[..., None]).all()
    bgra = np.zeros((10, 12, 4), np.uint8)
    bgra[..., 2] = 200  # red in BGR order
    bgra[..., 3] = 255
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    out = read_image(tmp_path / "a.png")
    assert out is not None and out.shape == (10, 12, 3) and (out[..., 0] == 200).all()
    cv2.imwrite(str(tmp_path / "w.png"), np.full((10, 12), 40000, np.uint16))
    out = read_image(tmp_path / "w.png")
    assert out is not None and out.dtype == np.uint8 and out.shape == (10, 12, 3)
    assert read_image(tmp_path / "none.png") is None


def test_training_samples_depend_only_on_seed_epoch_and_index(toy_data: Path) -> None:
    split = load_split(toy_data, "train")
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
    split = load_split(root, "val")
    assert len(split.records) == 4 and all(len(r.boxes) == 0 for r in split.records)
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
    ds = EvalDataset(load_split(toy_data, "val").records, (128, 96))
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
    big = load_split(root, "train")
    small = load_split(toy_data, "train")
    assert big.records[0].width == 256
    item = EvalDataset(big.records, (128, 96))[0]
    assert item["scale"] == 0.5 and item["pad"] == (0.0, 0.0) and item["size"] == (256, 192)
    flat = AugmentConfig(mosaic=0.0, scale=0.0, translate=0.0, fliplr=0.0, hsv_h=0.0, hsv_s=0.0, hsv_v=0.0)
    got = TrainDataset(big, (128, 96), flat, 0)[0]
    ref = TrainDataset(small, (128, 96), flat, 0)[0]
    np.testing.assert_allclose(got["boxes"], ref["boxes"], atol=1e-4)
    assert np.abs(got["image"].astype(int) - ref["image"].astype(int)).mean() < 3
