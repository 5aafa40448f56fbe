"""The workstation camera's blind spot behind the bin, and a look into it with the camera on the hand.

The workstation camera stands low on the robot's left: a bin on that side hides
a band of table about 10 cm deep beyond its wall (:func:`blind_spot`: the bin's
top rim cast from the camera's centre onto the table, less the bin's own
footprint).  No look from that camera finds a clamp lying there.  The hand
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

import cv2
import numpy as np
import shapely
import shapely.geometry as sg

from common.types import FloatArray
from demo.collision import KNOWN_GROW, MIN_OBSTACLE_HEIGHT, bin_boxes, box_distance
from geometry.camera import depth_to_points
from geometry.transforms import transform_points
from pose.records import Detection
from pose.support import known_support_height
from sim import workcell as wc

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


def view_pose(region: sg.Polygon, distance: float = VIEW_HEIGHT, tilt_deg: float = 0.0) -> FloatArray:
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
    region: sg.Polygon, depth: FloatArray, K: FloatArray, T_base_camera: FloatArray, T_base_bin: FloatArray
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
