"""Configuration of the recorder: one small frozen dataclass per component, with commented defaults."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import InputError
from common.files import read_json_input
from sim import robot

HAND_AXES = ("fx", "fy", "fz", "tx", "ty", "tz")
"""Components of a hand wrench, base frame: force (N) along x, y, z, torque (N m) about x, y, z."""


@dataclass(frozen=True)
class TeachConfig:
    """The teach-mode admittance law ``v = F / d`` (first order) and its limits."""

    control_hz: float = 60.0  # joint targets are updated at this rate (simulated time)
    linear_damping: float = 100.0  # N s/m: 10 N of hand force moves the TCP at 0.1 m/s
    angular_damping: float = 5.0  # N m s/rad: 1 N m turns the hand at 0.2 rad/s
    max_speed: float = 0.25  # m/s, TCP speed limit
    max_turn: float = 1.0  # rad/s, TCP turn-rate limit
    ik_damping: float = 1e-3  # damped least squares: dq = J^T (J J^T + l^2 I)^-1 dx


@dataclass(frozen=True)
class MotionConfig:
    """Prepare / reset motions: minimum-jerk joint paths tracked by the drives."""

    start_qpos: tuple[float, ...] = tuple(float(v) for v in robot.HOME_QPOS[: robot.ARM_JOINTS])  # rad
    home_qpos: tuple[float, ...] = tuple(float(v) for v in robot.HOME_QPOS[: robot.ARM_JOINTS])  # rad
    joint_speed: float = 0.8  # rad/s, peak-ish joint speed of the slowest-finishing joint
    min_duration: float = 0.5  # s
    settle: float = 0.3  # s of holding after a motion before it counts as arrived


@dataclass(frozen=True)
class LoggerConfig:
    """The Data Logger."""

    rate_hz: float = 60.0  # recording rate in simulated time; must divide the 240 Hz physics rate
    skill: str = "pick"  # file stem prefix: <skill>_<NNN>.csv


@dataclass(frozen=True)
class InputMapping:
    """Which key (web GUI keyboard) or SpaceMouse button does what; shown by the GUI.

    ``keys_hand``: key -> (axis, sign), axis one of :data:`HAND_AXES`; ``keys_event``: key -> event name.
    Keys are JavaScript ``KeyboardEvent.key`` values in lower case.
    """

    keys_hand: dict[str, tuple[str, float]] = field(
        default_factory=lambda: {
            "w": ("fx", 1.0),
            "s": ("fx", -1.0),
            "a": ("fy", 1.0),
            "d": ("fy", -1.0),
            "r": ("fz", 1.0),
            "f": ("fz", -1.0),
            "q": ("tz", 1.0),
            "e": ("tz", -1.0),
        }  # fmt: skip
    )
    keys_event: dict[str, str] = field(
        default_factory=lambda: {
            "p": "prepare",
            "t": "teach",
            "h": "hold",
            "enter": "start",
            " ": "stop",
            "c": "close",
            "o": "open",
            "v": "save",
            "x": "discard",
            "z": "reset",
        }  # fmt: skip
    )
    key_force: float = 10.0  # N of hand force while a force key is held
    key_torque: float = 0.5  # N m of hand torque while a torque key is held
    spacemouse_force: float = 15.0  # N at full SpaceMouse deflection (axes x, y, z)
    spacemouse_torque: float = 0.8  # N m at full deflection (roll, pitch, yaw)
    spacemouse_buttons: tuple[str, ...] = ("close", "open")  # event of button 0, 1, ...
    hand_timeout: float = 1.0  # s (wall): a GUI hand wrench not refreshed for this long drops to zero

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (the GUI's table)."""
        d = asdict(self)
        d["keys_hand"] = {k: [a, s] for k, (a, s) in self.keys_hand.items()}
        return d


def check_mapping(m: InputMapping, events: tuple[str, ...]) -> InputMapping:
    """Refuse a mapping with unknown axes or events (InputError naming the entry)."""
    for key, (axis, _) in m.keys_hand.items():
        if axis not in HAND_AXES:
            raise InputError(f"input mapping: key {key!r} drives axis {axis!r}; expected one of {', '.join(HAND_AXES)}")
    for key, ev in [*m.keys_event.items(), *((f"button {i}", e) for i, e in enumerate(m.spacemouse_buttons))]:
        if ev not in events:
            raise InputError(f"input mapping: {key!r} sends unknown event {ev!r}; expected one of {', '.join(events)}")
    return m


def load_mapping(path: Path, events: tuple[str, ...]) -> InputMapping:
    """An :class:`InputMapping` from a JSON file of its fields (missing fields keep their defaults)."""
    raw = read_json_input(path, "input mapping")
    known = set(InputMapping.__dataclass_fields__)
    if not isinstance(raw, dict) or set(raw) - known:
        raise InputError(f"input mapping {path}: expected an object with fields among {', '.join(sorted(known))}")
    if "keys_hand" in raw:
        raw["keys_hand"] = {k: (str(v[0]), float(v[1])) for k, v in raw["keys_hand"].items()}
    if "spacemouse_buttons" in raw:
        raw["spacemouse_buttons"] = tuple(raw["spacemouse_buttons"])
    return check_mapping(InputMapping(**raw), events)


@dataclass(frozen=True)
class RecorderConfig:
    """One recording session."""

    seed: int = 3  # the demo's scene of this seed (demo.pipeline.DemoConfig)
    calibration_poses: int = 12  # chessboard poses of the camera calibration done before the session
    calibration_seed: int = 0  # its chessboard poses' seed: the camera is the workcell's, whatever the scene
    depth_noise: str = "kinect"  # depth-sensor model
    teach: TeachConfig = TeachConfig()
    motion: MotionConfig = MotionConfig()
    logger: LoggerConfig = LoggerConfig()
    mapping: InputMapping = InputMapping()
    view_size: tuple[int, int] = (320, 240)  # live camera view (width, height) px for the GUI
    view_hz: float = 10.0  # live camera frames per second of wall time at most
    rerun_image_hz: float = 1.0  # camera frames per simulated second in the session's rerun recording


def zero_wrench() -> np.ndarray:
    """A hand wrench (6,) of zeros."""
    return np.zeros(6)
