"""Configuration of the generator: one small frozen dataclass per component."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from datagen.workcell import CameraModel


@dataclass(frozen=True)
class SceneConfig:
    """What a sampled scene contains."""

    min_clamps: int = 1  # clamps per scene, at least
    max_clamps: int = 8  # clamps per scene, at most
    p_on_rail: float = 0.5  # probability that a clamp sits in a rail hole
    min_distractors: int = 1  # unlabelled distractor objects per scene, at least
    max_distractors: int = 6  # ... at most
    p_bin: float = 0.9  # probability that the bin is on the table
    robot_jitter: float = 0.25  # std of the robot's joint offsets from home, rad
    settle_time: float = 1.5  # longest simulated settling time for loose objects, s


@dataclass(frozen=True)
class ViewConfig:
    """How camera views are sampled around the point of interest (mean clamp position)."""

    camera: CameraModel = field(default_factory=CameraModel)
    include_workstation: bool = True  # view 0 of every scene is the fixed workstation camera
    elevation_deg: tuple[float, float] = (25.0, 75.0)  # above the table plane
    azimuth_deg: tuple[float, float] = (-150.0, 150.0)  # about world z, 0 = looking from +x back at the robot
    radius: tuple[float, float] = (0.7, 1.4)  # camera distance to the point of interest, m
    target_jitter: float = 0.08  # std of the look-at point around the point of interest, m
    roll_deg: float = 5.0  # std of the camera roll about its optical axis, degrees


@dataclass(frozen=True)
class LabelConfig:
    """Which objects get a label."""

    min_visib_fract: float = 0.15  # visible / unoccluded mask area, below it the clamp is left unlabelled
    min_pixels: int = 16  # visible mask pixels, below it the clamp is left unlabelled


@dataclass(frozen=True)
class GenConfig:
    """One dataset generation run (everything that changes the output)."""

    scenes: int = 120
    views: int = 10
    seed: int = 0
    splits: tuple[float, float, float] = (0.8, 0.1, 0.1)  # train, val, test fractions by scene
    depth_noise: str = "none"  # none | kinect
    renderer: str = "sapien"  # sapien | pyrender
    scene: SceneConfig = field(default_factory=SceneConfig)
    view: ViewConfig = field(default_factory=ViewConfig)
    label: LabelConfig = field(default_factory=LabelConfig)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (tuples become lists)."""
        return asdict(self)


SPLIT_NAMES = ("train", "val", "test")
