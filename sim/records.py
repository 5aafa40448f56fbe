"""Scene records: plain data that say everything a renderer or a simulator needs, and nothing about how.

A :class:`SceneSpec` holds object shapes and sizes (rebuilt by
:func:`sim.assets.mesh_for`), their world poses ``T_world_object`` (4, 4, m),
materials, lights, camera views (OpenCV intrinsics and ``T_world_camera``) and
the robot's joint positions.  :func:`sim.sampling.sample_scene` produces them;
the renderers (:mod:`sim.render_sapien`, :mod:`sim.render_pyrender`), the live
world (:mod:`sim.world`), the dataset writer and the demo consume them.

The labelled categories are :class:`Category`; their ids are part of the
dataset's output contract (COCO ``category_id``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np


class Category(IntEnum):
    """The labelled object categories; the value is the COCO ``category_id``."""

    CLAMP_ON_RAIL = 1  # a clamp with its peg in a rail hole
    CLAMP_OFF_RAIL = 2  # a clamp lying anywhere else

    @property
    def label(self) -> str:
        """The name in the dataset and in ``ObjectSpec.category``: ``clamp_on_rail`` or ``clamp_off_rail``."""
        return self.name.lower()


CATEGORIES: tuple[dict[str, Any], ...] = tuple({"id": int(c), "name": c.label} for c in Category)
"""COCO ``categories[]`` of the dataset (ids are part of the output contract)."""


@dataclass(frozen=True)
class Material:
    """Surface appearance: base colour (linear RGBA), roughness, metallic, optional texture."""

    rgba: tuple[float, float, float, float]
    roughness: float = 0.6
    metallic: float = 0.0
    texture: str | None = None  # name for sim.assets.texture_path
    uv_scale: float = 0.0  # metres per texture repeat (planar xy projection)


@dataclass(frozen=True)
class ObjectSpec:
    """One rigid object of a scene."""

    name: str  # unique within the scene
    shape: str  # see sim.assets.mesh_for
    size: tuple[float, ...]
    T_world_object: np.ndarray  # (4, 4)
    material: Material
    category: str | None = None  # clamp_on_rail | clamp_off_rail | None (not labelled)
    static: bool = True  # part of the fixed workcell (not moved by physics)


@dataclass(frozen=True)
class Lighting:
    """Ambient plus one directional light and optional point lights (linear RGB intensities)."""

    ambient: tuple[float, float, float]
    sun_direction: tuple[float, float, float]  # direction the light travels, world frame
    sun_color: tuple[float, float, float]
    points: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = ()  # (position, colour)


@dataclass(frozen=True)
class View:
    """One camera view: OpenCV intrinsics and pose."""

    K: np.ndarray  # (3, 3)
    T_world_camera: np.ndarray  # (4, 4), OpenCV camera frame
    width: int
    height: int
    name: str = "sampled"  # sampled | workstation


@dataclass(frozen=True)
class SceneSpec:
    """A whole scene: objects, lights, views, robot configuration."""

    scene_id: int
    objects: tuple[ObjectSpec, ...]
    lighting: Lighting
    views: tuple[View, ...]
    robot_qpos: np.ndarray  # (9,)
    dropped: dict[str, int] = field(default_factory=dict)  # objects removed while sampling, by reason
