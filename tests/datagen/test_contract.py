"""What datagen writes reads back through the one reader of the contract, with every field datagen adds."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dataset import read_split

from .conftest import SMALL


def test_the_generated_splits_read_back_with_cameras_depth_and_truth(small_dataset: Path) -> None:
    splits = [read_split(small_dataset, name) for name in ("train", "val", "test")]
    assert sum(len(s) for s in splits) == SMALL.scenes * SMALL.views
    for split in splits:
        assert split.names == {1: "clamp_on_rail", 2: "clamp_off_rail"} and split.missing == ()
        assert (split.seed, split.depth_noise) == (SMALL.seed, SMALL.depth_noise)
    train = splits[0]
    assert {im.view for im in train} == {"workstation", "sampled"}
    frame = next(im for im in train if im.annotations)
    cam = frame.require_camera()
    assert frame.rgb().shape == (240, 320, 3) and cam.depth().shape == (240, 320)
    assert np.allclose(cam.T_base_camera[3], [0, 0, 0, 1]) and cam.K[2, 2] == 1.0
    for a in frame.annotations:
        rows, cols = np.nonzero(a.mask())
        # the COCO box is tight on the visible mask (pixel edges), and the area is its pixel count
        np.testing.assert_array_equal(a.bbox_xyxy, [cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])
        assert a.area == len(rows) and 0.0 < a.visib_fract <= 1.0 and a.object_name
        assert a.require_pose().shape == (4, 4) and a.image_id == frame.image_id
