"""The workstation camera's blind spots, and a look into them with the camera on the hand.

The workstation camera stands low on the robot's left: a bin on that side hides
a band of table about 10 cm deep beyond its wall (:func:`blind_spot`: the bin's
top rim cast from the camera's centre onto the table, less the bin's own
footprint), and every tall object on the table hides the table behind it
(:func:`shadows`: where the camera's depth reading falls short of the table).
No look from that camera finds a clamp lying there.  The hand
carries a depth camera (:data:`sim.workcell.WRIST_CAMERA`); the robot holds
it above the band (:func:`view_pose`) and takes the depth points that stand
above the table or rail there, outside the bin, as objects
(:func:`objects_in`): one detection per connected patch of the picture, its
mask those points.  The pose estimator then fits the clamp model to each,
and only fits as tight as a weak detection's must be are acted on (a
distractor's points do not fit).  No detector looks at these pictures: it was
trained on the workstation camera's view.
"""

from __future__ import annotations

from typing import TypeAlias

import cv2
import numpy as np
import shapely
import shapely.geometry as sg

from common.types import BoolArray, FloatArray
from demo.collision import KNOWN_GROW, MIN_OBSTACLE_HEIGHT, bin_boxes, box_distance
from geometry.camera import depth_to_points, project
from geometry.transforms import invert_transform, transform_points
from pose.records import Detection
from pose.support import known_support_height
from sim import workcell as wc

Region: TypeAlias = sg.Polygon | sg.MultiPolygon
"""Table (base frame x, y, m) for the hand to look at."""
MIN_AREA_M2 = 0.002
"""A blind spot whose core (:data:`CLAMP_HALF_WIDTH` in from its edge) is smaller than this (m^2, 20 cm^2)
is not looked into: no clamp hides there (the thin strips the rim hides beside a side wall have no core)."""
CLAMP_HALF_WIDTH = 0.01
"""Half a clamp's narrowest extent (m): a clamp hidden whole lies in the blind spot this far from its edge."""
REACH_M = 0.85
"""Only the part of the blind spot within this distance of the robot base is looked into (m)."""
RIM_Z = 0.01
"""The rim is cast onto this height above the table (m): a clamp's middle."""
VIEW_HEIGHT = 0.35
"""The wrist camera looks down from this height above the table (m)."""
NEAR_VIEWS = ((0.25, 0.0), (0.30, 30.0))
"""(distance m, tilt deg) of the views tried, in order, where the arm cannot reach the view from
:data:`VIEW_HEIGHT` straight above (far out): lower, then leaning out from nearer the base."""
MAX_OBJECT_HEIGHT = 0.06
"""Depth points higher than this above their support are the hand's own fingers, not objects (m)."""
MIN_PIXELS = 25
"""Fewer connected pixels than this are noise, not an object (the pose estimator's own floor)."""
SHADOW_STEP_M = 0.005
"""Side of the table cells the objects' shadows are found in (m)."""
SHADOW_ZONE_MARGIN_M = 0.05
"""Shadows are looked for over the zone where clamps are laid out (:data:`sim.workcell.OBJECT_ZONE_X`, ``_Y``)
grown by this much (m); the robot's own base and links stand outside it."""
OCCLUDED_M = 0.02
"""A table cell is hidden when the depth reading on its ray falls this much short of it (m): something stands in
front of a clamp's middle there (depth noise stays under a few millimetres)."""
SHADOW_MIN_CORE_M2 = 0.0005
"""A shadow whose core (:data:`CLAMP_HALF_WIDTH` in from its edge) is smaller than this (m^2, 5 cm^2) hides no
clamp (a 7 cm box casts about 50 cm^2 of core; the looks come when no clamp is left in view, so what casts a
shadow then is a distractor)."""
SHADOW_GROW_M = 0.015
"""A shadow is looked into this much beyond its edge (m): a clamp hidden but for a sliver (15 %) pokes out."""


def bin_corners(T_base_bin: FloatArray, z: float) -> FloatArray:
    """The bin's four outer corners (4, 3) at height ``z`` above its floor, base frame (m)."""
    sx, sy = wc.BIN_SIZE[0] / 2, wc.BIN_SIZE[1] / 2
    local = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy)])
    return transform_points(T_base_bin, local)


