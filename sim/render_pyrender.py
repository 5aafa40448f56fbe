"""Render scene descriptions with pyrender (OpenGL through EGL): a second, independent renderer.

It draws exactly the same :class:`~sim.records.SceneSpec` as
:mod:`sim.render_sapien` and returns the same :class:`Frame`, so it serves
both as the fallback where no Vulkan device exists and as a check of the
camera conventions (tests/sim/test_render_pyrender.py requires the two
renderers' masks and depths to agree).

pyrender conventions handled here and nowhere else:

- its cameras follow OpenGL (x right, y up, z backward): the node pose is
  ``T_world_camera @ T_OPENCV_OPENGL``;
- ``IntrinsicsCamera`` takes the principal point in pixel-edge coordinates,
  ``cx_pyrender = cx_opencv + 0.5`` (like SAPIEN);
- the returned depth is metric z along the optical axis, 0 where nothing was hit,
  but pyrender reads it from sample 0 of its 4x multisampled framebuffer,
  which sits off the pixel centre; a separate depth pass with the principal
  point moved by :data:`DEPTH_SAMPLE_OFFSET` puts that sample on the centre
  (exact to 1e-6 m on a plane, checked by the tests);
- segmentation is a flat-colour pass: object ``i`` is drawn with colour
  ``i + 1`` in 24 bits, the robot with a reserved colour.

Headless rendering needs ``PYOPENGL_PLATFORM=egl`` before OpenGL is imported;
:func:`configure_egl` sets it (pyrender's OSMesa path fails with the PyOpenGL
3.1.0 it pins).
"""

from __future__ import annotations

import functools
import os
from typing import Any

import numpy as np

from common.errors import SetupError
from geometry.camera import T_OPENCV_OPENGL, intrinsics_edge_from_centre
from geometry.transforms import frame_from_axes, transform_from
from sim import assets, robot
from sim.records import Lighting, Material, SceneSpec, View
from sim.render_sapien import Frame
from sim.workcell import CameraModel

DEPTH_SAMPLE_OFFSET = (-0.125, 0.375)
"""Principal-point shift (px) of the depth pass: minus the offset of sample 0 of the standard 4x MSAA
pattern from the pixel centre, in pyrender's bottom-up window coordinates."""
ROBOT_SEG = 0xFFFFFE
"""Segmentation colour of the robot (24-bit); objects use ``index + 1``."""


class PyrenderUnavailable(SetupError):
    """pyrender could not create an OpenGL context (a CLI reports it in one line, exit status 2)."""


