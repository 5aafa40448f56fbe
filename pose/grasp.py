"""Top-down grasps of a clamp by the Panda hand, for the demo.

Frames
------
base
    The robot base frame = world frame, z up (metres).
object
    The clamp frame of :class:`~pose.records.ObjectPose` (origin at the centre of the
    base block's bottom face, x towards the lever, y across the 20 mm width, z up).
tcp
    ``panda_grasptarget`` (``sim.robot.TCP_LINK``): between the fingertips, z out of
    the hand, the fingers close along y.

The grasp ``T_base_tcp`` has

- ``z_tcp = -z_base`` (straight down);
- ``y_tcp`` horizontal and across the clamp: ``Rz(yaw) e_y`` from the clamp's heading
  ``yaw`` (for a clamp standing on its end, whose x axis is vertical, the horizontal
  part of its y axis); of the two opposite choices (the hand is symmetric under a half
  turn about ``z_tcp``) the one whose ``x_tcp`` heading is closest to ``reference_yaw``,
  by default the heading of the TCP in the robot's home pose, so the wrist turns least;
- ``x_tcp = y_tcp x z_tcp``;
- the origin midway between the clamp's extremes along ``y_tcp`` over the strip the finger pads
  span (``|x_tcp| <= PAD_HALF_WIDTH`` around the base block's centre, above the fingertips): the
  fingers close symmetrically about the TCP, so for an upright clamp this is the base block's
  centre, and for a clamp on its side, whose lever stands 10 mm proud of the base along the
  closing direction, it is the middle of base and lever together; at height
  ``max(c_z, support_z + FINGERTIP_REACH + fingertip_clearance)``, where
  ``c = T_base_object (0, 0, grasp_height)`` is the grasp point (default 12 mm above the
  bottom face of an upright clamp, so that the pads pinch the top of the 8 mm base block
  and the lever and knob above it), and the fingertips, which reach
  ``FINGERTIP_REACH`` = 7.2 mm beyond the TCP (Panda finger collision meshes), stay
  ``fingertip_clearance`` above the table or rail the clamp rests on.

``approach_pose`` is the same orientation ``approach_height`` higher along base z: the
hand descends straight down from it to the grasp.
"""

from __future__ import annotations

import numpy as np

from common.types import FloatArray
from geometry.transforms import check_transform, frame_from_axes, transform_points, yaw_of
from pose.clamp_model import clamp_model
from pose.config import GraspConfig
from pose.records import ObjectPose
from sim import robot
from sim import workcell as wc

FINGERTIP_REACH = 0.0072
"""How far the Panda fingertips reach beyond the TCP along its z axis (m), from the finger collision meshes."""
PAD_HALF_WIDTH = 0.0105
"""Half the width of a Panda finger along the TCP x axis (m), from the finger collision meshes."""
HOME_TCP_YAW = yaw_of(robot.tcp_pose(robot.HOME_QPOS))
"""Heading of the TCP x axis in the home pose (rad)."""


def grasp_frame(yaw_across: FloatArray, position: FloatArray, reference_yaw: float) -> FloatArray:
    """``T_base_tcp`` (4, 4) pointing down at ``position`` (3,) with fingers closing along ``yaw_across`` (2,)."""
    R = frame_from_axes(np.array([yaw_across[0], yaw_across[1], 0.0]), np.array([0.0, 0.0, -1.0]), "yz")
    x, y, z = R[:, 0], R[:, 1], R[:, 2]
    # half-turn symmetry of the hand: keep the x heading nearest the reference
    if np.cos(np.arctan2(x[1], x[0]) - reference_yaw) < 0:
        x, y = -x, -y
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, position
    return T


