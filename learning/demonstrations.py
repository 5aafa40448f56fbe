"""Demonstrations: time series of TCP poses, their validation and their files.

A demonstration is ``n`` samples ``(t_i, p_i, q_i)``: time in seconds, TCP position
in metres and TCP orientation as a unit quaternion ``(w, x, y, z)``, both of
``T_base_tcp`` (the TCP frame expressed in the robot base frame), plus the poses
``T_base_<name>`` of the named object frames seen during the recording.

File format (version 1): one demonstration is two files with the same stem,
readable with numpy or pandas alone.

``<stem>.csv``
    A header line ``t,x,y,z,qw,qx,qy,qz`` and one comma-separated row per sample:
    ``t`` in s, ``x, y, z`` in m and ``qw, qx, qy, qz`` (scalar first) of
    ``T_base_tcp``.  Timestamps must not decrease; repeated timestamps (real
    recorders write them) are repaired on reading by keeping the first sample
    of each run.  ``numpy.loadtxt(path, delimiter=",", skiprows=1)`` reads it.
``<stem>.json``
    ``{"format": "tidybot-demonstration", "version": 1, "base_frame": "base",
    "tcp_frame": "tcp", "rate_hz": 500.0, "frames": {"object": {"position":
    [x, y, z], "quaternion": [w, x, y, z]}, ...}}``: each entry of ``frames`` is
    ``T_base_<name>`` (m, scalar-first quaternion) for that demonstration;
    ``rate_hz`` is the nominal recording rate or ``null``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from common.files import atomic_write, check_writable
from common.types import FloatArray
from geometry.quaternions import check_quaternions
from geometry.transforms import check_transform, pose_from_transform, transform_from_pose
from learning.errors import LearningError

DEMO_FORMAT = "tidybot-demonstration"
DEMO_FORMAT_VERSION = 1
CSV_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
CSV_HEADER = ",".join(CSV_COLUMNS)


def check_samples(
    t: ArrayLike, positions: ArrayLike, quaternions: ArrayLike, name: str = "demonstration"
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Validate one demonstration's samples.

    Parameters
    ----------
    t : array-like, shape (n,)
        Timestamps in s, strictly increasing.
    positions : array-like, shape (n, 3)
        TCP positions in m.
    quaternions : array-like, shape (n, 4)
        TCP orientations, unit, scalar-first.
    name : str
        Used in error messages.

    Returns
    -------
    t, positions, quaternions : ndarray
        float64 copies; quaternions renormalised.

    Raises
    ------
    ValueError
        On a wrong shape, NaN or inf, a non-unit quaternion, a repeated or
        decreasing timestamp (see :func:`drop_repeated_timestamps`), or fewer
        than 2 samples.
    """
    tt = np.asarray(t, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    if tt.ndim != 1:
        raise ValueError(f"{name}: t must have shape (n,), got {tt.shape}")
    n = len(tt)
    if p.shape != (n, 3):
        raise ValueError(f"{name}: positions must have shape ({n}, 3) to match t, got {p.shape}")
    if np.shape(quaternions) != (n, 4):
        raise ValueError(f"{name}: quaternions must have shape ({n}, 4) to match t, got {np.shape(quaternions)}")
    if n < 2:
        raise ValueError(f"{name}: needs at least 2 samples, got {n}")
    for label, arr in (("t", tt), ("positions", p)):
        bad = ~np.isfinite(arr)
        if np.any(bad):
            row = int(np.argwhere(bad)[0][0])
            raise ValueError(f"{name}: {label} contains NaN or inf (first at sample {row})")
    q = check_quaternions(quaternions, f"{name}: quaternions")
    dt = np.diff(tt)
    if np.any(dt < 0):
        i = int(np.argmax(dt < 0))
        raise ValueError(f"{name}: timestamps decrease at sample {i + 1} ({tt[i]:.6g} s -> {tt[i + 1]:.6g} s)")
    if np.any(dt == 0):
        i = int(np.argmax(dt == 0))
        raise ValueError(
            f"{name}: repeated timestamp {tt[i]:.6g} s at sample {i + 1}; drop repeats with drop_repeated_timestamps"
        )
    return tt.copy(), p.copy(), q


def drop_repeated_timestamps(
    t: ArrayLike, positions: ArrayLike, quaternions: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """Keep the first sample of every run of equal timestamps.

    Real recorders log the same sample twice (the DLR demonstrations repeat up
    to 510 timestamps, with identical poses).  Decreasing timestamps are left in
    place for :func:`check_samples` to reject.

    Parameters
    ----------
    t : array-like, shape (n,)
    positions : array-like, shape (n, 3)
    quaternions : array-like, shape (n, 4)

    Returns
    -------
    t, positions, quaternions : ndarray, shapes (m,), (m, 3), (m, 4)
        The kept samples, ``m <= n``.
    dropped : int
        ``n - m``.
    """
    tt = np.asarray(t, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    q = np.asarray(quaternions, dtype=np.float64)
    if tt.ndim != 1 or len(tt) == 0:
        return tt, p, q, 0
    keep = np.concatenate([[True], np.diff(tt) != 0])
    return tt[keep], p[keep], q[keep], int(len(tt) - np.count_nonzero(keep))


def check_frames(frames: Mapping[str, ArrayLike] | None, name: str = "demonstration") -> dict[str, FloatArray]:
    """Validate a mapping ``frame name -> T_base_<name>`` (4, 4); returns float64 copies."""
    out: dict[str, FloatArray] = {}
    for key, T in (frames or {}).items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"{name}: frame names must be non-empty strings, got {key!r}")
        out[key] = check_transform(T, f"{name}: frame {key!r}").copy()
    return out


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded demonstration (validated on construction).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Timestamps in s, strictly increasing.
    positions : ndarray, shape (n, 3)
        TCP positions in m, in the frame named ``frame``.
    quaternions : ndarray, shape (n, 4)
        TCP orientations, unit, scalar-first, in the frame named ``frame``.
    frames : dict of str to ndarray (4, 4)
        ``T_<frame>_<name>`` of the object frames of this demonstration.
    rate_hz : float or None
        Nominal recording rate.
    name : str
        Label for messages and plots (the file stem when read from disk).
    frame : str
        The frame the samples are expressed in (``"base"`` when recorded).
    """

    t: FloatArray
    positions: FloatArray
    quaternions: FloatArray
    frames: dict[str, FloatArray] = field(default_factory=dict)
    rate_hz: float | None = None
    name: str = ""
    frame: str = "base"

    def __post_init__(self) -> None:
        label = self.name or "demonstration"
        t, p, q = check_samples(self.t, self.positions, self.quaternions, label)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "quaternions", q)
        object.__setattr__(self, "frames", check_frames(self.frames, label))
        if self.rate_hz is not None and not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"{label}: rate_hz must be positive or None, got {self.rate_hz}")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` in s."""
        return float(self.t[-1] - self.t[0])

    def as_array(self) -> FloatArray:
        """Samples as one array (n, 8) with columns ``t, x, y, z, qw, qx, qy, qz``."""
        return np.concatenate([self.t[:, None], self.positions, self.quaternions], axis=1)


def demonstration_from_array(
    samples: ArrayLike,
    frames: Mapping[str, ArrayLike] | None = None,
    rate_hz: float | None = None,
    name: str = "",
    drop_repeated: bool = True,
) -> tuple[Demonstration, int]:
    """Build a :class:`Demonstration` from an (n, 8) array ``t, x, y, z, qw, qx, qy, qz``.

    Returns
    -------
    demo : Demonstration
    dropped : int
        Number of repeated timestamps removed (0 unless ``drop_repeated``).
    """
    arr = np.asarray(samples, dtype=np.float64)
    label = name or "demonstration"
    if arr.ndim != 2 or arr.shape[1] != 8:
        raise ValueError(f"{label}: expected samples of shape (n, 8) = t, x, y, z, qw, qx, qy, qz, got {arr.shape}")
    t, p, q = arr[:, 0], arr[:, 1:4], arr[:, 4:8]
    dropped = 0
    if drop_repeated:
        t, p, q, dropped = drop_repeated_timestamps(t, p, q)
    return Demonstration(t, p, q, check_frames(frames, label), rate_hz, name), dropped


def pose_vector(T: ArrayLike) -> FloatArray:
    """``[x, y, z, qw, qx, qy, qz]`` (7,) of a transform (4, 4); the quaternion has w >= 0."""
    p, q = pose_from_transform(check_transform(T))
    return np.concatenate([p, q])


def transform_from_vector(v: ArrayLike, name: str = "pose") -> FloatArray:
    """Transform (4, 4) from ``[x, y, z, qw, qx, qy, qz]`` (7,) in m; raises ValueError on bad input."""
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape != (7,):
        raise ValueError(f"{name}: expected 7 numbers x y z qw qx qy qz, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return transform_from_pose(arr[:3], check_quaternions(arr[3:], f"{name}: quaternion"))


def transform_from_pose_like(pose: ArrayLike, name: str = "pose") -> FloatArray:
    """Accept a transform (4, 4) or a pose vector (7,) ``x y z qw qx qy qz``; return (4, 4)."""
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape == (4, 4):
        return check_transform(arr, name)
    if arr.shape == (7,):
        return transform_from_vector(arr, name)
    raise ValueError(f"{name}: expected a 4x4 transform or 7 numbers x y z qw qx qy qz, got shape {arr.shape}")


def metadata_of(demo: Demonstration) -> dict[str, Any]:
    """The JSON sidecar content of a demonstration (see the module docstring)."""
    frames = {}
    for key, T in demo.frames.items():
        v = pose_vector(T)
        frames[key] = {"position": v[:3].tolist(), "quaternion": v[3:].tolist()}
    return {
        "format": DEMO_FORMAT,
        "version": DEMO_FORMAT_VERSION,
        "base_frame": demo.frame,
        "tcp_frame": "tcp",
        "rate_hz": demo.rate_hz,
        "frames": frames,
    }


def sidecar_path(csv_path: str | os.PathLike[str]) -> Path:
    """The JSON metadata file beside a demonstration CSV: same stem, ``.json``."""
    return Path(csv_path).with_suffix(".json")


def write_demonstration(path: str | os.PathLike[str], demo: Demonstration, overwrite: bool = False) -> Path:
    """Write ``<stem>.csv`` and ``<stem>.json`` atomically (see the module docstring).

    Values are written with 17 significant digits, so reading back is exact.
    Refuses to replace existing files unless ``overwrite``.  Returns the CSV path.
    """
    csv_path = Path(path).with_suffix(".csv")
    json_path = sidecar_path(csv_path)
    check_writable(csv_path, overwrite)
    check_writable(json_path, overwrite)
    with atomic_write(csv_path, overwrite, "w") as f:
        np.savetxt(f, demo.as_array(), delimiter=",", fmt="%.17g", header=CSV_HEADER, comments="")
    with atomic_write(json_path, overwrite, "w") as f:
        json.dump(metadata_of(demo), f, indent=2)
        f.write("\n")
    return csv_path


def _read_metadata(json_path: Path) -> dict[str, Any]:
    if not json_path.is_file():
        raise LearningError(f"{json_path}: metadata file missing (every <stem>.csv needs a <stem>.json beside it)")
    try:
        meta = json.loads(json_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise LearningError(f"{json_path}: not valid JSON ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != DEMO_FORMAT:
        raise LearningError(f"{json_path}: expected a JSON object with format {DEMO_FORMAT!r}")
    if meta.get("version") != DEMO_FORMAT_VERSION:
        raise LearningError(
            f"{json_path}: demonstration format version {meta.get('version')!r}, "
            f"this toolkit reads version {DEMO_FORMAT_VERSION}"
        )
    return meta


def read_demonstration(path: str | os.PathLike[str], drop_repeated: bool = True) -> tuple[Demonstration, int]:
    """Read one demonstration (CSV plus JSON sidecar).

    Parameters
    ----------
    path : path-like
        The ``.csv`` file.
    drop_repeated : bool
        Repair repeated timestamps by keeping the first sample of each run.

    Returns
    -------
    demo : Demonstration
        Samples in the base frame; ``frames`` from the sidecar.
    dropped : int
        Number of repeated timestamps removed.

    Raises
    ------
    LearningError
        (a ValueError) Naming the file and what is wrong with it.
    """
    csv_path = Path(path)
    if not csv_path.is_file():
        raise LearningError(f"{csv_path}: no such demonstration file")
    meta = _read_metadata(sidecar_path(csv_path))
    with open(csv_path, encoding="utf-8") as f:
        header = f.readline().strip().replace(" ", "")
    if header != CSV_HEADER:
        raise LearningError(f"{csv_path}: header must be {CSV_HEADER!r}, got {header[:80]!r}")
    try:
        arr = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2, dtype=np.float64)
    except ValueError as err:
        raise LearningError(f"{csv_path}: not a numeric CSV with 8 columns ({err})") from None
    if arr.size == 0:
        arr = arr.reshape(0, 8)
    frames: dict[str, FloatArray] = {}
    raw_frames = meta.get("frames", {})
    if not isinstance(raw_frames, dict):
        raise LearningError(f"{sidecar_path(csv_path)}: 'frames' must be an object of name -> pose")
    for key, pose in raw_frames.items():
        try:
            frames[key] = transform_from_vector(
                [*pose["position"], *pose["quaternion"]], f"{sidecar_path(csv_path)}: frame {key!r}"
            )
        except (KeyError, TypeError):
            raise LearningError(
                f"{sidecar_path(csv_path)}: frame {key!r} needs 'position' [x, y, z] and 'quaternion' [w, x, y, z]"
            ) from None
        except ValueError as err:  # the pose's checks: NaN, not a unit quaternion
            raise LearningError(str(err)) from None
    rate = meta.get("rate_hz")
    try:
        rate_hz = None if rate is None else float(rate)
    except (TypeError, ValueError):
        raise LearningError(f"{sidecar_path(csv_path)}: rate_hz must be a number or null, got {rate!r}") from None
    try:
        demo, dropped = demonstration_from_array(arr, frames, rate_hz, csv_path.stem, drop_repeated)
    except ValueError as err:  # the file's samples fail the Demonstration's checks (clock, NaN, quaternions)
        raise LearningError(str(err)) from None
    if meta.get("base_frame", "base") != "base":
        demo = Demonstration(
            demo.t, demo.positions, demo.quaternions, demo.frames, demo.rate_hz, demo.name, str(meta["base_frame"])
        )
    return demo, dropped


def read_demonstrations(
    directory: str | os.PathLike[str], drop_repeated: bool = True
) -> tuple[list[Demonstration], list[int]]:
    """Read every ``*.csv`` demonstration of a folder, in name order.

    Returns the demonstrations and, per demonstration, the number of repeated
    timestamps dropped.  Raises LearningError (a ValueError) if the folder has none.
    """
    d = Path(directory)
    if not d.is_dir():
        raise LearningError(f"{d}: not a folder of demonstrations")
    files = sorted(d.glob("*.csv"))
    if not files:
        raise LearningError(f"{d}: no demonstration files (*.csv with a .json beside each)")
    demos, dropped = [], []
    for f in files:
        demo, n = read_demonstration(f, drop_repeated)
        demos.append(demo)
        dropped.append(n)
    return demos, dropped


def write_demonstrations(
    directory: str | os.PathLike[str], demos: Sequence[Demonstration], overwrite: bool = False
) -> list[Path]:
    """Write demonstrations as ``demo_000.csv/.json``, ... into an existing folder."""
    d = Path(directory)
    return [write_demonstration(d / f"demo_{i:03d}.csv", demo, overwrite) for i, demo in enumerate(demos)]
