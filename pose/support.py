"""Support surfaces: the table and rails a clamp rests on, known from the workcell or fitted by RANSAC.

A *support plane* is ``n . p = d`` in the base frame with a unit normal ``n``
pointing up (``n_z > 0``); the height of a point above it is ``n . p - d``.
The known workcell has two: the table top ``z = TABLE_TOP_Z`` and the rail tops
``z = TABLE_TOP_Z + RAIL_HEIGHT`` over the rail footprints (``datagen.workcell``).
When the table's height in the base frame is not trusted, :func:`fit_planes`
finds the planes in the depth points instead (sequential RANSAC).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from datagen import workcell as wc
from pose.config import SupportConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

RAIL_TOP_Z = wc.TABLE_TOP_Z + wc.RAIL_HEIGHT
"""Base-frame z of the rail tops (m), where an on-rail clamp's bottom face rests."""


@dataclass(frozen=True)
class Plane:
    """``normal . p = offset`` in the base frame; ``normal`` (3,) unit with ``normal[2] > 0``; metres."""

    normal: FloatArray
    offset: float
    inliers: int = 0

    def height(self, points: FloatArray) -> FloatArray:
        """Signed height (n,) of base-frame points (n, 3) above the plane, m."""
        return points @ self.normal - self.offset

    def frame(self, near: FloatArray) -> FloatArray:
        """``T_base_support`` (4, 4): z along the normal, origin on the plane below ``near`` (3,), x along base x.

        For a horizontal plane this is a pure translation, so yaw in the support frame
        equals yaw in the base frame.
        """
        z = self.normal
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
        if np.linalg.norm(x) < 1e-6:  # normal along base x: not a support plane, but stay defined
            x = np.array([0.0, 1.0, 0.0]) - z[1] * z
        x /= np.linalg.norm(x)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2] = x, np.cross(z, x), z
        T[:3, 3] = near - self.height(near[None])[0] * z
        return T


TABLE_PLANE = Plane(np.array([0.0, 0.0, 1.0]), wc.TABLE_TOP_Z)
"""The known table top."""
RAIL_PLANE = Plane(np.array([0.0, 0.0, 1.0]), RAIL_TOP_Z)
"""The known rail tops (valid over the rail footprints only)."""


def on_rail_footprint(xy: FloatArray, grow: float = 0.0) -> BoolArray:
    """Whether base-frame points (n, 2) lie over a rail, its footprint grown by ``grow`` (m); (n,) bool."""
    x, y = xy[:, 0], xy[:, 1]
    inside_y = (y >= wc.RAIL_Y[0] - grow) & (y <= wc.RAIL_Y[1] + grow)
    near_x = np.min(np.abs(x[:, None] - np.asarray(wc.RAIL_X)[None]), axis=1) <= wc.RAIL_WIDTH / 2 + grow
    return inside_y & near_x


def known_support_height(xy: FloatArray, grow: float = 0.0) -> FloatArray:
    """Base z (n,) of the workcell's top surface under points (n, 2): rail top over rails, else table top."""
    return np.where(on_rail_footprint(xy, grow), RAIL_TOP_Z, wc.TABLE_TOP_Z)


def known_support_mask(points: FloatArray, cfg: SupportConfig) -> BoolArray:
    """Points (n, 3) that belong to the known table or rails (top faces and rail sides); (n,) bool.

    A point belongs to the workcell when it is less than ``margin`` above the table, or over a
    rail footprint grown by ``rail_grow`` and less than ``margin`` above the rail top.
    """
    over_rail = on_rail_footprint(points[:, :2], cfg.rail_grow)
    top = np.where(over_rail, RAIL_TOP_Z, wc.TABLE_TOP_Z)
    return points[:, 2] - top < cfg.margin


def fit_plane(points: FloatArray, cfg: SupportConfig, rng: np.random.Generator) -> Plane | None:
    """RANSAC plane through points (n, 3) with a near-vertical normal, refined by least squares; None if none.

    Each hypothesis is the plane through three random points; the one with the most
    inliers (distance < ``ransac_threshold``) whose normal is within ``ransac_max_tilt_deg``
    of base +z wins and is refitted to its inliers (smallest singular vector).
    """
    n = len(points)
    if n < max(3, cfg.ransac_min_inliers):
        return None
    cos_tilt = np.cos(np.radians(cfg.ransac_max_tilt_deg))
    idx = rng.integers(0, n, size=(cfg.ransac_iterations, 3))
    a, b, c = points[idx[:, 0]], points[idx[:, 1]], points[idx[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    normals[ok] /= norms[ok, None]
    normals *= np.where(normals[:, 2:3] < 0, -1.0, 1.0)
    ok &= normals[:, 2] >= cos_tilt
    if not np.any(ok):
        return None
    normals, offsets = normals[ok], np.einsum("ij,ij->i", normals[ok], a[ok])
    counts = (np.abs(points @ normals.T - offsets[None]) < cfg.ransac_threshold).sum(axis=0)
    best = int(np.argmax(counts))
    inl = np.abs(points @ normals[best] - offsets[best]) < cfg.ransac_threshold
    if inl.sum() < cfg.ransac_min_inliers:
        return None
    centre = points[inl].mean(axis=0)
    normal = np.linalg.svd(points[inl] - centre, full_matrices=False)[2][2]
    normal = normal if normal[2] > 0 else -normal
    if normal[2] < cos_tilt:
        return None
    inl = np.abs((points - centre) @ normal) < cfg.ransac_threshold
    return Plane(normal, float(centre @ normal), int(inl.sum()))


def fit_planes(points: FloatArray, cfg: SupportConfig, max_planes: int = 2) -> list[Plane]:
    """Up to ``max_planes`` support planes found one after the other (inliers removed), largest first."""
    rng = np.random.default_rng(cfg.seed)
    planes: list[Plane] = []
    rest = points
    for _ in range(max_planes):
        plane = fit_plane(rest, cfg, rng)
        if plane is None:
            break
        planes.append(plane)
        rest = rest[np.abs(plane.height(rest)) >= cfg.ransac_threshold]
    return planes


def plane_support_mask(points: FloatArray, planes: list[Plane], cfg: SupportConfig) -> BoolArray:
    """Points (n, 3) on a fitted plane (``|height| < margin``) or below the lowest one; (n,) bool."""
    out = np.zeros(len(points), dtype=bool)
    if not planes:
        return out
    for plane in planes:
        out |= np.abs(plane.height(points)) < cfg.margin
    lowest = min(planes, key=lambda p: p.offset)
    return out | (lowest.height(points) < cfg.margin)


def plane_under(points: FloatArray, planes: list[Plane], cfg: SupportConfig) -> Plane | None:
    """The highest fitted plane that the object points (n, 3) rest on (their 5th height percentile >= 0)."""
    best: Plane | None = None
    best_level = -np.inf
    for plane in planes:
        h = plane.height(points)
        level = -float(np.percentile(h, 5))  # how far up the plane reaches into the object
        if float(np.percentile(h, 5)) >= -cfg.margin and level > best_level:
            best, best_level = plane, level
    return best
