"""The episode's records: plain data for report.json, the printed table and the bench."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from pose.records import ObjectPose


@dataclass
class Attempt:
    """One pick-and-place attempt, as the report shows it."""

    target: str  # the true clamp nearest the estimate ("none" for a false detection)
    category: str  # detected class
    score: float
    position_error_mm: float  # estimate vs the nearest true clamp
    yaw_error_deg: float  # modulo the hand's half turn
    outcome: str  # one of demo.accounting.OUTCOMES
    plan: str  # which planner or repair moved the arm ("" when nothing was executable)
    detail: str  # why a plan failed, or which retry this was
    disturbed: list[str] = field(default_factory=list)
    fit: dict[str, float] = field(default_factory=dict)  # residual (m), points, fit score of the estimate
    seconds: float = 0.0  # simulated time of the attempt
    wall_seconds: float = 0.0


@dataclass
class ClampRecord:
    """One clamp of the episode (ground truth, for the report only)."""

    name: str
    category: str
    distance: float  # from the robot base axis at the start, m
    reachable: bool  # some grasp of it has an IK solution (decided on its true starting pose)
    visible: float = 1.0  # visible fraction in the workstation camera at the start (occluded: < 1)
    placed: bool = False  # in the bin at the end
    left: str = ""  # why it is still on the table at the end: not_detected | refused | given_up | timeout


@dataclass
class Report:
    """The results of one episode."""

    seed: int
    scene: str
    bin_side: str
    planner: str
    clamps: int
    reachable: int = 0
    placed: int = 0  # clamps in the bin at the end
    placed_reachable: int = 0  # ... of those that were reachable
    attempts: list[Attempt] = field(default_factory=list)
    clamp_records: list[ClampRecord] = field(default_factory=list)
    looks: list[dict[str, Any]] = field(default_factory=list)  # per look: estimates against the truth
    calibration: dict[str, float] = field(default_factory=dict)
    skill_files: dict[str, str] = field(default_factory=dict)  # skills read from files (--skill), not taught
    wall_seconds: float = 0.0
    calibration_seconds: float = 0.0  # of the wall time: the camera's calibration (0 when one was reused)
    sim_seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class LookFrame:
    """One look of the cleanup loop, as the picture and the recording show it.

    What the robot saw and made of it (the capture through the calibrated camera, the estimates it
    kept and refused, the motion it planned), beside the ground truth for the recording only.
    """

    rgb: np.ndarray  # (H, W, 3) uint8, the workstation camera's image
    depth: np.ndarray  # (H, W) float32, m along the camera's z, with sensor noise; 0 = no reading
    K: np.ndarray  # (3, 3) px, the calibrated intrinsics (refined with the hand-eye chain)
    T_base_camera: np.ndarray  # (4, 4) m, the calibrated camera pose: camera (OpenCV) -> base
    poses: list[ObjectPose]  # the clamp estimates the look kept (base frame)
    refused: list[ObjectPose]  # ... and those it refused (their depth points do not fit a clamp)
    truth: dict[str, np.ndarray]  # true T_base_object (4, 4) of each clamp still on the table, m
    plans: dict[str, np.ndarray] = field(default_factory=dict)  # "pick", "place": planned TCP path (n, 3), base, m

    @property
    def estimated(self) -> list[np.ndarray]:
        """T_base_object (4, 4) of each kept estimate, m."""
        return [p.T_base_object for p in self.poses]
