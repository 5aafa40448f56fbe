"""The one reader of the data set contract, on a hand-made data set with exact expected records."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from dataset import DatasetError, read_split

K = [[100.0, 0.0, 5.5], [0.0, 100.0, 3.5], [0.0, 0.0, 1.0]]
T_CAM = [[1.0, 0.0, 0.0, 0.1], [0.0, -1.0, 0.0, 0.2], [0.0, 0.0, -1.0, 0.9], [0.0, 0.0, 0.0, 1.0]]
T_OBJ = [[0.0, -1.0, 0.0, 0.5], [1.0, 0.0, 0.0, -0.1], [0.0, 0.0, 1.0, 0.01], [0.0, 0.0, 0.0, 1.0]]


def _rle(mask: np.ndarray) -> dict[str, Any]:
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": rle["size"], "counts": rle["counts"].decode("ascii")}


def write_set(root: Path) -> Path:
    """Three 12x8 images in split "test": two of datagen's kind (camera, 6-D truth), one plain COCO."""
    (root / "images" / "test").mkdir(parents=True)
    (root / "depth" / "test").mkdir(parents=True)
    (root / "annotations").mkdir()
    mask = np.zeros((8, 12), bool)
    mask[2:5, 3:7] = True
    images, anns = [], []
    for i in (2, 1, 3):  # not in id order: the records are sorted by id
        name = f"{i:06d}.png"
        cv2.imwrite(str(root / "images" / "test" / name), np.full((8, 12, 3), 10 * i, np.uint8))
        im: dict[str, Any] = {"id": i, "file_name": f"images/test/{name}", "width": 12, "height": 8}
        if i != 3:
            cv2.imwrite(str(root / "depth" / "test" / name), np.full((8, 12), 500 * i, np.uint16))
            im.update(K=K, T_world_camera=T_CAM, depth_file=f"depth/test/{name}", depth_scale=0.001)
            im.update(view="workstation" if i == 1 else "sampled", scene_id=7)
        images.append(im)
    anns.append(
        {"id": 1, "image_id": 1, "category_id": 2, "bbox": [3, 2, 4, 3], "area": 12, "iscrowd": 0}
        | {"segmentation": _rle(mask), "T_world_object": T_OBJ, "visib_fract": 0.75, "object_name": "clamp_loose_0"}
    )
    anns.append({"id": 2, "image_id": 3, "category_id": 1, "bbox": [0.5, 1.0, 2.0, 2.5]})
    cats = [{"id": 2, "name": "clamp_off_rail"}, {"id": 1, "name": "clamp_on_rail"}]
    coco = {"images": images, "annotations": anns, "categories": cats}
    (root / "annotations" / "test.json").write_text(json.dumps(coco))
    (root / "dataset.json").write_text(json.dumps({"config": {"depth_noise": "kinect", "seed": 42}}))
    return root


@pytest.fixture()
def data(tmp_path: Path) -> Path:
    return write_set(tmp_path / "set")


def edit(root: Path, change) -> None:
    path = root / "annotations" / "test.json"
    coco = json.loads(path.read_text())
    change(coco)
    path.write_text(json.dumps(coco))


def test_records_hold_exactly_what_the_file_says(data: Path) -> None:
    split = read_split(data, "test")
    assert [(c.id, c.name) for c in split.categories] == [(1, "clamp_on_rail"), (2, "clamp_off_rail")]
    assert split.names == {1: "clamp_on_rail", 2: "clamp_off_rail"} and split.category_ids == [1, 2]
    assert [im.image_id for im in split] == [1, 2, 3] and len(split) == 3 and split.missing == ()
    assert (split.depth_noise, split.seed, split.ann_path) == ("kinect", 42, data / "annotations" / "test.json")
    one, two, three = split.images
    assert (one.path, one.width, one.height, one.view, one.scene_id) == (
        data / "images/test/000001.png",
        12,
        8,
        "workstation",
        7,
    )
    assert (one.rgb() == 10).all() and one.rgb().shape == (8, 12, 3)
    cam = one.require_camera()
    np.testing.assert_array_equal(cam.K, K)
    np.testing.assert_array_equal(cam.T_base_camera, T_CAM)
    assert cam.depth().dtype == np.float32 and np.allclose(cam.depth(), 0.5)
    assert two.annotations == () and two.view == "sampled"
    (a,) = one.annotations
    assert (a.id, a.image_id, a.category_id, a.area, a.iscrowd, a.visib_fract, a.object_name) == (
        1,
        1,
        2,
        12.0,
        False,
        0.75,
        "clamp_loose_0",
    )
    np.testing.assert_array_equal(a.bbox_xyxy, [3, 2, 7, 5])
    np.testing.assert_array_equal(a.require_pose(), T_OBJ)
    rows, cols = np.nonzero(a.mask())
    assert (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1) == (3, 2, 7, 5)
    (b,) = three.annotations
    assert (b.area, b.iscrowd, b.visib_fract, b.segmentation, b.T_base_object) == (5.0, False, 1.0, None, None)
    np.testing.assert_array_equal(b.bbox_xyxy, [0.5, 1.0, 2.5, 3.5])


