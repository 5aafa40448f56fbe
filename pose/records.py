"""Plain records passed between the steps: detections in, object poses and skips out."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.types import FloatArray
from geometry.transforms import yaw_of


@dataclass(frozen=True)
class Detection:
    """One detected object in the colour image.

    bbox_xyxy : (4,) float, pixels ``(x1, y1, x2, y2)`` in the pixel-edge convention of COCO
        boxes (pixel column ``c`` covers ``c <= x < c + 1``).
    score : detector confidence in [0, 1] (1 for ground-truth boxes).
    category_id : dataset category (1 ``clamp_on_rail``, 2 ``clamp_off_rail``; others: unknown support).
    mask : optional (H, W) bool visible-object mask, same pixels as the depth image.
    """

    bbox_xyxy: FloatArray
    score: float
    category_id: int
    mask: NDArray[np.bool_] | None = None


@dataclass(frozen=True)
class ObjectPose:
    """The estimated pose of one detected clamp in the robot base frame.

    T_base_object : (4, 4) maps clamp-frame coordinates (m) into the base frame; the clamp
        frame is sim's (origin at the centre of the base block's bottom face, x towards
        the lever, z up).
    position_std : (3,) one-sigma uncertainty of the origin along base x, y, z (m).
    yaw_std : one-sigma uncertainty of :attr:`yaw` (rad); ``inf`` when the method gives no yaw.
    has_yaw : False for the box-centre baseline, which measures no orientation (the rotation
        is then the identity and must not be used).
    n_points : depth pixels used (1 for the baseline).
    residual : RMS distance of the used points to the fitted clamp surface (m); 0 for the baseline.
    detection_index : index of the detection this pose came from.
    info : method-specific plain data (support surface, resting pose, hypothesis scores).
    pixels : (n, 2) (row, col) of the depth pixels used, for pictures; not written to JSON.
    """

    T_base_object: FloatArray
    category_id: int
    score: float
    n_points: int
    position_std: FloatArray
    yaw_std: float
    has_yaw: bool
    method: str
    bbox_xyxy: FloatArray
    detection_index: int
    residual: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    pixels: NDArray[np.intp] | None = field(default=None, repr=False)  # (n, 2) (row, col) of the used depth pixels

    @property
    def position(self) -> FloatArray:
        """Origin of the clamp frame in the base frame, (3,) m."""
        return self.T_base_object[:3, 3].copy()

    @property
    def yaw(self) -> float:
        """Heading of the clamp's x axis about the base z axis (the table normal), rad in (-pi, pi]."""
        return yaw_of(self.T_base_object)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (lists instead of arrays)."""
        return {
            "category_id": self.category_id,
            "score": self.score,
            "bbox": [float(v) for v in self.bbox_xyxy],
            "T_base_object": self.T_base_object.tolist(),
            "position": self.position.tolist(),
            "yaw": self.yaw if self.has_yaw else None,
            "position_std": [float(v) for v in self.position_std],
            "yaw_std": self.yaw_std if self.has_yaw else None,
            "n_points": self.n_points,
            "residual": self.residual,
            "method": self.method,
            "info": self.info,
        }


@dataclass(frozen=True)
class Skipped:
    """A detection that gave no pose, and why (one line)."""

    detection_index: int
    reason: str


def as_detection(item: Any, index: int = 0) -> Detection:
    """A :class:`Detection` from itself or a ``(bbox_xyxy, score, category_id[, mask])`` tuple.

    The tuple form is what ``detector.Detector.detect`` returns.
    """
    if isinstance(item, Detection):
        return item
    if not isinstance(item, (tuple, list)) or len(item) not in (3, 4):
        raise ValueError(
            f"detection {index}: expected a Detection or a (bbox_xyxy, score, category_id[, mask]) tuple, "
            f"got {type(item).__name__}"
        )
    box = np.asarray(item[0], dtype=np.float64)
    if box.shape != (4,):
        raise ValueError(f"detection {index}: bbox_xyxy must have shape (4,), got {box.shape}")
    mask = None if len(item) == 3 or item[3] is None else np.asarray(item[3], dtype=bool)
    return Detection(box, float(item[1]), int(item[2]), mask)


@dataclass(frozen=True)
class DepthView:
    """A checked depth image with its camera: what every method reads.

    depth : (H, W) float64 metric depth Z along the optical axis (m); 0 = no reading.
    K : (3, 3) OpenCV intrinsics.  T_base_camera : (4, 4) camera pose in the base frame.
    """

    depth: FloatArray
    K: FloatArray
    T_base_camera: FloatArray
    T_camera_base: FloatArray

    @property
    def height(self) -> int:
        """Image rows."""
        return int(self.depth.shape[0])

    @property
    def width(self) -> int:
        """Image columns."""
        return int(self.depth.shape[1])
