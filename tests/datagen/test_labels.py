"""Labels of one view from a constructed object-index image: exact boxes, areas, visibility and skip reasons."""

from __future__ import annotations

import numpy as np
from pycocotools import mask as mask_utils

from datagen.config import LabelConfig
from datagen.labels import tight_box, view_annotations
from geometry.camera import look_at
from geometry.transforms import transform_from
from sim.masks import amodal_mask
from sim.records import Category, Material, ObjectSpec, View

K = np.array([[500.0, 0.0, 79.5], [0.0, 500.0, 59.5], [0.0, 0.0, 1.0]])
VIEW = View(K=K, T_world_camera=look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], up=(1.0, 0.0, 0.0)), width=160, height=120)
GREY = Material(rgba=(0.5, 0.5, 0.5, 1.0))


def box(name: str, x: float, category: str | None = "clamp_off_rail") -> ObjectSpec:
    """A 40 x 20 x 10 mm box on the table under the camera, shifted by ``x`` (m) along world x."""
    return ObjectSpec(name, "box", (0.04, 0.02, 0.01), transform_from(np.eye(3), [x, 0.0, 0.005]), GREY, category)


def test_tight_box_uses_pixel_edges() -> None:
    m = np.zeros((10, 12), bool)
    m[2:5, 3:9] = True
    m[7, 1] = True
    assert tight_box(m) == [1.0, 2.0, 8.0, 6.0]


def test_boxes_areas_visibility_and_masks_are_those_of_the_index_image() -> None:
    objects = (box("a", -0.03), box("b", 0.03), box("distractor", 0.0, category=None))
    full = [amodal_mask(o, VIEW) for o in objects[:2]]
    assert all(20 * 10 <= f.sum() <= 22 * 12 for f in full)  # 20 x 10 px at 2 mm per px, edges rasterised
    index = np.full((VIEW.height, VIEW.width), -1)
    index[full[0]] = 0
    index[full[1]] = 1
    rows = np.flatnonzero(full[1].any(axis=1))
    index[rows[0] : rows[0] + 4][full[1][rows[0] : rows[0] + 4]] = 2  # the distractor hides b's first 4 rows
    anns, skipped = view_annotations(objects, VIEW, index, LabelConfig())
    assert skipped == {} and [a["object_name"] for a in anns] == ["a", "b"]
    for a, f, i in zip(anns, full, (0, 1)):
        visible = index == i
        assert a["category_id"] == int(Category.CLAMP_OFF_RAIL) and a["iscrowd"] == 0
        assert a["area"] == int(visible.sum()) and a["bbox"] == tight_box(visible)
        assert a["visib_fract"] == round(visible.sum() / f.sum(), 4)
        np.testing.assert_array_equal(mask_utils.decode(a["segmentation"]).astype(bool), visible)
    assert anns[0]["visib_fract"] == 1.0 and anns[1]["visib_fract"] < 1.0
    assert anns[1]["bbox"][1] == rows[0] + 4 and anns[1]["bbox"][3] == rows[-1] - rows[0] + 1 - 4


def test_skip_reasons() -> None:
    objects = (box("hidden", -0.03), box("sliver", 0.03), box("away", 5.0))
    index = np.full((VIEW.height, VIEW.width), -1)
    hidden = amodal_mask(objects[0], VIEW)
    keep = np.flatnonzero(hidden.ravel())[:30]  # 30 visible pixels of about 230: under 15 %
    index.ravel()[keep] = 0
    sliver = np.flatnonzero(amodal_mask(objects[1], VIEW).ravel())[:10]  # fewer than 16 pixels
    index.ravel()[sliver] = 1
    anns, skipped = view_annotations(objects, VIEW, index, LabelConfig())
    assert anns == [] and skipped == {"mostly_occluded": 1, "too_few_pixels": 1, "outside_view": 1}
    # the same hidden clamp is labelled once the threshold allows it
    anns, _ = view_annotations(objects[:1], VIEW, index, LabelConfig(min_visib_fract=0.1))
    assert anns[0]["area"] == 30 and anns[0]["visib_fract"] == round(30 / hidden.sum(), 4)
