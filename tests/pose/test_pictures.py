"""Overlay drawing and the rerun recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dataset import read_split
from pose.estimate import estimate
from pose.pictures import TILE, ZOOM, Recording, draw_overlay
from pose.pipeline import truth_detections


def test_overlay_and_recording(rendered: Path, tmp_path: Path) -> None:
    frame = read_split(rendered, "test").images[0]
    cam = frame.require_camera()
    dets = truth_detections(frame)
    depth = cam.depth()
    poses = estimate(dets, depth, cam.K, cam.T_base_camera)
    rgb = frame.rgb()
    img = draw_overlay(rgb, cam.K, cam.T_base_camera, dets, poses, frame.annotations, {i: i for i in range(len(dets))})
    assert img.shape == (480 + TILE * ZOOM, 640, 3) and img.dtype == np.uint8
    changed = np.any(img[:480] != rgb, axis=2)
    for p in poses:  # the used pixels are painted
        assert changed[p.pixels[:, 0], p.pixels[:, 1]].mean() > 0.9
    rec = Recording(tmp_path / "r.rrd")
    rec.log_image(rgb, depth.astype(np.float64), cam.K, cam.T_base_camera, poses, frame.annotations)
    path = rec.close()
    assert path.stat().st_size > 1000 and not (tmp_path / ".tmp-r.rrd").exists()
