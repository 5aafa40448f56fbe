"""Support surfaces: the table and rails a clamp rests on, known from the workcell or fitted by RANSAC.

A *support plane* is ``n . p = d`` in the base frame with a unit normal ``n``
pointing up (``n_z > 0``); the height of a point above it is ``n . p - d``.
The known workcell has two: the table top ``z = TABLE_TOP_Z`` and the rail tops
``z = TABLE_TOP_Z + RAIL_HEIGHT`` over the rail footprints (``sim.workcell``).
When the table's height (or level) in the base frame is not trusted, :func:`fit_table`
finds it in the depth image (RANSAC) and :func:`levelling` gives the rigid motion
that puts it back onto ``z = TABLE_TOP_Z``; the rails keep their place on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.types import BoolArray, FloatArray
from geometry.transforms import frame_from_axes, rotation_between
from pose.config import SupportConfig
from sim import workcell as wc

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
        try:
            R = frame_from_axes(z, [1.0, 0.0, 0.0], "zx", tol=1e-6)
        except ValueError:  # normal along base x: not a support plane, but stay defined
            R = frame_from_axes(z, [0.0, 1.0, 0.0], "zx")
        T = np.eye(4)
        T[:3, :3] = R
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


def fit_table(points: FloatArray, cfg: SupportConfig) -> Plane | None:
    """The table plane from base-frame points (n, 3) (an even subset of at most ``ransac_points``).

    RANSAC finds the largest near-horizontal plane; when a second one lies ``RAIL_HEIGHT``
    (+- ``ransac_threshold``) below it, the first was the rail tops (a view of mostly
    rails) and the second is the table.
    """
    if len(points) > cfg.ransac_points:
        points = points[np.linspace(0, len(points) - 1, cfg.ransac_points).astype(np.intp)]
    rng = np.random.default_rng(cfg.seed)
    first = fit_plane(points, cfg, rng)
    if first is None:
        return None
    rest = points[np.abs(first.height(points)) >= cfg.ransac_threshold]
    second = fit_plane(rest, cfg, rng)
    if second is not None:
        # how far the second plane's inliers lie above the first: -RAIL_HEIGHT if it is the table under rail tops
        below = float(np.mean(first.height(rest[np.abs(second.height(rest)) < cfg.ransac_threshold])))
        if abs(below + wc.RAIL_HEIGHT) < cfg.ransac_threshold:
            return second
    return first


def levelling(plane: Plane) -> FloatArray:
    """``T_level_base`` (4, 4): the rigid motion that puts ``plane`` onto the known table top ``z = TABLE_TOP_Z``.

    The rotation turns the plane normal ``n`` onto +z about ``n x e_z`` (the smallest turn),
    then the plane is shifted along z; ``p_level = T_level_base p_base``.
    """
    n = plane.normal
    R = rotation_between(n, [0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = R
    # a point on the plane, p0 = offset * n, must land at z = TABLE_TOP_Z
    T[2, 3] = wc.TABLE_TOP_Z - float((R @ (plane.offset * n))[2])
    return T
