"""The simulated workstation: every fixed dimension and pose, in one place.

World frame = robot base frame: origin at the centre of the Panda's mounting
flange, z up, x pointing away from the robot across the table, y to the
robot's left.  Metres.  The robot stands on the table, so the table top is the
plane z = TABLE_TOP_Z = 0.

Layout (top view, robot at the origin facing +x)::

        y
        ^      camera (left side, looking down ~30 deg)
        |  +---------------------------------------+
        |  |   rail 0      rail 1      rail 2      |
        |  |   o o         o o         o o         |
   0 ---R--|   o o         o o         o o         |---> x
        |  |   o o         o o         o o         |
        |  |              [ bin ]                  |
        |  +---------------------------------------+

Rails are aluminium profiles along y with two rows of holes; a clamp on a rail
has its peg in a hole and its base resting on the rail top.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geometry.camera import intrinsics_from_fov, look_at

# ----------------------------------------------------------------------- table
TABLE_TOP_Z = 0.0
"""World z of the table surface (m); the robot base sits on it."""
TABLE_X = (-0.30, 1.00)
"""Table extent along world x (m)."""
TABLE_Y = (-0.80, 0.80)
"""Table extent along world y (m)."""
TABLE_THICKNESS = 0.04
"""Thickness of the table top (m)."""

# ----------------------------------------------------------------------- rails
RAIL_X = (0.36, 0.50, 0.64)
"""World x of each rail's centre line (m)."""
RAIL_Y = (-0.42, 0.42)
"""Extent of every rail along world y (m)."""
RAIL_WIDTH = 0.05
"""Rail width across its length (m)."""
RAIL_HEIGHT = 0.012
"""Rail height above the table (m); rail top is at TABLE_TOP_Z + RAIL_HEIGHT."""
HOLE_DIAMETER = 0.0085
"""Diameter of the through holes in the rails (m)."""
HOLE_PITCH = 0.025
"""Distance between neighbouring holes along a rail (m)."""
HOLE_ROW_OFFSETS = (-0.0125, 0.0125)
"""Offsets of the two hole rows from the rail centre line, along x (m)."""

# ----------------------------------------------------------------------- clamp
CLAMP_LENGTH = 0.040
"""Clamp base length along its x axis (m)."""
CLAMP_WIDTH = 0.020
"""Clamp base width along its y axis (m)."""
CLAMP_BASE_HEIGHT = 0.008
"""Height of the clamp's base block (m)."""
CLAMP_LEVER = (0.016, 0.016, 0.010)
"""Lever block on the +x end of the base: length, width, height (m)."""
CLAMP_KNOB_RADIUS = 0.0055
"""Radius of the round knob on the -x end of the base (m)."""
CLAMP_KNOB_HEIGHT = 0.005
"""Height of the knob above the base (m)."""
CLAMP_PEG_RADIUS = 0.0038
"""Peg radius (m); fits a HOLE_DIAMETER hole with 0.45 mm clearance."""
CLAMP_PEG_LENGTH = 0.009
"""Peg length below the base (m); shorter than the rail so it never touches the table."""
CLAMP_HEIGHT = CLAMP_BASE_HEIGHT + CLAMP_LEVER[2]
"""Overall height of the clamp body above its bottom face (m)."""

# ------------------------------------------------------------------------- bin
BIN_SIZE = (0.18, 0.24, 0.10)
"""Outer bin size along x, y, z (m)."""
BIN_WALL = 0.006
"""Bin wall thickness (m)."""
BIN_ZONE_X = (0.34, 0.62)
"""Range of the bin centre along world x (m)."""
BIN_ZONE_Y = (-0.66, -0.58)
"""Range of the bin centre along world y (m): on the robot's right, beyond the rails (the data sets' side)."""
BIN_SIDES = ("right", "left")
"""Where the bin may stand: in :data:`BIN_ZONE_Y` on the robot's right, or in its mirror image on the left."""


def bin_zone_y(side: str) -> tuple[float, float]:
    """Range of the bin centre along world y (m) on the robot's ``side`` (one of :data:`BIN_SIDES`)."""
    if side not in BIN_SIDES:
        raise ValueError(f"bin side {side!r}: expected one of {', '.join(BIN_SIDES)}")
    return BIN_ZONE_Y if side == "right" else (-BIN_ZONE_Y[1], -BIN_ZONE_Y[0])


# --------------------------------------------------------------- object zones
OBJECT_ZONE_X = (0.28, 0.74)
"""Where clamps and distractors lying on the table are sampled, along x (m)."""
OBJECT_ZONE_Y = (-0.48, 0.48)
"""Where clamps and distractors lying on the table are sampled, along y (m)."""
ROBOT_KEEPOUT_RADIUS = 0.22
"""No object is placed closer than this to the robot base axis (m)."""


# ---------------------------------------------------------------------- camera
@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera model: image size, vertical field of view, clipping planes.

    The intrinsic matrix is square-pixel with the principal point at the image
    centre, ``fy = (height / 2) / tan(fovy / 2)`` (see geometry.camera.intrinsics_from_fov).
    """

    width: int = 640  # pixels
    height: int = 480  # pixels
    fovy_deg: float = 45.0  # vertical field of view, degrees
    near: float = 0.05  # near clipping plane, m
    far: float = 4.0  # far clipping plane, m

    def K(self) -> np.ndarray:
        """Intrinsic matrix (3, 3), OpenCV pixel-centre convention."""
        return intrinsics_from_fov(self.width, self.height, self.fovy_deg)


WORKSTATION_CAMERA_EYE = (0.50, 1.02, 0.59)
"""Position of the fixed workstation camera (m): on the left of the station."""
WORKSTATION_CAMERA_TARGET = (0.50, 0.0, TABLE_TOP_Z)
"""Point the workstation camera looks at (m): atan(0.59 / 1.02) = 30 deg down."""


WRIST_CAMERA = CameraModel(640, 480, 70.0, 0.05, 2.0)
"""The depth camera on the hand: a wide field of view for looks from 30-40 cm above the table."""
WRIST_CAMERA_OFFSET = (0.06, 0.0, -0.10)
"""Where the wrist camera sits in the TCP frame (m): beside the fingers, 10 cm up the hand; it looks along
the TCP's z axis with its x and y along the TCP's (OpenCV frame)."""


def tcp_from_wrist_camera() -> np.ndarray:
    """T_tcp_camera (4, 4) of the wrist camera (:data:`WRIST_CAMERA_OFFSET`, no rotation)."""
    T = np.eye(4)
    T[:3, 3] = WRIST_CAMERA_OFFSET
    return T


def workstation_camera_pose() -> np.ndarray:
    """T_world_camera (4, 4) of the fixed workstation camera, OpenCV camera frame."""
    return look_at(WORKSTATION_CAMERA_EYE, WORKSTATION_CAMERA_TARGET)


def hole_positions() -> np.ndarray:
    """Centres of all rail holes at the rail top surface, shape (n, 3), world frame, m."""
    ys = np.arange(RAIL_Y[0] + HOLE_PITCH / 2, RAIL_Y[1] - HOLE_PITCH / 2 + 1e-9, HOLE_PITCH)
    pts = [(x + dx, y, TABLE_TOP_Z + RAIL_HEIGHT) for x in RAIL_X for dx in HOLE_ROW_OFFSETS for y in ys]
    return np.asarray(pts, dtype=np.float64)