def test_what_a_plain_coco_file_lacks_is_refused_where_it_is_needed(data: Path) -> None:
    three = read_split(data, "test").images[2]
    with pytest.raises(DatasetError, match=r"image 3 \(000003.png\) has no K, T_world_camera and depth_file"):
        three.require_camera()
    with pytest.raises(DatasetError, match="annotation 2 has no T_world_object"):
        three.annotations[0].require_pose()
    with pytest.raises(DatasetError, match="annotation 2 has no segmentation"):
        three.annotations[0].mask()


@pytest.mark.parametrize(
    "change,message",
    [
        (lambda c: c["annotations"].append({**c["annotations"][1], "id": 9, "image_id": 4242}), "image 4242"),
        (lambda c: c["annotations"].append({**c["annotations"][1], "id": 9, "category_id": 5}), "category_id 5"),
        (lambda c: c["annotations"].append(c["annotations"][1]), "annotation id 2 is listed twice"),
        (lambda c: c["images"].append(c["images"][0]), "image id 2 is listed twice"),
        (lambda c: c.pop("categories"), "keys"),
        (lambda c: c["annotations"][0].update(bbox=[1, 2, 3]), "bbox must be"),
        (lambda c: c.update(categories=[]), "non-empty 'categories'"),
        (lambda c: c["categories"].append({"id": 1, "name": "again"}), "duplicate category ids"),
        (lambda c: c["images"][0].update(width=0), "image 2 has size 0x8"),
        (lambda c: c["images"][0].update(K=[[1, 0], [0, 1]]), "image 2 K must be a finite 3x3 matrix"),
        (lambda c: c["images"][0].pop("depth_file"), r"image 2 \(a camera\) must have keys"),
        (lambda c: c["annotations"][0].update(T_world_object=[[1.0]]), "T_world_object must be a finite 4x4"),
    ],
)
def test_inconsistent_annotation_files_are_refused(data: Path, change, message: str) -> None:
    edit(data, change)
    with pytest.raises(DatasetError, match=message):
        read_split(data, "test")


def test_missing_folder_split_and_bad_json(data: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="data folder .* does not exist"):
        read_split(tmp_path / "nothing", "test")
    with pytest.raises(DatasetError, match=r"no split 'val' .* \(splits found: \['test'\]\)"):
        read_split(data, "val")
    (data / "annotations" / "test.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not a readable JSON"):
        read_split(data, "test")


def test_missing_image_files_are_left_out_and_listed(data: Path, caplog: pytest.LogCaptureFixture) -> None:
    gone = data / "images" / "test" / "000002.png"
    gone.unlink()
    with caplog.at_level(logging.WARNING, logger="dataset"):
        split = read_split(data, "test")
    assert [im.image_id for im in split] == [1, 3] and split.missing == (str(gone),)
    assert "1 of 3 image files are missing" in caplog.text
    shutil.rmtree(data / "images")
    with pytest.raises(DatasetError, match="none of the 3 image files exist"):
        read_split(data, "test")


def test_a_split_without_dataset_json_has_no_provenance(data: Path) -> None:
    (data / "dataset.json").unlink()
    split = read_split(data, "test")
    assert (split.meta, split.depth_noise, split.seed) == ({}, "unknown", None)