def grasp_pose(obj: ObjectPose, config: GraspConfig | None = None, reference_yaw: float = HOME_TCP_YAW) -> FloatArray:
    """``T_base_tcp`` (4, 4) of a top-down grasp of the clamp; see the module docstring.

    Raises
    ------
    ValueError
        If the pose has no orientation (the box-centre baseline) or is not rigid.
    """
    if not obj.has_yaw:
        raise ValueError(f"grasp_pose: the {obj.method!r} pose has no orientation; use the robust method")
    T = check_transform(obj.T_base_object, "T_base_object")
    return grasp_of_transform(T, float(obj.info.get("support_z", T[2, 3])), config, reference_yaw)


def grasp_of_transform(
    T_base_object: FloatArray,
    support_z: float,
    config: GraspConfig | None = None,
    reference_yaw: float = HOME_TCP_YAW,
    lengthwise: bool = False,
) -> FloatArray:
    """``T_base_tcp`` (4, 4) of the top-down grasp of a clamp at ``T_base_object`` (4, 4) resting on a
    surface at height ``support_z`` (m); the functional core of :func:`grasp_pose`.

    ``lengthwise`` closes the fingers along the clamp's long axis instead, on the end faces of its base
    block, as low as the fingertip clearance allows (the other grasp, where the hand across the clamp
    would touch a neighbour or the bin).
    """
    cfg = config or GraspConfig()
    T = np.asarray(T_base_object, dtype=np.float64)
    R = T[:3, :3]
    x_h = R[:2, 0]
    lying_along = np.linalg.norm(x_h) > 0.5
    across = np.array([-x_h[1], x_h[0]]) if lying_along else R[:2, 1]
    if lengthwise:
        across = x_h if lying_along else R[:2, 2]
    if np.linalg.norm(across) < 1e-6:
        across = np.array([0.0, 1.0])
    across = across / np.linalg.norm(across)
    lowest = support_z + FINGERTIP_REACH + cfg.fingertip_clearance
    c = transform_points(T, np.array([0.0, 0.0, cfg.grasp_height]))
    z = lowest if lengthwise else max(float(c[2]), lowest)
    centre = transform_points(T, np.array([0.0, 0.0, 0.5 * wc.CLAMP_BASE_HEIGHT]))[:2]
    lo, hi = swept_extent(T, centre, across, z - FINGERTIP_REACH)
    return grasp_frame(across, np.array([*(centre + 0.5 * (lo + hi) * across), z]), reference_yaw)


def swept_extent(
    T_base_object: FloatArray, centre: FloatArray, across: FloatArray, tip_z: float
) -> tuple[float, float]:
    """The clamp's extent (m) along ``across`` (2,), unit, from ``centre`` (2,), over the strip of width
    ``2 PAD_HALF_WIDTH`` that the fingers sweep, above the fingertips at ``tip_z`` (m); (0, 0) if none."""
    points = transform_points(T_base_object, clamp_model().points)
    rel = points[:, :2] - centre
    along = rel @ across
    side = rel @ np.array([-across[1], across[0]])
    swept = (np.abs(side) <= PAD_HALF_WIDTH) & (points[:, 2] >= tip_z)
    if not swept.any():
        return 0.0, 0.0
    return float(along[swept].min()), float(along[swept].max())


def finger_opening(T_base_object: FloatArray, T_base_tcp: FloatArray, margin: float) -> float:
    """How far each finger must open (m) to pass the clamp with ``margin`` to spare on each side, at most
    the hand's full opening."""
    lo, hi = swept_extent(T_base_object, T_base_tcp[:2, 3], T_base_tcp[:2, 1], T_base_tcp[2, 3] - FINGERTIP_REACH)
    return float(min(robot.FINGER_OPEN, max(-lo, hi) + margin))


def approach_pose(
    obj: ObjectPose, config: GraspConfig | None = None, reference_yaw: float = HOME_TCP_YAW
) -> FloatArray:
    """``T_base_tcp`` (4, 4) of the pre-grasp: the grasp raised by ``approach_height`` along base z."""
    cfg = config or GraspConfig()
    T = grasp_pose(obj, cfg, reference_yaw)
    T[2, 3] += cfg.approach_height
    return T
