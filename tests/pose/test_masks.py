"""The dark-pixel masks of detections: exact pixels of a synthetic picture."""

from __future__ import annotations

import numpy as np

from pose.masks import dark_mask, with_dark_mask
from pose.records import Detection


def picture() -> np.ndarray:
    rgb = np.full((40, 60, 3), 200, np.uint8)  # a light table
    rgb[10:20, 10:30] = 20  # a black clamp
    rgb[10:20, 30:40] = 25  # ... touching another dark object
    return rgb


def test_dark_mask_is_the_dark_pixels_of_the_box_grown_by_one() -> None:
    mask = dark_mask(picture(), [5, 5, 45, 25], pad=0)
    expected = np.zeros((40, 60), bool)
    expected[9:21, 9:41] = True
    np.testing.assert_array_equal(mask, expected)


def test_with_dark_mask_keeps_within_the_mask_a_detection_had() -> None:
    had = np.zeros((40, 60), bool)
    had[:, :30] = True  # e.g. one connected patch of depth points
    det = with_dark_mask(picture(), Detection(np.array([5.0, 5, 45, 25]), 0.0, 0, had))
    assert det.mask is not None and det.mask.sum() == 12 * 21 and not det.mask[:, 30:].any()
    plain = with_dark_mask(picture(), Detection(np.array([5.0, 5, 45, 25]), 0.5, 1))
    assert plain.mask is not None and plain.mask.sum() == 12 * 32  # no mask before: the dark pixels alone
