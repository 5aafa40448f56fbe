"""Render scene descriptions with SAPIEN 3 (Vulkan; lavapipe on CPU-only machines).

One :class:`SapienRenderer` per process: it owns one SAPIEN scene holding the
robot, the lights and one camera, and swaps the scene's objects for every new
:class:`~sim.records.SceneSpec`, so the 3-9 s shader compilation of the
first frame is paid once per process.

SAPIEN conventions handled here and nowhere else:

- the camera entity frame is x forward, y left, z up, so
  ``T_world_entity = T_world_camera @ T_CAMERA_ENTITY`` with the OpenCV camera;
- ``set_perspective_parameters`` takes the principal point in pixel-edge
  coordinates, ``cx_sapien = cx_opencv + 0.5`` (checked by
  tests/sim/test_render_sapien.py);
- ``Position`` holds OpenGL camera coordinates, metric depth is ``-z``;
- ``Segmentation`` channel 1 is the entity's ``per_scene_id`` (0 = background).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geometry.camera import intrinsics_edge_from_centre
from sim import assets, robot
from sim.records import Lighting, ObjectSpec, SceneSpec, View
from sim.vulkan import configure_vulkan
from sim.workcell import CameraModel

T_CAMERA_ENTITY = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
"""Maps SAPIEN camera-entity coordinates (x forward, y left, z up) into OpenCV camera coordinates."""


@dataclass
class Frame:
    """One rendered view."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metric depth along the optical axis, m; 0 = nothing
    object_index: np.ndarray  # (H, W) int32, index into SceneSpec.objects; -1 = robot or background


def set_camera_view(camera: Any, K: np.ndarray, T_world_camera: np.ndarray, near: float, far: float) -> None:
    """Give a SAPIEN camera OpenCV intrinsics ``K`` (3, 3) and pose ``T_world_camera`` (4, 4)."""
    import sapien

    Ke = intrinsics_edge_from_centre(K)
    camera.set_perspective_parameters(
        near, far, float(Ke[0, 0]), float(Ke[1, 1]), float(Ke[0, 2]), float(Ke[1, 2]), float(Ke[0, 1])
    )
    camera.set_entity_pose(sapien.Pose(np.asarray(T_world_camera, np.float64) @ T_CAMERA_ENTITY))


def add_camera(scene: Any, name: str, model: CameraModel, T_world_camera: np.ndarray) -> Any:
    """Add a camera with the model's intrinsics at ``T_world_camera`` (OpenCV frame) and return it."""
    cam = scene.add_camera(name, model.width, model.height, np.radians(model.fovy_deg), model.near, model.far)
    set_camera_view(cam, model.K(), T_world_camera, model.near, model.far)
    return cam


