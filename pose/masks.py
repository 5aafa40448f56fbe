"""Object masks of detections from the colour image: the clamp's dark pixels in its box.

A detection box also holds whatever stands beside the clamp (a distractor, the
end of a rail, a bin wall); where their depth continues the clamp's without a
jump, the depth clustering of :mod:`pose.robust` cannot tell them apart.  The
clamps are black plastic: inside the box (grown by ``pad`` pixels) the pixels
darker than Otsu's threshold of the box's grey levels are the clamp, grown by
one pixel for its anti-aliased rim.  The mask goes into
:class:`~pose.records.Detection` and restricts the depth points the same way a
segmentation mask would.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from pose.records import Detection


def dark_mask(rgb: NDArray[np.uint8], bbox_xyxy: ArrayLike, pad: int = 3) -> NDArray[np.bool_]:
    """(H, W) bool: the pixels of the box (pixel-edge xyxy, grown by ``pad``) darker than its Otsu threshold."""
    h, w = rgb.shape[:2]
    box = np.asarray(bbox_xyxy, dtype=np.float64)
    x0, y0 = int(max(0, np.floor(box[0]) - pad)), int(max(0, np.floor(box[1]) - pad))
    x1, y1 = int(min(w, np.ceil(box[2]) + pad)), int(min(h, np.ceil(box[3]) + pad))
    out = np.zeros((h, w), dtype=bool)
    if x1 <= x0 or y1 <= y0:
        return out
    grey = cv2.cvtColor(np.ascontiguousarray(rgb[y0:y1, x0:x1]), cv2.COLOR_RGB2GRAY)
    _, dark = cv2.threshold(grey, 0, 1, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    out[y0:y1, x0:x1] = cv2.dilate(dark.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return out


def with_dark_mask(rgb: NDArray[np.uint8], det: Detection) -> Detection:
    """The detection with its :func:`dark_mask`, within the mask it had if it had one."""
    dark = dark_mask(rgb, det.bbox_xyxy)
    return Detection(det.bbox_xyxy, det.score, det.category_id, dark if det.mask is None else dark & det.mask)
