"""Silhouettes of scene objects in a camera view, from their meshes: what a view would show without occlusion."""

from __future__ import annotations

import cv2
import numpy as np

from geometry.camera import project
from geometry.transforms import invert_transform, transform_points
from sim.assets import mesh_for
from sim.records import ObjectSpec, View


def amodal_mask(obj: ObjectSpec, view: View) -> np.ndarray:
    """Boolean (H, W) silhouette of ``obj`` as if nothing occluded it."""
    mesh = mesh_for(obj.shape, obj.size)
    T_camera_object = invert_transform(view.T_world_camera) @ obj.T_world_object
    pts = transform_points(T_camera_object, mesh.vertices)
    out = np.zeros((view.height, view.width), np.uint8)
    if np.any(pts[:, 2] <= 1e-3):
        return out.astype(bool)  # behind or at the camera: never labelled
    uv = project(pts, view.K)
    # OpenCV rasterises on pixel centres at integer coordinates, the same convention as K;
    # 4 bits of sub-pixel precision avoid rounding each corner to a whole pixel.  One call per
    # triangle: fillPoly on many overlapping polygons applies an even-odd rule and leaves holes.
    for tri in np.round(uv[mesh.faces] * 16).astype(np.int32):
        cv2.fillConvexPoly(out, tri, 1, lineType=cv2.LINE_8, shift=4)
    return out.astype(bool)
