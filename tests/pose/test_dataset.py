"""Reading the datagen contract."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pose.dataset import load_split
from pose.errors import PoseError


def test_load_split_reads_the_rendered_contract(rendered: Path) -> None:
    split = load_split(rendered, "test")
    assert len(split) == 9 and split.depth_noise == "none" and split.seed == 11
    assert split.categories == {1: "clamp_on_rail", 2: "clamp_off_rail"}
    frame = split.frames[0]
    assert frame.view == "workstation" and frame.depth().shape == (480, 640) and frame.rgb().shape == (480, 640, 3)
    g = frame.labels[0]
    mask = g.mask()
    rows, cols = np.nonzero(mask)
    # the COCO box is tight on the visible mask (pixel edges)
    np.testing.assert_array_equal(g.bbox_xyxy, [cols.min(), rows.min(), cols.max() + 1, rows.max() + 1])


def test_load_split_errors(tmp_path: Path) -> None:
    with pytest.raises(PoseError, match="no split 'test'"):
        load_split(tmp_path, "test")
    (tmp_path / "annotations").mkdir()
    (tmp_path / "annotations" / "test.json").write_text("{not json")
    with pytest.raises(PoseError, match="cannot read"):
        load_split(tmp_path, "test")
    (tmp_path / "annotations" / "test.json").write_text(json.dumps({"images": [], "annotations": [], "categories": []}))
    with pytest.raises(PoseError, match="has no images"):
        load_split(tmp_path, "test")
    (tmp_path / "annotations" / "test.json").write_text(json.dumps({"images": [{"id": 1}], "annotations": []}))
    with pytest.raises(PoseError, match="does not follow the datagen COCO contract"):
        load_split(tmp_path, "test")