def blind_spot(T_base_bin: FloatArray, T_base_camera: FloatArray) -> sg.Polygon | None:
    """The table the bin hides from the camera, beyond the bin's footprint and within reach; None when its core
    is smaller than :data:`MIN_AREA_M2` (the bin stands beyond the table as the camera sees it)."""
    eye = T_base_camera[:3, 3]
    rim = bin_corners(T_base_bin, wc.BIN_SIZE[2])
    t = (wc.TABLE_TOP_Z + RIM_Z - eye[2]) / (rim[:, 2] - eye[2])  # eye + t (rim - eye) meets the plane
    cast = eye[:2] + t[:, None] * (rim[:, :2] - eye[:2])
    foot = bin_corners(T_base_bin, 0.0)[:, :2]
    shadow = sg.MultiPoint([tuple(p) for p in np.vstack([cast, foot])]).convex_hull
    table = sg.box(wc.TABLE_X[0], wc.TABLE_Y[0], wc.TABLE_X[1], wc.TABLE_Y[1])
    hidden = shadow.difference(sg.MultiPoint([tuple(p) for p in foot]).convex_hull)
    hidden = hidden.intersection(table).intersection(sg.Point(0.0, 0.0).buffer(REACH_M))
    if hidden.buffer(-CLAMP_HALF_WIDTH).area < MIN_AREA_M2:
        return None
    return hidden if isinstance(hidden, sg.Polygon) else max(hidden.geoms, key=lambda g: g.area)


def shadow_cells() -> FloatArray:
    """Centres (nx, ny, 3) of the table cells searched for shadows, at a clamp's middle above the table or rail
    (m), x along the first axis."""
    h = SHADOW_STEP_M / 2
    m = SHADOW_ZONE_MARGIN_M
    xs = np.arange(wc.OBJECT_ZONE_X[0] - m + h, wc.OBJECT_ZONE_X[1] + m, SHADOW_STEP_M)
    ys = np.arange(wc.OBJECT_ZONE_Y[0] - m + h, wc.OBJECT_ZONE_Y[1] + m, SHADOW_STEP_M)
    xy = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
    return np.concatenate([xy, known_support_height(xy.reshape(-1, 2)).reshape(xy.shape[:2])[..., None] + RIM_Z], -1)


