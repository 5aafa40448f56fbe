"""The SAPIEN scene of a simulated calibration capture.

The workcell (table, rails, light) comes from ``sim``'s scene records
and renderer helpers, the Panda from ``sim.robot``, the fixed
workstation camera from ``sim.workcell``.  Added here: the chessboard
plate, built from boxes (a white plate, black squares whose faces lie exactly
in the board plane, a stem for the fingers), a kinematic body that rides on
the TCP link.

Anti-aliasing: SAPIEN's rasteriser on lavapipe has no MSAA, and aliased
square edges move detected corners by a few tenths of a pixel.  The window of
the image around the board's inner corners is therefore rendered at
``supersample`` times the resolution and area-averaged down into the picture,
whose rest is rendered at the image size: the corners are located as in a
wholly supersampled picture, at about half its cost (a picture's cost grows
with its pixels).  The window camera has ``fx_s = s fx`` and
``cx_s = s (cx - u0 + 1/2) - 1/2`` (:func:`geometry.camera.intrinsics_of_window`):
the mean of its s sub-pixel centres is the image's pixel centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from calibration.board import Chessboard
from calibration.poses import PlateConfig, T_gripper_board, finger_qpos, plate_extent
from common.types import FloatArray
from geometry.camera import PIXEL_EDGE_OFFSET, intrinsics_of_window, project, rescale_pixels
from sim import robot as rb
from sim.vulkan import configure_vulkan
from sim.workcell import CameraModel, workstation_camera_pose

PLATE_WHITE = (0.92, 0.92, 0.92, 1.0)
"""Linear RGBA of the plate and the white squares."""
PLATE_BLACK = (0.015, 0.015, 0.015, 1.0)
"""Linear RGBA of the black squares."""
SQUARE_DEPTH = 1e-4
"""The white plate face lies this far behind the black squares' faces (board plane), m."""
WINDOW_MARGIN_PX = 8
"""The supersampled window reaches this far beyond the outermost inner corners (output pixels): cornerSubPix
searches 5 pixels around a corner at 640x480 (``calibration.corners``), and its gradients one pixel further."""
WINDOW_STEP_PX = 32
"""Window sides are multiples of this (output pixels): a camera per window size, so a process uses a few."""


@dataclass
class BoardPicture:
    """One rendered view of the board."""

    rgb: NDArray[np.uint8]  # (H, W, 3) at the output size
    ids: NDArray[np.int64]  # (s h, s w) entity ids of the supersampled window
    window: tuple[int, int, int, int]  # (u0, v0, w, h): the window, output pixels from the top-left pixel edge


@dataclass(frozen=True)
class RenderConfig:
    """Image formation of the simulated capture."""

    supersample: int = 3  # render at this multiple of the image size, then area-average
    shadows: bool = True  # the sun casts shadows (the arm may shade the board)
    ambient: float = 0.35  # ambient light level
    sun: float = 2.2  # sun intensity


def build_plate(scene: Any, board: Chessboard, plate: PlateConfig) -> Any:
    """A kinematic actor whose frame is the board frame: plate, squares and stem."""
    import sapien

    white = sapien.render.RenderMaterial(base_color=list(PLATE_WHITE), roughness=0.9, specular=0.0)
    black = sapien.render.RenderMaterial(base_color=list(PLATE_BLACK), roughness=0.9, specular=0.0)
    grey = sapien.render.RenderMaterial(base_color=[0.3, 0.3, 0.32, 1.0], roughness=0.5, metallic=0.5)
    b = scene.create_actor_builder()
    lo, hi = plate_extent(board, plate)
    lo = lo + [0.0, 0.0, SQUARE_DEPTH]
    b.add_box_visual(sapien.Pose((lo + hi) / 2.0), half_size=((hi - lo) / 2.0).tolist(), material=white)
    s = board.square
    for a, c in board.black_squares():
        centre = [(a + 0.5) * s, (c + 0.5) * s, SQUARE_DEPTH / 2.0]
        b.add_box_visual(sapien.Pose(centre), half_size=[s / 2.0, s / 2.0, SQUARE_DEPTH / 2.0], material=black)
    # the stem runs from the plate's back to behind the TCP, between the fingers (gripper frame -> board frame)
    T_bg = np.linalg.inv(T_gripper_board(board, plate))
    z0, z1 = -plate.stem_back, plate.standoff - plate.thickness
    T_stem = T_bg.copy()
    T_stem[:3, 3] = T_bg[:3, :3] @ [0.0, 0.0, (z0 + z1) / 2.0] + T_bg[:3, 3]
    b.add_box_visual(sapien.Pose(T_stem), half_size=[*plate.stem_half, (z1 - z0) / 2.0], material=grey)
    return b.build_kinematic(name="calibration_plate")


