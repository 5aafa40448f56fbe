"""Running the methods over a dataset split: boxes from labels or detector, camera from labels or calibration.

This is the loop behind ``python -m pose estimate`` and ``python -m pose eval``; it
reads each image once and gives every method the same boxes.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common.types import FloatArray
from dataset import ImageRecord, Split
from pose.config import RobustConfig
from pose.errors import PoseError
from pose.estimate import estimate_detailed
from pose.records import Detection, ObjectPose, Skipped


def load_detector(weights: str | Path) -> Any:
    """``detector.Detector`` loaded from ``weights``; PoseError when the package or the file is missing or bad."""
    path = Path(weights)
    try:
        from detector import Detector
    except ImportError as exc:
        raise PoseError(f"--weights needs the detector package (detector/), which cannot be imported: {exc}") from None
    if not path.is_file():
        raise PoseError(
            f"detector weights {path} not found (train them with `make train-detector`; "
            "the shipped ones are detector/weights/best.pt)"
        )
    try:
        return Detector.load(path)
    except (ValueError, OSError, RuntimeError, KeyError) as exc:
        raise PoseError(f"cannot load detector weights {path}: {exc}") from None


def truth_detections(frame: ImageRecord, masks: bool = False) -> list[Detection]:
    """One detection per labelled clamp: its COCO box, score 1, its category (and visible mask)."""
    return [Detection(g.bbox_xyxy, 1.0, g.category_id, g.mask() if masks else None) for g in frame.annotations]


def detector_detections(detector: Any, rgb: NDArray[np.uint8]) -> list[Detection]:
    """The detector's boxes ``(bbox_xyxy, score, category_id)`` as :class:`Detection` records."""
    return [Detection(np.asarray(b, dtype=np.float64), float(s), int(c)) for b, s, c in detector.detect(rgb)]


@dataclass(frozen=True)
class FrameResult:
    """One image: the boxes and camera pose used and, per method, its poses and skipped detections."""

    frame: ImageRecord
    detections: list[Detection]
    results: dict[str, tuple[list[ObjectPose], list[Skipped]]]
    T_base_camera: FloatArray  # (4, 4)
    seconds: dict[str, float] = field(default_factory=dict)  # wall time of each method on this image


def run_split(
    split: Split,
    methods: Sequence[str],
    detector: Any | None = None,
    T_base_camera: FloatArray | None = None,
    config: RobustConfig | None = None,
    limit: int | None = None,
) -> Iterator[FrameResult]:
    """Estimate every image of ``split`` with every method.

    ``detector`` None: ground-truth boxes; ``T_base_camera`` None: each image's labelled
    ``T_world_camera`` (the world frame is the base frame), else that calibration for all.
    """
    frames = split.images if limit is None else split.images[:limit]
    for frame in frames:
        cam = frame.require_camera()
        depth = cam.depth()
        if detector is None:
            dets = truth_detections(frame)
            size = (frame.width, frame.height)
        else:
            rgb = frame.rgb()
            dets = detector_detections(detector, rgb)
            size = (rgb.shape[1], rgb.shape[0])
        T = cam.T_base_camera if T_base_camera is None else T_base_camera
        results, seconds = {}, {}
        for m in methods:
            t0 = time.perf_counter()
            results[m] = estimate_detailed(dets, depth, cam.K, T, m, config, image_size=size)
            seconds[m] = time.perf_counter() - t0
        yield FrameResult(frame, dets, results, np.asarray(T, dtype=np.float64), seconds)
