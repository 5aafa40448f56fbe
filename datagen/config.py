"""Configuration of the generator: one small frozen dataclass per component."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sim.sampling import SceneConfig, ViewConfig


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