class CaptureScene:
    """Workcell, robot with the plate on its hand, and the workstation camera, in one SAPIEN scene.

    Parameters
    ----------
    board, plate : the chessboard and its mounting.
    camera : the workstation camera model; images come out at its size.
    T_world_camera : (4, 4) camera pose, OpenCV frame; the workstation camera by default.
    config : RenderConfig.
    seed : seeds the workcell's material jitter.
    """

    def __init__(
        self,
        board: Chessboard,
        plate: PlateConfig | None = None,
        camera: CameraModel | None = None,
        T_world_camera: FloatArray | None = None,
        config: RenderConfig | None = None,
        seed: int = 0,
    ) -> None:
        plate, camera, config = plate or PlateConfig(), camera or CameraModel(), config or RenderConfig()
        configure_vulkan()
        import sapien

        from sim.records import Lighting
        from sim.render_sapien import MaterialCache, add_camera, add_lighting, add_object
        from sim.sampling import workcell_objects

        self.board, self.plate, self.model, self.config = board, plate, camera, config
        self.T_world_camera = workstation_camera_pose() if T_world_camera is None else np.asarray(T_world_camera)
        self.scene = sapien.Scene()
        materials = MaterialCache()
        self._workcell = [add_object(self.scene, o, materials) for o in workcell_objects(np.random.default_rng(seed))]
        a, sun = config.ambient, config.sun
        add_lighting(self.scene, Lighting((a, a, a), (0.25, -0.35, -1.0), (sun, sun, sun)), config.shadows)
        q0 = rb.HOME_QPOS.copy()
        q0[rb.ARM_JOINTS :] = finger_qpos(plate)
        self.robot = rb.load_panda(self.scene, q0)
        self.ik_model = self.robot.create_pinocchio_model()
        self.plate_actor = build_plate(self.scene, board, plate)
        self.T_tcp_board = T_gripper_board(board, plate)
        self.camera = add_camera(self.scene, "workstation", camera, self.T_world_camera)
        self._windows: dict[tuple[int, int], Any] = {}  # (w, h) output pixels -> supersampled camera
        self.set_qpos(q0)

    @property
    def K(self) -> FloatArray:
        """Intrinsics (3, 3) of the output images."""
        return self.model.K()

    @property
    def plate_id(self) -> int:
        """Entity id of the plate in the segmentation picture."""
        return int(self.plate_actor.per_scene_id)

    def ik(self, T_base_tcp: FloatArray, q_init: FloatArray) -> tuple[FloatArray, bool]:
        """Inverse kinematics of the TCP (see ``sim.robot.solve_ik``)."""
        return rb.solve_ik(self.robot, T_base_tcp, q_init, model=self.ik_model)

    def set_qpos(self, qpos: FloatArray) -> FloatArray:
        """Pose the robot (and the plate on its hand); returns T_world_board (4, 4)."""
        self.robot.set_qpos(np.asarray(qpos, dtype=np.float32))
        return rb.place_on_link(self.plate_actor, self.robot, rb.TCP_LINK, self.T_tcp_board)

    def window(self, T_world_board: FloatArray) -> tuple[int, int, int, int]:
        """The window (u0, v0, w, h) to supersample, output pixels: the inner corners with
        :data:`WINDOW_MARGIN_PX`, its sides rounded up to :data:`WINDOW_STEP_PX` and kept in the image."""
        W, H = self.model.width, self.model.height
        if int(self.config.supersample) == 1:
            return 0, 0, W, H
        uv = self.corner_pixels(T_world_board)
        lo = np.floor(uv.min(axis=0) + PIXEL_EDGE_OFFSET - WINDOW_MARGIN_PX)
        hi = np.ceil(uv.max(axis=0) + PIXEL_EDGE_OFFSET + WINDOW_MARGIN_PX)
        out = []
        for a, b, n in ((lo[0], hi[0], W), (lo[1], hi[1], H)):
            size = min(n, int(np.ceil((b - a) / WINDOW_STEP_PX)) * WINDOW_STEP_PX)
            start = int(np.clip(np.floor((a + b - size) / 2.0), 0, n - size))
            out.append((start, size))
        (u0, w), (v0, h) = out
        return u0, v0, w, h

    def _window_camera(self, w: int, h: int) -> Any:
        from sim.render_sapien import add_camera

        if (w, h) not in self._windows:
            s, m = int(self.config.supersample), self.model
            model = CameraModel(w * s, h * s, m.fovy_deg, m.near, m.far)
            self._windows[w, h] = add_camera(self.scene, f"window_{w}x{h}", model, self.T_world_camera)
        return self._windows[w, h]

    def render(self, T_world_board: FloatArray, window: tuple[int, int, int, int] | None = None) -> BoardPicture:
        """The picture of the robot's current pose, the board at ``T_world_board`` (4, 4), supersampled in
        ``window`` (u0, v0, w, h), output pixels; by default the board's :meth:`window`."""
        from sim.render_sapien import read_entity_ids, read_rgb, set_camera_view

        s, m = int(self.config.supersample), self.model
        u0, v0, w, h = self.window(T_world_board) if window is None else window
        camera = self._window_camera(w, h)
        set_camera_view(camera, intrinsics_of_window(self.K, (u0, v0), s), self.T_world_camera, m.near, m.far)
        self.scene.update_render()
        camera.take_picture()
        ids = read_entity_ids(camera)
        area = cv2.resize(read_rgb(camera).astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
        window_rgb = np.clip(np.rint(area), 0, 255).astype(np.uint8)
        if (w, h) == (m.width, m.height):
            return BoardPicture(window_rgb, ids, (u0, v0, w, h))
        self.camera.take_picture()
        rgb = read_rgb(self.camera)
        rgb[v0 : v0 + h, u0 : u0 + w] = window_rgb
        return BoardPicture(rgb, ids, (u0, v0, w, h))

    def corner_pixels(self, T_world_board: FloatArray) -> FloatArray:
        """Pixel-centre coordinates (n, 2) of the inner corners in the output image."""
        from geometry.transforms import invert_transform, transform_points

        T_camera_board = invert_transform(self.T_world_camera) @ T_world_board
        return project(transform_points(T_camera_board, self.board.object_points()), self.K)

    def board_unoccluded(self, picture: BoardPicture, T_world_board: FloatArray) -> bool:
        """True when every inner corner's rendered pixel (and its 8 neighbours) shows the plate."""
        s = int(self.config.supersample)
        u0, v0 = picture.window[:2]
        hi = np.rint(rescale_pixels(self.corner_pixels(T_world_board) - [u0, v0], s)).astype(int)
        h, w = picture.ids.shape
        for du in (-s, 0, s):
            for dv in (-s, 0, s):
                u = np.clip(hi[:, 0] + du, 0, w - 1)
                v = np.clip(hi[:, 1] + dv, 0, h - 1)
                if np.any(picture.ids[v, u] != self.plate_id):
                    return False
        return True
