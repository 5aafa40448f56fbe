"""Synthetic depth images by ray casting trimesh meshes: exact scenes with known poses."""

from __future__ import annotations

import numpy as np
import trimesh

from geometry.camera import backproject
from geometry.transforms import invert_transform, transform_points
from sim import workcell as wc
from sim.assets import mesh_for


def workcell_meshes() -> list[trimesh.Trimesh]:
    """The table top (z = 0) and the rails as plain boxes, base frame."""
    table = trimesh.creation.box(extents=(wc.TABLE_X[1] - wc.TABLE_X[0], wc.TABLE_Y[1] - wc.TABLE_Y[0], 0.04))
    table.apply_translation(((wc.TABLE_X[0] + wc.TABLE_X[1]) / 2, 0.0, wc.TABLE_TOP_Z - 0.02))
    rails = []
    for x in wc.RAIL_X:
        r = trimesh.creation.box(extents=(wc.RAIL_WIDTH, wc.RAIL_Y[1] - wc.RAIL_Y[0], wc.RAIL_HEIGHT))
        r.apply_translation((x, 0.0, wc.TABLE_TOP_Z + wc.RAIL_HEIGHT / 2))
        rails.append(r)
    return [table, *rails]


def clamp_at(T_base_object: np.ndarray) -> trimesh.Trimesh:
    """The clamp mesh placed at ``T_base_object``."""
    m = mesh_for("clamp", ()).copy()
    m.apply_transform(T_base_object)
    return m


def render_depth(
    meshes: list[trimesh.Trimesh],
    K: np.ndarray,
    T_base_camera: np.ndarray,
    width: int,
    height: int,
    window: tuple[int, int, int, int] | None = None,
) -> np.ndarray:
    """Depth Z (H, W) m of the first hit along each pixel's ray; 0 where nothing is hit or outside ``window``.

    ``window`` = (r0, r1, c0, c1) limits the rays cast (the rest stays 0).
    """
    scene = trimesh.util.concatenate(meshes)
    r0, r1, c0, c1 = window or (0, height, 0, width)
    rows, cols = np.mgrid[r0:r1, c0:c1]
    uv = np.stack([cols.ravel(), rows.ravel()], axis=1).astype(np.float64)
    rays_cam = backproject(uv, np.ones(len(uv)), K)
    dirs = rays_cam @ T_base_camera[:3, :3].T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.tile(T_base_camera[:3, 3], (len(uv), 1))
    hits, ray_idx, _ = trimesh.ray.ray_triangle.RayMeshIntersector(scene).intersects_location(
        origins, dirs, multiple_hits=False
    )
    depth = np.zeros((height, width))
    z = transform_points(invert_transform(T_base_camera), hits)[:, 2]
    depth[rows.ravel()[ray_idx], cols.ravel()[ray_idx]] = z
    return depth
