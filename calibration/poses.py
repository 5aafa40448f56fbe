"""Board poses for simulated capture: visible, reachable, collision-free and rotationally diverse.

The chessboard plate is rigidly fixed to the robot's hand: its printed face is
perpendicular to the TCP z axis, ``standoff`` beyond the TCP, held by a stem
that the closed fingers clamp.  A candidate pose is drawn in the camera's
view (a pixel and a depth for the board centre), turned to face the camera
and then tilted about an in-plane axis and rolled about the board normal, so
that the rotations between poses spread over several axes.  It is kept when

1. every inner corner projects inside the image with a margin and the board
   faces the camera within ``max_view_angle_deg``;
2. the robot reaches it (IK converges inside the joint limits and forward
   kinematics reproduces the target within 1 mm);
3. no link comes near the table (vertices of the URDF collision meshes), the
   plate stays above the table, and no arm link comes near the plate;
4. it differs by at least ``min_separation_deg`` of rotation from every pose
   already kept.

Occlusion of the board by the arm is checked after rendering
(:mod:`calibration.capture`), from the segmentation image.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from calibration.board import Chessboard
from common.types import FloatArray
from geometry.camera import backproject, project
from geometry.transforms import (
    frame_from_axes,
    invert_transform,
    rotation_about_axis,
    rotation_error_deg,
    transform_from,
    transform_points,
)
from sim import robot as rb
from sim import workcell as wc

IkSolver = Callable[[FloatArray, FloatArray], tuple[FloatArray, bool]]
"""``(T_base_tcp (4, 4), q_init (9,)) -> (qpos (9,), converged)``."""


@dataclass(frozen=True)
class PlateConfig:
    """The chessboard plate and how it is mounted on the hand."""

    margin_squares: float = 1.0  # white border around the outer squares, in squares
    thickness: float = 0.005  # plate thickness behind the printed face, m
    standoff: float = 0.045  # printed face beyond the TCP along the TCP z axis, m
    mount_yaw_deg: float = 10.0  # rotation of the board about the TCP z axis (a generic, non-axis-aligned mount)
    stem_half: tuple[float, float] = (0.012, 0.01)  # stem half-size across (hand x, hand y = finger travel), m
    stem_back: float = 0.03  # how far the stem reaches back behind the TCP, between the fingers, m


@dataclass(frozen=True)
class PoseConfig:
    """Where and how the board may be placed."""

    depth_range: tuple[float, float] = (0.6, 1.0)  # board-centre distance along the optical axis, m
    centre_fraction: float = 0.8  # board centre drawn in this central fraction of the image
    image_margin_px: float = 20.0  # every inner corner this far inside the image
    max_view_angle_deg: float = 55.0  # angle between the board normal and the line of sight
    tilt_range_deg: tuple[float, float] = (15.0, 50.0)  # tilt away from facing the camera
    roll_range_deg: float = 70.0  # roll about the board normal, +-
    min_separation_deg: float = 12.0  # rotation between any two kept poses
    table_clearance: float = 0.03  # links (but the base) and the plate stay this far above the table, m
    plate_clearance: float = 0.015  # arm links stay this far from the plate, m
    reach: float = 0.8  # TCP within this distance of the shoulder (panda_link1 origin), m
    max_candidates: int = 5000  # candidates drawn before giving up


def finger_qpos(plate: PlateConfig) -> float:
    """Finger joint position (m per finger) that closes the fingers on the stem."""
    return float(plate.stem_half[1])


def T_gripper_board(board: Chessboard, plate: PlateConfig) -> FloatArray:
    """Board pose on the gripper (TCP) frame, (4, 4).

    Board z = -TCP z (the printed face looks away from the hand), turned by
    ``mount_yaw_deg`` about the TCP z axis; the grid centre lies on the TCP
    axis, ``standoff`` beyond the TCP.
    """
    R = rotation_about_axis([0.0, 0.0, 1.0], np.radians(plate.mount_yaw_deg)) @ np.diag([1.0, -1.0, -1.0])
    centre = np.array([0.0, 0.0, plate.standoff])
    return transform_from(R, centre - R @ board.centre())


def plate_extent(board: Chessboard, plate: PlateConfig) -> tuple[FloatArray, FloatArray]:
    """Lower and upper corners (3,) of the plate box in the board frame, m (z from the face into the plate)."""
    s = board.square
    m = plate.margin_squares * s
    lo = np.array([-s - m, -s - m, 0.0])
    hi = np.array([board.cols * s + m, board.rows * s + m, plate.thickness])
    return lo, hi


def box_corners(lo: FloatArray, hi: FloatArray) -> FloatArray:
    """The 8 corners of an axis-aligned box, shape (8, 3)."""
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def distance_to_box(points: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """Euclidean distance (n,) of points (n, 3) to an axis-aligned box (0 inside)."""
    d = np.maximum(np.maximum(lo - points, points - hi), 0.0)
    return np.linalg.norm(d, axis=1)


def facing_rotation(centre_world: FloatArray, T_world_camera: FloatArray) -> FloatArray:
    """R_world_board (3, 3) of a board at ``centre_world`` facing the camera squarely.

    Board z points from the camera to the board; board x is the camera's x
    axis made perpendicular to it, so the board looks upright in the image.
    """
    return frame_from_axes(centre_world - T_world_camera[:3, 3], T_world_camera[:3, 0], "zx")


def visible(
    T_camera_board: FloatArray, board: Chessboard, K: FloatArray, size: tuple[int, int], config: PoseConfig
) -> bool:
    """All inner corners inside the image with a margin, and the printed face towards the camera."""
    pts = transform_points(T_camera_board, board.object_points())
    if np.any(pts[:, 2] <= 0.05):
        return False
    uv = project(pts, K)
    m = config.image_margin_px
    if np.any(uv < m) or np.any(uv[:, 0] > size[0] - 1 - m) or np.any(uv[:, 1] > size[1] - 1 - m):
        return False
    # the face normal (-z_board) must point back at the camera
    centre = transform_points(T_camera_board, board.centre())
    normal = -T_camera_board[:3, 2]
    cos_view = float(normal @ (-centre) / np.linalg.norm(centre))
    return cos_view >= np.cos(np.radians(config.max_view_angle_deg))


def collision_free(
    qpos: FloatArray, T_world_board: FloatArray, board: Chessboard, plate: PlateConfig, config: PoseConfig
) -> bool:
    """No link near the table, the plate above the table, no arm link near the plate."""
    points = rb.collision_points(qpos)
    table = wc.TABLE_TOP_Z + config.table_clearance
    for name, p in points.items():
        if name in ("panda_link0", "panda_link1"):
            continue  # the base stands on the table
        if p[:, 2].min() < table:
            return False
    lo, hi = plate_extent(board, plate)
    if transform_points(T_world_board, box_corners(lo, hi))[:, 2].min() < table:
        return False
    T_board_world = invert_transform(T_world_board)
    for name, p in points.items():
        if name in (rb.HAND_LINK, *rb.FINGER_LINKS):
            continue  # the hand holds the plate's stem
        if distance_to_box(transform_points(T_board_world, p), lo, hi).min() < config.plate_clearance:
            return False
    return True


def candidate_board_poses(
    rng: np.random.Generator,
    board: Chessboard,
    K: FloatArray,
    size: tuple[int, int],
    T_world_camera: FloatArray,
    config: PoseConfig,
) -> Iterator[FloatArray]:
    """Endless stream of visible board poses T_world_board (4, 4) in the camera's view."""
    w, h = size
    f = config.centre_fraction
    while True:
        uv = np.array([rng.uniform((1 - f) / 2 * w, (1 + f) / 2 * w), rng.uniform((1 - f) / 2 * h, (1 + f) / 2 * h)])
        depth = rng.uniform(*config.depth_range)
        centre = transform_points(T_world_camera, backproject(uv, depth, K))
        R = facing_rotation(centre, T_world_camera)
        phi = rng.uniform(0.0, 2.0 * np.pi)
        tilt = np.radians(rng.uniform(*config.tilt_range_deg))
        roll = np.radians(rng.uniform(-config.roll_range_deg, config.roll_range_deg))
        R = R @ rotation_about_axis([np.cos(phi), np.sin(phi), 0.0], tilt) @ rotation_about_axis([0, 0, 1], roll)
        T = transform_from(R, centre - R @ board.centre())
        if visible(invert_transform(T_world_camera) @ T, board, K, size, config):
            yield T