def configure_egl() -> None:
    """Select EGL for headless OpenGL unless the user chose a platform."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def _material(spec: Material) -> Any:
    import pyrender

    tex = None
    if spec.texture:
        tex = pyrender.Texture(source=assets.load_texture(spec.texture), source_channels="RGB")
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=list(spec.rgba),
        metallicFactor=spec.metallic,
        roughnessFactor=spec.roughness,
        baseColorTexture=tex,
    )


def object_mesh(shape: str, size: tuple[float, ...], material: Material) -> Any:
    """A pyrender mesh of an asset shape, from the same arrays SAPIEN draws."""
    import pyrender

    v, f, n, uv = assets.render_arrays(shape, size, material.uv_scale)
    prim = pyrender.Primitive(positions=v, normals=n, texcoord_0=uv, indices=f, material=_material(material))
    return pyrender.Mesh([prim])


@functools.lru_cache(maxsize=64)
def _robot_link_mesh(mesh_file: str, scale: tuple[float, float, float], rgba: tuple[float, ...]) -> Any:
    import pyrender
    import trimesh

    loaded = trimesh.load(mesh_file, force="mesh", process=False)
    loaded.apply_scale(scale)
    mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=list(rgba), metallicFactor=0.1, roughnessFactor=0.5)
    return pyrender.Mesh.from_trimesh(loaded, material=mat, smooth=True)


def add_lighting(scene: Any, lighting: Lighting) -> None:
    """Sun and lamps of a scene description as pyrender lights (a directional light shines along its -z)."""
    import pyrender

    d = -np.asarray(lighting.sun_direction, dtype=np.float64)
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) / np.linalg.norm(d) < 0.9 else np.array([0.0, 1.0, 0.0])
    pose = transform_from(frame_from_axes(d, helper, "zy"), [0.0, 0.0, 0.0])
    color = np.asarray(lighting.sun_color)
    scene.add(pyrender.DirectionalLight(color=color / max(color.max(), 1e-6), intensity=float(color.max())), pose=pose)
    for pos, col in lighting.points:
        c = np.asarray(col)
        light = pyrender.PointLight(color=c / max(c.max(), 1e-6), intensity=float(c.max()))
        scene.add(light, pose=transform_from(np.eye(3), pos))


class PyrenderRenderer:
    """Renders :class:`SceneSpec` views into :class:`Frame` objects with one offscreen context."""

    def __init__(self, camera: CameraModel) -> None:
        configure_egl()
        try:
            import pyrender

            self._renderer = pyrender.OffscreenRenderer(camera.width, camera.height)
        except Exception as exc:  # OpenGL raises many unrelated types for 'no context'
            raise PyrenderUnavailable(
                f"pyrender cannot create an OpenGL context ({type(exc).__name__}: {exc}); "
                "it needs EGL (libegl1, Mesa) and PYOPENGL_PLATFORM=egl"
            ) from exc
        self.model = camera

    def build(self, spec: SceneSpec) -> tuple[Any, dict[Any, np.ndarray]]:
        """The pyrender scene of ``spec`` and its segmentation colour map."""
        import pyrender

        scene = pyrender.Scene(ambient_light=np.asarray(spec.lighting.ambient), bg_color=[0.5, 0.5, 0.5, 1.0])
        seg: dict[Any, np.ndarray] = {}
        for i, obj in enumerate(spec.objects):
            node = scene.add(object_mesh(obj.shape, obj.size, obj.material), pose=np.asarray(obj.T_world_object))
            seg[node] = _seg_color(i + 1)
        poses = robot.link_poses(spec.robot_qpos)
        _, visuals = robot.parse_urdf()
        for vis in visuals:
            mesh = _robot_link_mesh(vis.mesh_file, vis.scale, vis.rgba)
            node = scene.add(mesh, pose=poses[vis.link] @ vis.T_link_visual)
            seg[node] = _seg_color(ROBOT_SEG)
        add_lighting(scene, spec.lighting)
        return scene, seg

    def render(self, spec: SceneSpec) -> list[Frame]:
        """Render every view of ``spec``."""
        scene, seg = self.build(spec)
        return [self.render_view(scene, seg, view) for view in spec.views]

    def render_view(self, scene: Any, seg: dict[Any, np.ndarray], view: View) -> Frame:
        import pyrender

        if (view.width, view.height) != (self.model.width, self.model.height):
            raise ValueError(
                f"view size {view.width}x{view.height} differs from the renderer's "
                f"{self.model.width}x{self.model.height}"
            )
        Ke = intrinsics_edge_from_centre(view.K)  # pyrender's principal point is in pixel-edge coordinates
        pose = np.asarray(view.T_world_camera) @ T_OPENCV_OPENGL
        near, far = self.model.near, self.model.far
        dx, dy = DEPTH_SAMPLE_OFFSET
        cam = pyrender.IntrinsicsCamera(Ke[0, 0], Ke[1, 1], Ke[0, 2], Ke[1, 2], znear=near, zfar=far)
        depth_cam = pyrender.IntrinsicsCamera(Ke[0, 0], Ke[1, 1], Ke[0, 2] + dx, Ke[1, 2] + dy, znear=near, zfar=far)
        node = scene.add(cam, pose=pose)
        try:
            color, _ = self._renderer.render(scene)
            seg_rgb, _ = self._renderer.render(scene, flags=pyrender.RenderFlags.SEG, seg_node_map=seg)
        finally:
            scene.remove_node(node)
        node = scene.add(depth_cam, pose=pose)
        try:
            depth = self._renderer.render(scene, flags=pyrender.RenderFlags.DEPTH_ONLY)
        finally:
            scene.remove_node(node)
        code = (seg_rgb[..., 0].astype(np.int64) << 16) | (seg_rgb[..., 1].astype(np.int64) << 8) | seg_rgb[..., 2]
        index = np.where((code > 0) & (code != ROBOT_SEG), code - 1, -1).astype(np.int32)
        return Frame(np.ascontiguousarray(color[..., :3]), depth.astype(np.float32), index)


def _seg_color(value: int) -> np.ndarray:
    return np.array([(value >> 16) & 255, (value >> 8) & 255, value & 255], dtype=np.uint8)
