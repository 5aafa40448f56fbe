"""The thesis baseline (section 3.3.3, Eqs. 3.10-3.15): depth at the box centre, back-projected.

For a box ``(x_min, y_min, x_max, y_max)`` in pixels:

    x_c = floor((x_max + x_min) / 2),   y_c = floor((y_max + y_min) / 2)      (3.10, 3.11)
    z_c = depth[y_c, x_c]                                                     (3.12)
    p_c = (K^-1 [x_c, y_c, 1]^T) z_c                                          (3.13, 3.14)
    p_base = T_base_camera p_c                                                (3.15)

``center`` keeps z as measured (the point on the clamp's visible surface);
``center_table`` replaces it by the known support height, as the thesis says z
"can be set through model knowledge of the table surface height" (the rail top
for ``clamp_on_rail``, where the clamp's bottom face rests, the table top
otherwise).  Neither measures orientation: ``has_yaw`` is False and the
rotation is the identity.
"""

from __future__ import annotations

import numpy as np

from common.types import FloatArray
from geometry.camera import backproject
from geometry.transforms import transform_points
from pose.records import DepthView, Detection, ObjectPose, Skipped
from pose.support import RAIL_TOP_Z
from sim import workcell as wc
from sim.records import Category


def box_centre_pixel(bbox_xyxy: FloatArray) -> tuple[int, int]:
    """``(x_c, y_c)`` = floor of the box centre (Eqs. 3.10, 3.11)."""
    x1, y1, x2, y2 = (float(v) for v in bbox_xyxy)
    return int(np.floor((x2 + x1) / 2.0)), int(np.floor((y2 + y1) / 2.0))


def centre_point(bbox_xyxy: FloatArray, view: DepthView) -> FloatArray | str:
    """Base-frame point (3,) m at the box centre's depth (Eqs. 3.10-3.15), or why there is none."""
    xc, yc = box_centre_pixel(bbox_xyxy)
    if not (0 <= xc < view.width and 0 <= yc < view.height):
        return f"box centre pixel ({xc}, {yc}) lies outside the {view.width}x{view.height} depth image"
    zc = float(view.depth[yc, xc])
    if not np.isfinite(zc) or zc <= 0:
        return f"no valid depth at the box centre pixel ({xc}, {yc})"
    p_c = backproject(np.array([xc, yc], dtype=np.float64), zc, view.K)
    return transform_points(view.T_base_camera, p_c)


def estimate_center(
    det: Detection, index: int, view: DepthView, table_height: bool = False, method: str = "center"
) -> ObjectPose | Skipped:
    """The baseline pose of one detection; with ``table_height`` z is the known support height."""
    p = centre_point(det.bbox_xyxy, view)
    if isinstance(p, str):
        return Skipped(index, p)
    if table_height:
        p = p.copy()
        p[2] = RAIL_TOP_Z if det.category_id == Category.CLAMP_ON_RAIL else wc.TABLE_TOP_Z
    T = np.eye(4)
    T[:3, 3] = p
    # the centre pixel may land anywhere on the clamp: std of a uniform spread over its extent, L / sqrt(12)
    half = 0.5 * np.array([wc.CLAMP_LENGTH, wc.CLAMP_LENGTH, wc.CLAMP_HEIGHT]) / np.sqrt(3.0)
    return ObjectPose(
        T_base_object=T,
        category_id=det.category_id,
        score=det.score,
        n_points=1,
        position_std=half,
        yaw_std=float("inf"),
        has_yaw=False,
        method=method,
        bbox_xyxy=np.asarray(det.bbox_xyxy, dtype=np.float64),
        detection_index=index,
        pixels=np.array([box_centre_pixel(det.bbox_xyxy)[::-1]], dtype=np.intp),
    )
