"""Calibration files: reading with validation, writing atomically.

Files (all JSON, matrices as nested row-major lists, metres, pixels)
--------------------------------------------------------------------
camera.json (``intrinsics``)
    ``K`` (3x3), ``dist`` (OpenCV order k1 k2 p1 p2 [k3 ...]), ``image_size``
    [w, h], ``rms``, ``per_view_rms`` {file: px}, ``used``, ``rejected``.
robot_poses.json (``capture-sim``, or written by the user)
    ``{"poses": [{"image": "000.png", "T_base_gripper": 4x4}, ...]}`` or a
    plain list of 4x4 matrices in the sorted order of the images.
samples.json (``handeye --samples``)
    A list of ``{"T_base_gripper": 4x4, "T_camera_board": 4x4}``; the
    MoveIt Calibration layout, a list of ``[T_base_gripper, T_camera_board]``
    pairs (``[eef_wrt_world, obj_wrt_sensor]``), is accepted too.
handeye.json (``handeye``)
    ``T_base_camera``, ``T_gripper_board``, the chosen method, per-method
    results, residuals, pairs used, warnings; read by :func:`load_handeye`.

Every writer refuses to replace an existing file unless asked to, and writes
to a temporary file in the same directory that is renamed into place, so a
crash never leaves a half-written output.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from calibration.errors import CalibrationError
from common.files import write_json_atomic
from common.types import FloatArray
from geometry.camera import check_intrinsics
from geometry.transforms import check_transform, orthonormalize

RIGID_TOLERANCE = 1e-3
"""Largest accepted ``|R^T R - I|`` entry and ``|det R - 1|`` for matrices read from files (6-digit exports pass)."""


# ------------------------------------------------------------------ writing
def to_jsonable(obj: Any) -> Any:
    """numpy arrays and scalars -> lists and Python numbers, recursively."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: str | os.PathLike[str], data: Any, overwrite: bool = False) -> Path:
    """Write ``data`` (numpy arrays and scalars allowed) as indented JSON, atomically; refuse an existing file."""
    return write_json_atomic(path, to_jsonable(data), indent=2, overwrite=overwrite)


# ------------------------------------------------------------------ reading
def read_json(path: str | os.PathLike[str], what: str) -> Any:
    """Parsed JSON of ``path``; CalibrationError naming ``what`` when missing or malformed."""
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"{what}: file {p} does not exist")
    try:
        return json.loads(p.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{what}: cannot read {p}: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{what}: {p} is not valid JSON ({exc.msg} at line {exc.lineno})") from exc


def as_transform(value: Any, name: str) -> FloatArray:
    """A rigid 4x4 transform from a nested list; CalibrationError if not rigid and orthonormal."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{name}: expected a 4x4 matrix of numbers ({exc})") from exc
    try:
        T = check_transform(arr, name, tol=RIGID_TOLERANCE)
    except ValueError as exc:
        raise CalibrationError(str(exc)) from exc
    # re-orthonormalise the 6-digit exports so downstream maths sees a proper rotation
    T = T.copy()
    T[:3, :3] = orthonormalize(T[:3, :3])
    return T


def load_camera(path: str | os.PathLike[str]) -> dict[str, Any]:
    """``K`` (3, 3), ``dist`` (n,), ``image_size`` (w, h) from a camera.json written by ``intrinsics``."""
    data = read_json(path, "--camera")
    if not isinstance(data, dict) or "K" not in data or "dist" not in data:
        raise CalibrationError(f"--camera: {path} must be a JSON object with 'K' and 'dist' (from `intrinsics`)")
    try:
        K = check_intrinsics(np.asarray(data["K"], dtype=np.float64), "camera.json K")
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"--camera: {path}: {exc}") from exc
    dist = np.asarray(data["dist"], dtype=np.float64).ravel()
    if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
        raise CalibrationError(
            f"--camera: {path}: 'dist' must hold 4, 5, 8, 12 or 14 finite OpenCV coefficients, got {dist.size}"
        )
    size = data.get("image_size")
    if size is not None and (len(size) != 2 or min(size) <= 0):
        raise CalibrationError(f"--camera: {path}: 'image_size' must be [width, height], got {size}")
    return {"K": K, "dist": dist, "image_size": None if size is None else (int(size[0]), int(size[1]))}


def load_robot_poses(path: str | os.PathLike[str]) -> tuple[list[str] | None, FloatArray]:
    """Image names (or None when the file lists bare matrices) and T_base_gripper, shape (n, 4, 4)."""
    data = read_json(path, "--robot-poses")
    entries = data.get("poses") if isinstance(data, dict) else data
    if not isinstance(entries, list) or not entries:
        raise CalibrationError(
            f"--robot-poses: {path} must hold a non-empty list of poses "
            "({'poses': [{'image': ..., 'T_base_gripper': 4x4}]} or [4x4, ...])"
        )
    names: list[str] | None = []
    mats = []
    for i, e in enumerate(entries):
        if isinstance(e, dict):
            if "T_base_gripper" not in e:
                raise CalibrationError(f"--robot-poses: entry {i} of {path} has no 'T_base_gripper'")
            mats.append(as_transform(e["T_base_gripper"], f"robot pose {i} (T_base_gripper) in {path}"))
            if names is not None and "image" in e:
                names.append(Path(str(e["image"])).name)
            else:
                names = None
        else:
            mats.append(as_transform(e, f"robot pose {i} (T_base_gripper) in {path}"))
            names = None
    if names is not None and len(set(names)) != len(names):
        raise CalibrationError(f"--robot-poses: {path} names the same image twice")
    return names, np.stack(mats)


def load_samples(path: str | os.PathLike[str]) -> tuple[FloatArray, FloatArray]:
    """T_base_gripper and T_camera_board, each shape (n, 4, 4), from a samples.json."""
    data = read_json(path, "--samples")
    if not isinstance(data, list) or not data:
        raise CalibrationError(
            f"--samples: {path} must be a non-empty list of {{'T_base_gripper': 4x4, 'T_camera_board': 4x4}}"
        )
    g, c = [], []
    for i, e in enumerate(data):
        if isinstance(e, dict):
            if "T_base_gripper" not in e or "T_camera_board" not in e:
                raise CalibrationError(f"--samples: item {i} of {path} needs 'T_base_gripper' and 'T_camera_board'")
            a, b = e["T_base_gripper"], e["T_camera_board"]
        elif isinstance(e, list) and len(e) == 2:
            a, b = e
        else:
            raise CalibrationError(
                f"--samples: item {i} of {path} is neither a dict nor a [T_base_gripper, T_camera_board] pair"
            )
        g.append(as_transform(a, f"sample {i} T_base_gripper in {path}"))
        c.append(as_transform(b, f"sample {i} T_camera_board in {path}"))
    return np.stack(g), np.stack(c)


def load_handeye(path: str | os.PathLike[str]) -> FloatArray:
    """T_base_camera (4, 4) from a handeye.json written by ``python -m calibration handeye``.

    The camera's pose in the robot base frame: ``p_base = T_base_camera @ p_camera``
    with the OpenCV camera frame.  Raises CalibrationError (a ValueError) when
    the file is missing, malformed or the matrix is not rigid.
    """
    data = read_json(path, "handeye file")
    if not isinstance(data, dict) or "T_base_camera" not in data:
        raise CalibrationError(
            f"handeye file {path} has no 'T_base_camera' (write it with `python -m calibration handeye`)"
        )
    return as_transform(data["T_base_camera"], f"T_base_camera in {path}")
