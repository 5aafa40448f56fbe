"""From a detection box and a depth image to the clamp's 3-D points in the base frame.

Boxes are ``(x1, y1, x2, y2)`` in the pixel-edge convention (pixel column ``c``
covers ``c <= x < c + 1``), so the pixels of a box are the columns
``ceil(x1 - 1/2) .. floor(x2 - 1/2)`` and the rows likewise.  Depth pixels
become camera points ``p_c = Z K^-1 [u, v, 1]^T`` and base points
``p_b = T_base_camera p_c`` (``geometry.camera``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from common.types import FloatArray, IntArray
from geometry.camera import depth_to_points
from geometry.transforms import transform_points
from pose.config import ClusterConfig


@dataclass(frozen=True)
class PixelBox:
    """Pixel index ranges of a box clipped to the image: rows ``r0 <= r < r1``, columns ``c0 <= c < c1``."""

    r0: int
    r1: int
    c0: int
    c1: int

    @property
    def size(self) -> int:
        """Number of pixels."""
        return max(0, self.r1 - self.r0) * max(0, self.c1 - self.c0)


def box_problem(bbox_xyxy: FloatArray, width: int, height: int) -> str | None:
    """Why a box (4,) gives no pixels of a ``width`` x ``height`` image, or None when it is usable."""
    b = np.asarray(bbox_xyxy, dtype=np.float64)
    if b.shape != (4,) or not np.all(np.isfinite(b)):
        return f"bbox {b.tolist()} is not four finite numbers"
    if b[2] <= b[0] or b[3] <= b[1]:
        return f"bbox {b.tolist()} is empty (expected x1 < x2 and y1 < y2)"
    if b[2] <= 0 or b[3] <= 0 or b[0] >= width or b[1] >= height:
        return f"bbox {b.tolist()} lies entirely outside the {width}x{height} image"
    return None


def pixel_box(bbox_xyxy: FloatArray, width: int, height: int, pad: float = 0.0) -> PixelBox:
    """Pixels whose centres lie inside the box grown by ``pad`` pixels, clipped to the image."""
    x1, y1, x2, y2 = (float(v) for v in bbox_xyxy)
    c0 = max(0, int(np.ceil(x1 - pad - 0.5)))
    c1 = min(width, int(np.floor(x2 + pad - 0.5)) + 1)
    r0 = max(0, int(np.ceil(y1 - pad - 0.5)))
    r1 = min(height, int(np.floor(y2 + pad - 0.5)) + 1)
    return PixelBox(r0, r1, c0, c1)


def box_points(
    depth: FloatArray,
    K: FloatArray,
    T_base_camera: FloatArray,
    box: PixelBox,
    mask: NDArray[np.bool_] | None = None,
) -> tuple[FloatArray, IntArray]:
    """Base-frame points (n, 3) m of the valid depth pixels in ``box`` (and ``mask``), and their (row, col) (n, 2).

    Depth 0, negative or non-finite is no reading and is dropped.
    """
    sub = depth[box.r0 : box.r1, box.c0 : box.c1]
    m = None if mask is None else mask[box.r0 : box.r1, box.c0 : box.c1]
    # shift the principal point so that sub-image pixels back-project like the full image's
    K_sub = K.copy()
    K_sub[0, 2] -= box.c0
    K_sub[1, 2] -= box.r0
    pts_cam, pix = depth_to_points(sub, K_sub, m)
    pix = pix + np.array([box.r0, box.c0])
    return transform_points(T_base_camera, pts_cam), pix


def cluster_labels(pixels: IntArray, ranges: FloatArray, cfg: ClusterConfig) -> IntArray:
    """Connected components (n,) of depth pixels: neighbours link across no depth jump.

    Two points link when their pixels (n, 2) (row, col) are at most ``neighbour_px`` apart
    (Chebyshev) and their ranges Z (n,) m differ by less than ``jump``: a surface stays
    one piece under depth noise, while an object standing in front of another does not.
    """
    n = len(pixels)
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    r0, c0 = pixels.min(axis=0)
    rows, cols = pixels[:, 0] - r0, pixels[:, 1] - c0
    grid = np.full((int(rows.max()) + 1, int(cols.max()) + 1), -1, dtype=np.intp)
    grid[rows, cols] = np.arange(n)
    k = cfg.neighbour_px
    src: list[IntArray] = []
    dst: list[IntArray] = []
    for dr in range(0, k + 1):
        for dc in range(-k, k + 1):
            if dr == 0 and dc <= 0:
                continue  # each unordered offset once
            rr, cc = rows + dr, cols + dc
            ok = (rr < grid.shape[0]) & (cc >= 0) & (cc < grid.shape[1])
            j = np.full(n, -1, dtype=np.intp)
            j[ok] = grid[rr[ok], cc[ok]]
            i = np.flatnonzero(j >= 0)
            i = i[np.abs(ranges[i] - ranges[j[i]]) < cfg.jump]
            src.append(i)
            dst.append(j[i])
    a, b = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.intp)


def largest_cluster(labels: IntArray) -> NDArray[np.bool_]:
    """Mask (n,) of the most populous label."""
    if len(labels) == 0:
        return np.zeros(0, dtype=bool)
    counts = np.bincount(labels)
    return labels == int(np.argmax(counts))
