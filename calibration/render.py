"""The SAPIEN scene of a simulated calibration capture.

The workcell (table, rails, light) comes from ``sim``'s scene records
and renderer helpers, the Panda from ``sim.robot``, the fixed
workstation camera from ``sim.workcell``.  Added here: the chessboard
plate, built from boxes (a white plate, black squares whose faces lie exactly
in the board plane, a stem for the fingers), a kinematic body that rides on
the TCP link.

Anti-aliasing: SAPIEN's rasteriser on lavapipe has no MSAA, and aliased
square edges move detected corners by a few tenths of a pixel.  The camera
therefore renders at ``supersample`` times the image size and the picture is
area-averaged down.  A supersampled camera with ``CameraModel(s w, s h, fovy)``
has ``fx_s = s fx`` and ``cx_s = s cx + (s - 1) / 2`` (the mean of the s
sub-pixel centres), exactly the downsampled image's K.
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
from sim import robot as rb
from sim.vulkan import configure_vulkan
from sim.workcell import CameraModel, workstation_camera_pose

PLATE_WHITE = (0.92, 0.92, 0.92, 1.0)
"""Linear RGBA of the plate and the white squares."""
PLATE_BLACK = (0.015, 0.015, 0.015, 1.0)
"""Linear RGBA of the black squares."""
SQUARE_DEPTH = 1e-4
"""The white plate face lies this far behind the black squares' faces (board plane), m."""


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
        s = int(config.supersample)
        hi = CameraModel(camera.width * s, camera.height * s, camera.fovy_deg, camera.near, camera.far)
        self.camera = add_camera(self.scene, "workstation", hi, self.T_world_camera)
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

    def render(self) -> tuple[NDArray[np.uint8], NDArray[np.int64]]:
        """RGB image (H, W, 3) uint8 at the output size and entity ids (sH, sW) at the rendered size."""
        from sim.render_sapien import read_entity_ids, read_rgb

        self.scene.update_render()
        self.camera.take_picture()
        rgb_hi = read_rgb(self.camera).astype(np.float32)
        ids = read_entity_ids(self.camera)
        rgb = cv2.resize(rgb_hi, (self.model.width, self.model.height), interpolation=cv2.INTER_AREA)
        return np.clip(np.rint(rgb), 0, 255).astype(np.uint8), ids

    def board_unoccluded(self, ids: NDArray[np.int64], T_world_board: FloatArray) -> bool:
        """True when every inner corner's rendered pixel (and its 8 neighbours) shows the plate."""
        from geometry.camera import project, rescale_pixels
        from geometry.transforms import invert_transform, transform_points

        s = int(self.config.supersample)
        uv = project(
            transform_points(invert_transform(self.T_world_camera) @ T_world_board, self.board.object_points()), self.K
        )
        hi = np.rint(rescale_pixels(uv, s)).astype(int)
        h, w = ids.shape
        for du in (-s, 0, s):
            for dv in (-s, 0, s):
                u = np.clip(hi[:, 0] + du, 0, w - 1)
                v = np.clip(hi[:, 1] + dv, 0, h - 1)
                if np.any(ids[v, u] != self.plate_id):
                    return False
        return True