@dataclass
class PoseSampler:
    """Draws board poses one at a time; see the module docstring for the acceptance tests."""

    rng: np.random.Generator
    board: Chessboard
    K: FloatArray  # (3, 3) of the final images
    size: tuple[int, int]  # (width, height) px
    T_world_camera: FloatArray  # (4, 4)
    ik: IkSolver
    plate: PlateConfig = PlateConfig()
    config: PoseConfig = PoseConfig()

    def __post_init__(self) -> None:
        self.kept: list[FloatArray] = []  # T_world_board of poses kept so far
        self.rejections: dict[str, int] = {"unreachable": 0, "collision": 0, "too similar": 0}
        self._candidates = candidate_board_poses(
            self.rng, self.board, self.K, self.size, self.T_world_camera, self.config
        )
        self._T_tcp_board = T_gripper_board(self.board, self.plate)
        self._seeds = [rb.HOME_QPOS.copy()]
        self._seeds[0][rb.ARM_JOINTS :] = finger_qpos(self.plate)

    def _distinct(self, T: FloatArray) -> bool:
        return all(rotation_error_deg(T[:3, :3], k[:3, :3]) >= self.config.min_separation_deg for k in self.kept)

    def _reach(self, T_base_tcp: FloatArray) -> FloatArray | None:
        shoulder = np.array([0.0, 0.0, 0.333])
        if np.linalg.norm(T_base_tcp[:3, 3] - shoulder) > self.config.reach:
            return None
        for seed in (self._seeds[0], self._seeds[-1]):
            q, ok = self.ik(T_base_tcp, seed)
            q = np.asarray(q, dtype=np.float64)
            q[rb.ARM_JOINTS :] = finger_qpos(self.plate)
            if ok and np.max(np.abs(rb.tcp_pose(q)[:3, 3] - T_base_tcp[:3, 3])) < 1e-3:
                return q
        return None

    def next(self) -> tuple[FloatArray, FloatArray]:
        """The next accepted pose: (T_world_board (4, 4), qpos (9,)); RuntimeError when the budget runs out."""
        for _ in range(self.config.max_candidates):
            T_wb = next(self._candidates)
            if not self._distinct(T_wb):
                self.rejections["too similar"] += 1
                continue
            q = self._reach(T_wb @ invert_transform(self._T_tcp_board))
            if q is None:
                self.rejections["unreachable"] += 1
                continue
            T_wb = rb.tcp_pose(q) @ self._T_tcp_board  # the pose the robot really reaches
            if not collision_free(q, T_wb, self.board, self.plate, self.config):
                self.rejections["collision"] += 1
                continue
            self.kept.append(T_wb)
            self._seeds.append(q)
            return T_wb, q
        raise RuntimeError(
            f"no acceptable board pose in {self.config.max_candidates} candidates after {len(self.kept)} kept "
            f"(rejections: {self.rejections}); ask for fewer poses or relax PoseConfig"
        )
