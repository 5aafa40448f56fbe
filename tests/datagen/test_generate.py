"""The dataset contract: COCO files, ids, boxes, geometry, determinism, resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

from common.images import read_depth_png
from datagen.config import SPLIT_NAMES
from datagen.generate import config_digest, generate, prepare_output, split_of_scenes
from geometry.camera import depth_to_points
from geometry.transforms import invert_transform, transform_points
from sim.assets import mesh_for

from .conftest import SMALL

REPO = Path(__file__).resolve().parents[2]


def load(ds: Path, split: str) -> dict:
    return json.loads((ds / "annotations" / f"{split}.json").read_text())


def test_every_split_loads_in_pycocotools_with_consistent_ids(small_dataset: Path) -> None:
    image_ids: set[int] = set()
    scenes_by_split = {}
    for split in SPLIT_NAMES:
        coco = COCO(str(small_dataset / "annotations" / f"{split}.json"))
        ids = coco.getImgIds()
        assert not image_ids & set(ids), "an image id appears in two splits"
        image_ids |= set(ids)
        ann_ids = [a["id"] for a in coco.dataset["annotations"]]
        assert ann_ids == list(range(1, len(ann_ids) + 1))
        for a in coco.dataset["annotations"]:
            assert a["image_id"] in coco.imgs
            assert a["category_id"] in (1, 2)
            assert a["iscrowd"] == 0
        assert [c["name"] for c in coco.dataset["categories"]] == ["clamp_on_rail", "clamp_off_rail"]
        scenes_by_split[split] = {im["scene_id"] for im in coco.dataset["images"]}
        for im in coco.dataset["images"]:
            assert (small_dataset / im["file_name"]).exists()
            assert (small_dataset / im["depth_file"]).exists()
            assert im["depth_scale"] == 0.001
            assert np.asarray(im["K"]).shape == (3, 3)
            assert np.asarray(im["T_world_camera"]).shape == (4, 4)
    assert len(image_ids) == SMALL.scenes * SMALL.views
    # splits are by scene
    for a in SPLIT_NAMES:
        for b in SPLIT_NAMES:
            if a != b:
                assert not scenes_by_split[a] & scenes_by_split[b]
    meta = json.loads((small_dataset / "dataset.json").read_text())
    assert meta["status"] == "complete"
    assert sum(meta["counts"][s]["images"] for s in SPLIT_NAMES) == SMALL.scenes * SMALL.views


def test_bbox_is_the_tight_box_of_the_rle_mask_and_area_its_pixel_count(small_dataset: Path) -> None:
    n = 0
    for split in SPLIT_NAMES:
        for a in load(small_dataset, split)["annotations"]:
            rle = {"size": a["segmentation"]["size"], "counts": a["segmentation"]["counts"].encode()}
            assert a["bbox"] == pytest.approx(mask_utils.toBbox(rle).tolist(), abs=1e-9)
            assert a["area"] == int(mask_utils.area(rle))
            assert 0.0 < a["visib_fract"] <= 1.0
            n += 1
    assert n >= 10, "the small dataset should hold a fair number of labels"


def test_backprojected_mask_pixels_land_on_the_object_mesh(small_dataset: Path) -> None:
    distances = []
    for split in SPLIT_NAMES:
        coco = load(small_dataset, split)
        images = {im["id"]: im for im in coco["images"]}
        for a in coco["annotations"]:
            im = images[a["image_id"]]
            depth = read_depth_png(small_dataset / im["depth_file"], im["depth_scale"])
            rle = {"size": a["segmentation"]["size"], "counts": a["segmentation"]["counts"].encode()}
            mask = mask_utils.decode(rle).astype(bool)
            pts_cam, _ = depth_to_points(depth, im["K"], mask)
            pts_world = transform_points(im["T_world_camera"], pts_cam)
            pts_obj = transform_points(invert_transform(a["T_world_object"]), pts_world)
            _, dist, _ = trimesh.proximity.closest_point(mesh_for("clamp", ()), pts_obj)
            distances.append(float(np.mean(dist)))
    # depth is quantised to 1 mm in the PNG, so the mean distance sits near 0.25 mm
    assert np.max(distances) < 0.002, f"worst mean distance {np.max(distances) * 1000:.2f} mm"


def test_split_assignment_is_seeded_and_covers_every_scene() -> None:
    splits = split_of_scenes(SMALL)
    assert splits == split_of_scenes(SMALL)
    assert sorted(splits) == sorted(["train", "train", "val", "test"])


def test_resuming_removes_what_a_killed_write_left_behind(tmp_path: Path) -> None:
    # a run killed while writing a shard leaves its temporary file in .parts; resuming must clear it
    out = tmp_path / "ds"
    (out / ".parts").mkdir(parents=True)
    (out / "dataset.json").write_text(json.dumps({"config_digest": config_digest(SMALL), "status": "in_progress"}))
    stale = out / ".parts" / ".tmp-000000.json.abc123.json"
    stale.write_text("{")
    assert prepare_output(SMALL, out, overwrite=False) is False
    assert not stale.exists()
    assert (out / "dataset.json").exists()


def test_same_arguments_give_identical_labels_and_images(small_dataset: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    generate(SMALL, again, workers=1)
    for split in SPLIT_NAMES:
        assert load(again, split) == load(small_dataset, split)
    for im in load(small_dataset, "train")["images"]:
        assert (again / im["file_name"]).read_bytes() == (small_dataset / im["file_name"]).read_bytes()
        assert (again / im["depth_file"]).read_bytes() == (small_dataset / im["depth_file"]).read_bytes()


def _cli(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "datagen", "--out", str(out), "--scenes", "6", "--views", "3", "--seed", "3",
        "--splits", "0.5,0.25,0.25", "--width", "320", "--height", "240", *extra,
    ]  # fmt: skip


@pytest.mark.slow
def test_a_killed_run_resumes_to_the_same_dataset(small_dataset: Path, tmp_path: Path) -> None:
    # the CLI's defaults differ from SMALL's clamp counts, so compare against a CLI reference run
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(_cli(out), cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parts = out / ".parts"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not (parts.exists() and any(parts.glob("*.json"))):
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(list((out / ".parts").glob("*.json")))
    assert 1 <= done_before < 6, f"the kill came too late to test resuming ({done_before} scenes done)"
    assert json.loads((out / "dataset.json").read_text())["status"] == "in_progress"
    subprocess.run(_cli(out), cwd=REPO, env=env, check=True, capture_output=True)
    ref = tmp_path / "reference"
    subprocess.run(_cli(ref), cwd=REPO, env=env, check=True, capture_output=True)
    for split in SPLIT_NAMES:
        assert load(out, split) == load(ref, split)
    files = sorted(p.relative_to(out) for p in (out / "images").rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(ref) for p in (ref / "images").rglob("*") if p.is_file())
    assert not list(out.rglob(".tmp-*"))