def read_rgb(camera: Any) -> np.ndarray:
    """The last picture's colour as uint8 (H, W, 3) RGB."""
    color = camera.get_picture("Color")
    return (np.clip(color[..., :3], 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def read_depth(camera: Any) -> np.ndarray:
    """The last picture's metric depth (H, W) float32 in metres, 0 where nothing was hit."""
    pos = camera.get_picture("Position")
    depth = -pos[..., 2]
    depth[pos[..., 3] >= 1.0] = 0.0  # w = 1: far plane / background
    return depth.astype(np.float32)


def read_entity_ids(camera: Any) -> np.ndarray:
    """The last picture's per-pixel entity ids (H, W) int64, 0 = background."""
    return camera.get_picture("Segmentation")[..., 1].astype(np.int64)


class MaterialCache:
    """SAPIEN render materials and textures, built once per process."""

    def __init__(self) -> None:
        self._textures: dict[str, Any] = {}

    def material(self, spec: Any) -> Any:
        import sapien

        mat = sapien.render.RenderMaterial(
            base_color=list(spec.rgba), roughness=spec.roughness, metallic=spec.metallic, specular=0.5
        )
        if spec.texture:
            if spec.texture not in self._textures:
                self._textures[spec.texture] = sapien.render.RenderTexture2D(
                    str(assets.texture_path(spec.texture)), mipmap_levels=4, srgb=True
                )
            mat.set_base_color_texture(self._textures[spec.texture])
        return mat


def render_body(obj: ObjectSpec, materials: MaterialCache) -> Any:
    """The object's textured mesh as a SAPIEN render component (no pose, no physics)."""
    import sapien

    v, f, n, uv = assets.render_arrays(obj.shape, obj.size, obj.material.uv_scale)
    body = sapien.render.RenderBodyComponent()
    body.attach(sapien.render.RenderShapeTriangleMesh(v, f, n, uv, materials.material(obj.material)))
    return body


def add_object(scene: Any, obj: ObjectSpec, materials: MaterialCache) -> Any:
    """Add an object as a kinematic render-only entity and return the entity."""
    import sapien

    entity = sapien.Entity()
    entity.set_name(obj.name)
    entity.add_component(render_body(obj, materials))
    entity.set_pose(sapien.Pose(np.asarray(obj.T_world_object, np.float64)))
    scene.add_entity(entity)
    return entity


def add_lighting(scene: Any, lighting: Lighting, shadows: bool) -> list[Any]:
    """Set the ambient light and add the sun and lamps; returns the light entities."""
    scene.set_ambient_light(list(lighting.ambient))
    lights = [scene.add_directional_light(list(lighting.sun_direction), list(lighting.sun_color), shadow=shadows)]
    for pos, color in lighting.points:
        lights.append(scene.add_point_light(list(pos), list(color), shadow=False))
    return lights


class SapienRenderer:
    """Renders :class:`SceneSpec` views into :class:`Frame` objects, reusing one SAPIEN scene."""

    def __init__(self, camera: CameraModel, shadows: bool = True) -> None:
        configure_vulkan()
        import sapien

        self.model = camera
        self.shadows = shadows
        self.scene = sapien.Scene()
        self.robot = robot.load_panda(self.scene)
        self.camera = self.scene.add_camera(
            "view", camera.width, camera.height, np.radians(camera.fovy_deg), camera.near, camera.far
        )
        self.materials = MaterialCache()
        self._entities: list[Any] = []
        self._lights: list[Any] = []

    def _load(self, spec: SceneSpec) -> dict[int, int]:
        for e in self._entities:
            self.scene.remove_entity(e)
        for light in self._lights:  # add_*_light returns the light component
            self.scene.remove_entity(light.entity)
        self._entities = [add_object(self.scene, obj, self.materials) for obj in spec.objects]
        self._lights = add_lighting(self.scene, spec.lighting, self.shadows)
        self.robot.set_qpos(np.asarray(spec.robot_qpos, np.float32))
        return {e.per_scene_id: i for i, e in enumerate(self._entities)}

    def render(self, spec: SceneSpec) -> list[Frame]:
        """Render every view of ``spec``; all views must match the renderer's image size."""
        index_of = self._load(spec)
        lut_ids = np.array(list(index_of.keys()), dtype=np.int64)
        lut_idx = np.array(list(index_of.values()), dtype=np.int32)
        frames = []
        for view in spec.views:
            frames.append(self.render_view(view, lut_ids, lut_idx))
        return frames

    def render_view(self, view: View, lut_ids: np.ndarray, lut_idx: np.ndarray) -> Frame:
        if (view.width, view.height) != (self.model.width, self.model.height):
            raise ValueError(
                f"view size {view.width}x{view.height} differs from the renderer's "
                f"{self.model.width}x{self.model.height}"
            )
        set_camera_view(self.camera, view.K, view.T_world_camera, self.model.near, self.model.far)
        self.scene.update_render()
        self.camera.take_picture()
        ids = read_entity_ids(self.camera)
        index = np.full(ids.shape, -1, np.int32)
        if len(lut_ids):
            order = np.argsort(lut_ids)
            pos = np.searchsorted(lut_ids[order], ids)
            pos = np.clip(pos, 0, len(lut_ids) - 1)
            hit = lut_ids[order][pos] == ids
            index[hit] = lut_idx[order][pos][hit]
        return Frame(read_rgb(self.camera), read_depth(self.camera), index)