def hidden_cells(
    cells: FloatArray, depth: FloatArray, K: FloatArray, T_base_camera: FloatArray, T_base_bin: FloatArray
) -> BoolArray:
    """Which cells (n, 3) the camera cannot see: the depth reading (H, W) m at the pixel of each falls at least
    :data:`OCCLUDED_M` short of it, and what stands in front is not the bin (that is :func:`blind_spot`'s)."""
    local = transform_points(invert_transform(T_base_camera), cells)
    uv = np.rint(project(local, K)).astype(np.int64)
    h, w = depth.shape
    inside = (local[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    d = np.zeros(len(cells))
    d[inside] = depth[uv[inside, 1], uv[inside, 0]]
    hidden = (d > 0) & (d < local[:, 2] - OCCLUDED_M)
    idx = np.flatnonzero(hidden)
    front = transform_points(T_base_camera, local[idx] * (d[idx] / local[idx, 2])[:, None])  # what the ray meets
    for box in bin_boxes(T_base_bin):
        hidden[idx[box_distance(front, box) <= KNOWN_GROW]] = False
    foot = sg.MultiPoint([tuple(p) for p in bin_corners(T_base_bin, 0.0)[:, :2]]).convex_hull
    hidden &= ~shapely.contains_xy(foot.buffer(KNOWN_GROW), cells[:, 0], cells[:, 1])
    return hidden


def shadows(depth: FloatArray, K: FloatArray, T_base_camera: FloatArray, T_base_bin: FloatArray) -> list[sg.Polygon]:
    """The table the objects on it hide from the workstation camera, seen through its depth (H, W) m, ``K``
    (3, 3) and ``T_base_camera`` (4, 4): the connected regions of :func:`hidden_cells` whose core can hold a
    clamp (:data:`SHADOW_MIN_CORE_M2`), within reach, grown by :data:`SHADOW_GROW_M`; largest first."""
    grid_cells = shadow_cells()
    cells = grid_cells.reshape(-1, 3)
    grid = hidden_cells(cells, depth, K, T_base_camera, T_base_bin).reshape(grid_cells.shape[:2]).astype(np.uint8)
    r = int(round(CLAMP_HALF_WIDTH / SHADOW_STEP_M))
    core = cv2.erode(grid, np.ones((2 * r + 1, 2 * r + 1), np.uint8), borderValue=0)
    n, labels = cv2.connectedComponents(grid, connectivity=8)
    flat = labels.ravel()
    core_area = np.bincount(flat, weights=core.ravel(), minlength=n) * SHADOW_STEP_M**2  # per component, m^2
    out = []
    for k in range(1, n):
        if core_area[k] < SHADOW_MIN_CORE_M2:
            continue
        xy = cells[flat == k, :2]
        region = sg.MultiPoint([tuple(p) for p in xy]).convex_hull.buffer(SHADOW_STEP_M / 2 + SHADOW_GROW_M)
        region = region.intersection(sg.Point(0.0, 0.0).buffer(REACH_M))
        if isinstance(region, sg.Polygon) and not region.is_empty:
            out.append(region)
    return sorted(out, key=lambda g: -g.area)


VIEW_SPAN_M = 0.2
"""Hidden places whose bounds together span at most this much in x and in y (m) are looked into with one view:
the wrist camera sees about 35 by 49 cm of table from 25 cm."""


def views_of(regions: list[Region]) -> list[Region]:
    """The regions gathered into views, in order: each joins the first view it fits in (:data:`VIEW_SPAN_M`)."""
    views: list[Region] = []
    for r in regions:
        for i, v in enumerate(views):
            x0, y0, x1, y1 = v.union(r).bounds
            if x1 - x0 <= VIEW_SPAN_M and y1 - y0 <= VIEW_SPAN_M:
                views[i] = v.union(r)
                break
        else:
            views.append(r)
    return views


def view_pose(region: Region, distance: float = VIEW_HEIGHT, tilt_deg: float = 0.0) -> FloatArray:
    """T_base_tcp (4, 4) of the hand with the wrist camera looking at the table at the region's centroid from
    ``distance`` (m) along its optical axis, the axis tilted ``tilt_deg`` from straight down towards the
    robot base (the camera then stands nearer the base), the camera's x axis (and the TCP's) pointing away
    from the base."""
    c = np.array(region.centroid.coords[0])
    out = c / max(float(np.linalg.norm(c)), 1e-9)
    s, k = np.sin(np.radians(tilt_deg)), np.cos(np.radians(tilt_deg))
    T = np.eye(4)
    # TCP z along the optical axis (down, leaning outwards by the tilt), x outwards and up by it: y = z x x
    T[:3, 2] = [s * out[0], s * out[1], -k]
    T[:3, 0] = [k * out[0], k * out[1], s]
    T[:3, 1] = np.cross(T[:3, 2], T[:3, 0])
    eye = np.array([c[0], c[1], wc.TABLE_TOP_Z]) - distance * T[:3, 2]
    T[:3, 3] = eye - T[:3, :3] @ np.asarray(wc.WRIST_CAMERA_OFFSET)
    return T


def objects_in(
    region: Region, depth: FloatArray, K: FloatArray, T_base_camera: FloatArray, T_base_bin: FloatArray
) -> list[Detection]:
    """Detections (one per connected patch of at least :data:`MIN_PIXELS`, score 0) of the depth pixels
    (H, W) m whose points lie in ``region``, between :data:`~demo.collision.MIN_OBSTACLE_HEIGHT` and
    :data:`MAX_OBJECT_HEIGHT` above the table or rail under them, and not on the bin's walls
    (:data:`~demo.collision.KNOWN_GROW`)."""
    h, w = depth.shape
    pts, pix = depth_to_points(depth, K)
    p = transform_points(T_base_camera, pts)
    height = p[:, 2] - known_support_height(p[:, :2])
    keep = (height > MIN_OBSTACLE_HEIGHT) & (height < MAX_OBJECT_HEIGHT)
    keep &= shapely.contains_xy(region, p[:, 0], p[:, 1])
    for wall in bin_boxes(T_base_bin):  # the bin's own points, as in demo.collision.obstacle_points
        keep[keep] = box_distance(p[keep], wall) > KNOWN_GROW
    mask = np.zeros((h, w), np.uint8)
    mask[pix[keep, 0], pix[keep, 1]] = 1
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    out = []
    for k in range(1, n):
        x, y, bw, bh, area = (int(v) for v in stats[k])
        if area >= MIN_PIXELS:
            box = np.array([x, y, x + bw, y + bh], dtype=np.float64)
            out.append(Detection(box, 0.0, 0, labels == k))
    return out
