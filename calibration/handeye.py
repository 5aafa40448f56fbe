"""Eye-to-hand calibration: every OpenCV solver, the known traps, and a residual to choose between them.

The loop ``T_base_camera @ T_camera_board_i = T_base_gripper_i @ T_gripper_board``
holds for every image i.  Unknowns: X = T_base_camera, Y = T_gripper_board.

OpenCV solvers and how eye-to-hand maps onto them
-------------------------------------------------
``cv2.calibrateHandEye`` solves eye-in-hand ``AX = XB``.  For eye-to-hand it
must be given the robot poses **inverted**, T_gripper_base (passed in its
``R_gripper2base`` slot); its ``cam2gripper`` output is then T_base_camera.
Given T_base_gripper as-is it returns a wrong answer and raises nothing.
Its ``method`` must be passed by keyword: the fifth positional parameter is
the ``R_cam2gripper`` output array, so a positional method is silently
ignored and TSAI runs.

``cv2.calibrateRobotWorldHandEye`` solves ``A_i X = Z B_i`` with A = T_cam_world,
B = T_gripper_base.  Eye-to-hand fits by renaming: "world" = board,
"base" = gripper, "gripper" = base, so it takes T_camera_board and
T_base_gripper as they are and returns ``base2world`` = T_board_gripper and
``gripper2cam`` = T_camera_base.

Traps detected here
-------------------
- Too small rotations: since OpenCV 4.10 TSAI drops every pose pair whose
  relative rotation has ``2 sin(theta / 2)`` outside [0.3, 1.7] (about 17.3
  to 116.4 degrees), and with fewer than two pairs left it logs one line and
  returns the identity.  An identity result is reported as a failure.
- Single-axis motion: rotations between poses all about one axis leave the
  translation along that axis unobservable for every method; detected from
  the spread of the relative rotation axes and raised as an error.
- A camera turned by nearly 180 degrees in the base frame (the workstation
  camera looks back at the robot: exactly 180 degrees): TSAI solves for the
  rotation through ``tan(theta / 2)``, which is singular there, and its answer
  is off by up to 180 degrees even on exact data; reported as a warning (the
  residual-based choice never picks it).
- Inverted robot poses: if the inverses of the given robot poses close the
  loop far better than the poses themselves, the file holds gripper-from-base
  poses; raised as an error.

Consistency residual
--------------------
For a candidate X, Y is the average of ``T_gripper_base_i X T_camera_board_i``;
the residual is the RMS distance (mm) between board points mapped into the
base frame through the camera, ``X T_camera_board_i p``, and through the
robot, ``T_base_gripper_i Y p``.  The method with the lowest residual wins.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from calibration.errors import CalibrationError
from common.types import FloatArray
from geometry.quaternions import log, matrix_from_quaternion, mean, quaternion_from_matrix
from geometry.transforms import invert_transform, rotation_error_deg, transform_errors, transform_from

HAND_EYE_METHODS = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI,
    "PARK": cv2.CALIB_HAND_EYE_PARK,
    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
    "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
"""``cv2.calibrateHandEye`` methods by name."""
ROBOT_WORLD_METHODS = {
    "RWHE_SHAH": cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH,
    "RWHE_LI": cv2.CALIB_ROBOT_WORLD_HAND_EYE_LI,
}
"""``cv2.calibrateRobotWorldHandEye`` methods by name."""
ALL_METHODS = tuple(HAND_EYE_METHODS) + tuple(ROBOT_WORLD_METHODS)

TSAI_MIN_CHORD = 0.3
"""OpenCV >= 4.10 TSAI keeps pose pairs with 2 sin(theta/2) >= this (theta >= ~17.3 deg) ..."""
TSAI_MAX_CHORD = 1.7
"""... and <= this (theta <= ~116.4 deg), and needs at least two such pairs."""
TSAI_SINGULAR_DEG = 170.0
"""Warn about TSAI when the camera's rotation in the base frame exceeds this angle (tan(theta/2) blows up at 180)."""


@dataclass(frozen=True)
class HandEyeConfig:
    """Thresholds of the hand-eye solver and its checks."""

    single_axis_ratio: float = 0.05  # error when the 2nd/1st spread of relative rotation axes is below this
    weak_axis_ratio: float = 0.2  # warning below this
    min_rotation_deg: float = 5.0  # error when no two poses differ by more than this rotation
    inverted_factor: float = 5.0  # inverted poses when their residual is this many times lower ...
    inverted_min_mm: float = 5.0  # ... and the residual as given exceeds this many millimetres
    virtual_board_half: float = 0.1  # half-size (m) of the cube of points used when the board is unknown


@dataclass
class MethodResult:
    """One solver's answer and its consistency with the data."""

    name: str
    ok: bool
    T_base_camera: FloatArray | None = None  # (4, 4)
    T_gripper_board: FloatArray | None = None  # (4, 4)
    residual_mm: float = float("inf")  # RMS board-point disagreement, mm
    rotation_deg: float = float("nan")  # RMS rotation disagreement of the board pose, degrees
    translation_mm: float = float("nan")  # RMS board-origin disagreement, mm
    message: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "ok": self.ok,
            "T_base_camera": None if self.T_base_camera is None else self.T_base_camera.tolist(),
            "T_gripper_board": None if self.T_gripper_board is None else self.T_gripper_board.tolist(),
            "residual_mm": _finite_or_none(self.residual_mm),
            "rotation_deg": _finite_or_none(self.rotation_deg),
            "translation_mm": _finite_or_none(self.translation_mm),
            "message": self.message,
        }


@dataclass
class HandEyeSolution:
    """All methods' answers, the chosen one and the warnings met on the way."""

    methods: dict[str, MethodResult]
    best: str
    warnings: list[str] = field(default_factory=list)
    motion: dict[str, float] = field(default_factory=dict)

    @property
    def T_base_camera(self) -> FloatArray:
        """The chosen method's T_base_camera (4, 4)."""
        T = self.methods[self.best].T_base_camera
        assert T is not None
        return T

    @property
    def T_gripper_board(self) -> FloatArray:
        """The chosen method's T_gripper_board (4, 4)."""
        T = self.methods[self.best].T_gripper_board
        assert T is not None
        return T


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


# ------------------------------------------------------------------ solvers
def solve_opencv(T_base_gripper: FloatArray, T_camera_board: FloatArray, *, method: str) -> FloatArray:
    """T_base_camera (4, 4) from ``cv2.calibrateHandEye`` in the eye-to-hand arrangement.

    Parameters
    ----------
    T_base_gripper : ndarray, shape (n, 4, 4)
        Robot poses as the robot reports them (gripper -> base).  They are
        inverted here, as OpenCV needs for eye-to-hand.
    T_camera_board : ndarray, shape (n, 4, 4)
        Board poses in the camera frame.
    method : str
        A key of :data:`HAND_EYE_METHODS` (keyword-only, like OpenCV's own ``method``).
    """
    if method not in HAND_EYE_METHODS:
        raise CalibrationError(f"unknown hand-eye method {method!r}; expected one of {sorted(HAND_EYE_METHODS)}")
    T_gripper_base = invert_transform(T_base_gripper)
    R, t = cv2.calibrateHandEye(
        R_gripper2base=list(T_gripper_base[:, :3, :3]),
        t_gripper2base=list(T_gripper_base[:, :3, 3:4]),
        R_target2cam=list(T_camera_board[:, :3, :3]),
        t_target2cam=list(T_camera_board[:, :3, 3:4]),
        method=HAND_EYE_METHODS[method],
    )
    return transform_from(np.asarray(R, dtype=np.float64), np.asarray(t, dtype=np.float64).ravel())


def solve_robot_world(
    T_base_gripper: FloatArray, T_camera_board: FloatArray, *, method: str
) -> tuple[FloatArray, FloatArray]:
    """T_base_camera and T_gripper_board (each (4, 4)) from ``cv2.calibrateRobotWorldHandEye``.

    See the module docstring for how eye-to-hand maps onto its ``A X = Z B``.
    """
    if method not in ROBOT_WORLD_METHODS:
        raise CalibrationError(f"unknown robot-world method {method!r}; expected one of {sorted(ROBOT_WORLD_METHODS)}")
    R_bw, t_bw, R_gc, t_gc = cv2.calibrateRobotWorldHandEye(
        R_world2cam=list(T_camera_board[:, :3, :3]),
        t_world2cam=list(T_camera_board[:, :3, 3:4]),
        R_base2gripper=list(T_base_gripper[:, :3, :3]),
        t_base2gripper=list(T_base_gripper[:, :3, 3:4]),
        method=ROBOT_WORLD_METHODS[method],
    )
    T_board_gripper = transform_from(np.asarray(R_bw, dtype=np.float64), np.asarray(t_bw, dtype=np.float64).ravel())
    T_camera_base = transform_from(np.asarray(R_gc, dtype=np.float64), np.asarray(t_gc, dtype=np.float64).ravel())
    return invert_transform(T_camera_base), invert_transform(T_board_gripper)


def is_rotation(R: FloatArray, tol: float = 1e-6) -> bool:
    """True for a finite proper rotation matrix (3, 3)."""
    return bool(
        np.all(np.isfinite(R)) and np.max(np.abs(R.T @ R - np.eye(3))) < tol and abs(np.linalg.det(R) - 1.0) < tol
    )


def is_identity(T: FloatArray, tol: float = 1e-12) -> bool:
    """True when ``T`` is exactly the identity: OpenCV's TSAI failure value."""
    return bool(np.max(np.abs(T - np.eye(4))) < tol)


# ---------------------------------------------------------------- residuals
def virtual_points(half: float) -> FloatArray:
    """Corners of a cube of half-size ``half`` around the board origin, shape (8, 3), board frame."""
    s = np.array([-1.0, 1.0]) * half
    return np.array([[x, y, z] for x in s for y in s for z in s])


def fit_gripper_board(T_base_gripper: FloatArray, T_camera_board: FloatArray, T_base_camera: FloatArray) -> FloatArray:
    """Best T_gripper_board (4, 4) for a given T_base_camera: the mean of ``T_gripper_base_i X T_camera_board_i``."""
    Y = invert_transform(T_base_gripper) @ T_base_camera @ T_camera_board
    q = mean(quaternion_from_matrix(Y[:, :3, :3]))
    return transform_from(matrix_from_quaternion(q), Y[:, :3, 3].mean(axis=0))


def pair_errors(
    T_base_gripper: FloatArray,
    T_camera_board: FloatArray,
    T_base_camera: FloatArray,
    T_gripper_board: FloatArray,
    points: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per-pair disagreement of the two chains base <- board.

    Returns
    -------
    rotation_deg : ndarray, shape (n,)
        Angle between ``X T_camera_board_i`` and ``T_base_gripper_i Y``, degrees.
    translation_mm : ndarray, shape (n,)
        Distance between their origins, mm.
    point_mm : ndarray, shape (n,)
        RMS distance over ``points`` (m, 3) in the board frame, mm.
    """
    via_cam = T_base_camera @ T_camera_board
    via_robot = T_base_gripper @ T_gripper_board
    rot, trans = transform_errors(via_cam, via_robot)
    pa = np.einsum("nij,mj->nmi", via_cam[:, :3, :3], points) + via_cam[:, None, :3, 3]
    pb = np.einsum("nij,mj->nmi", via_robot[:, :3, :3], points) + via_robot[:, None, :3, 3]
    pts = 1000.0 * np.sqrt(np.mean(np.sum((pa - pb) ** 2, axis=-1), axis=1))
    return rot, trans, pts


def consistency(
    T_base_gripper: FloatArray,
    T_camera_board: FloatArray,
    T_base_camera: FloatArray,
    T_gripper_board: FloatArray,
    points: FloatArray,
) -> tuple[float, float, float]:
    """RMS over pairs of :func:`pair_errors`: (point mm, rotation degrees, translation mm)."""
    rot, trans, pts = pair_errors(T_base_gripper, T_camera_board, T_base_camera, T_gripper_board, points)
    rms = lambda a: float(np.sqrt(np.mean(a**2)))  # noqa: E731
    return rms(pts), rms(rot), rms(trans)


# ------------------------------------------------------------ motion checks
def motion_summary(T_base_gripper: FloatArray) -> dict[str, float]:
    """How much and about how many axes the gripper rotates between poses.

    Returns a dict with ``max_rotation_deg`` and ``median_rotation_deg`` over
    all pose pairs, ``tsai_pairs`` (pairs OpenCV >= 4.10 TSAI keeps) and
    ``axis_spread`` = sqrt(lambda2 / lambda1) of the scatter matrix of the
    relative rotation axes weighted by sin(theta/2) (0 = a single axis).
    """
    R = T_base_gripper[:, :3, :3]
    i, j = np.triu_indices(len(R), k=1)
    rel = np.einsum("nji,njk->nik", R[i], R[j])  # R_i^T R_j, in gripper frame i
    u = log(quaternion_from_matrix(rel))
    theta = np.linalg.norm(u, axis=1)
    chord = 2.0 * np.sin(theta / 2.0)
    axes = u / np.maximum(theta, 1e-12)[:, None]
    w = np.sin(theta / 2.0)
    # the axis of a motion is a line: the outer product makes the spread sign-invariant
    scatter = np.einsum("n,ni,nj->ij", w**2, axes, axes)
    lam = np.sort(np.linalg.eigvalsh(scatter))[::-1]
    spread = float(np.sqrt(max(lam[1], 0.0) / lam[0])) if lam[0] > 0 else 0.0
    return {
        "max_rotation_deg": float(np.degrees(theta.max())) if theta.size else 0.0,
        "median_rotation_deg": float(np.degrees(np.median(theta))) if theta.size else 0.0,
        "tsai_pairs": int(np.sum((chord >= TSAI_MIN_CHORD) & (chord <= TSAI_MAX_CHORD))),
        "axis_spread": spread,
    }


def check_inputs(T_base_gripper: FloatArray, T_camera_board: FloatArray) -> None:
    """Shapes and counts: CalibrationError unless both are (n, 4, 4) with the same n >= 3."""
    g, c = np.asarray(T_base_gripper), np.asarray(T_camera_board)
    if g.ndim != 3 or g.shape[1:] != (4, 4) or c.ndim != 3 or c.shape[1:] != (4, 4):
        raise CalibrationError(f"hand-eye: expected (n, 4, 4) pose stacks, got {g.shape} and {c.shape}")
    if len(g) != len(c):
        raise CalibrationError(f"hand-eye: {len(g)} robot poses but {len(c)} board poses; they must pair up")
    if len(g) < 3:
        raise CalibrationError(
            f"hand-eye: {len(g)} usable pose pairs, at least 3 are needed (more than 10 recommended)"
        )


def check_motion(summary: dict[str, float], config: HandEyeConfig) -> list[str]:
    """Raise CalibrationError for degenerate motion; return warnings for weak motion."""
    if summary["max_rotation_deg"] < config.min_rotation_deg:
        raise CalibrationError(
            f"hand-eye: the gripper rotates at most {summary['max_rotation_deg']:.1f} deg between poses; "
            f"at least {config.min_rotation_deg:g} deg (better tens of degrees about several axes) is needed"
        )
    if summary["axis_spread"] < config.single_axis_ratio:
        raise CalibrationError(
            f"hand-eye: all gripper rotations are about a single axis (axis spread {summary['axis_spread']:.3f}); "
            "the calibration is degenerate for every method: add poses rotated about other axes"
        )
    warnings = []
    if summary["axis_spread"] < config.weak_axis_ratio:
        warnings.append(
            f"gripper rotations are nearly about one axis (axis spread {summary['axis_spread']:.3f} < "
            f"{config.weak_axis_ratio:g}): the result is poorly conditioned; add rotations about other axes"
        )
    if summary["tsai_pairs"] < 2:
        warnings.append(
            f"only {summary['tsai_pairs']} pose pairs rotate by 17-116 deg relative to each other: "
            "OpenCV's TSAI cannot use the others and will fail; include larger rotations"
        )
    return warnings


def run_method(name: str, T_base_gripper: FloatArray, T_camera_board: FloatArray, points: FloatArray) -> MethodResult:
    """Run one solver, validate its output and score it; failures are reported, not raised."""
    try:
        if name in ROBOT_WORLD_METHODS:
            X, _ = solve_robot_world(T_base_gripper, T_camera_board, method=name)
        else:
            X = solve_opencv(T_base_gripper, T_camera_board, method=name)
    except cv2.error as exc:
        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else "cv2.error"
        return MethodResult(name, False, message=f"OpenCV raised: {first}")
    if not np.all(np.isfinite(X)):
        return MethodResult(name, False, message="returned NaN or inf")
    if name == "TSAI" and is_identity(X):
        return MethodResult(
            name,
            False,
            message="returned the identity: OpenCV >= 4.10 TSAI found fewer than 2 pose pairs rotating by "
            "17-116 deg relative to each other; include larger rotations",
        )
    if not is_rotation(X[:3, :3]):
        return MethodResult(name, False, X, message=f"returned a non-rotation (det {np.linalg.det(X[:3, :3]):.3f})")
    Y = fit_gripper_board(T_base_gripper, T_camera_board, X)
    res, rot, trans = consistency(T_base_gripper, T_camera_board, X, Y, points)
    return MethodResult(name, True, X, Y, res, rot, trans)


def check_direction(
    T_base_gripper: FloatArray, T_camera_board: FloatArray, points: FloatArray, config: HandEyeConfig
) -> None:
    """CalibrationError when the robot poses look inverted (gripper-from-base instead of base-from-gripper)."""
    as_given = run_method("PARK", T_base_gripper, T_camera_board, points)
    flipped = run_method("PARK", invert_transform(T_base_gripper), T_camera_board, points)
    if (
        flipped.ok
        and flipped.residual_mm * config.inverted_factor < as_given.residual_mm
        and as_given.residual_mm > config.inverted_min_mm
    ):
        given = f"only to {as_given.residual_mm:.1f} mm" if np.isfinite(as_given.residual_mm) else "not at all"
        raise CalibrationError(
            f"hand-eye: the robot poses look inverted: their inverses close the loop to {flipped.residual_mm:.2f} mm, "
            f"the poses as given {given}; robot poses must be T_base_gripper "
            "(gripper -> base, the pose the robot reports), not T_gripper_base"
        )


def calibrate_hand_eye(
    T_base_gripper: FloatArray,
    T_camera_board: FloatArray,
    points: FloatArray | None = None,
    config: HandEyeConfig = HandEyeConfig(),
    methods: tuple[str, ...] = ALL_METHODS,
) -> HandEyeSolution:
    """Solve eye-to-hand with every method and keep the one with the lowest consistency residual.

    Parameters
    ----------
    T_base_gripper : ndarray, shape (n, 4, 4)
        Robot poses, gripper -> base.
    T_camera_board : ndarray, shape (n, 4, 4)
        Board poses, board -> camera.
    points : ndarray, shape (m, 3), optional
        Board-frame points for the residual (the inner corners); a 0.2 m cube
        around the board origin when None.

    Raises
    ------
    CalibrationError
        Fewer than 3 pairs, degenerate motion, inverted robot poses, or no method succeeded.
    """
    g = np.asarray(T_base_gripper, dtype=np.float64)
    c = np.asarray(T_camera_board, dtype=np.float64)
    check_inputs(g, c)
    pts = virtual_points(config.virtual_board_half) if points is None else np.asarray(points, dtype=np.float64)
    summary = motion_summary(g)
    warnings = check_motion(summary, config)
    check_direction(g, c, pts, config)
    results = {name: run_method(name, g, c, pts) for name in methods}
    for r in results.values():
        if not r.ok:
            warnings.append(f"{r.name}: {r.message}")
    ok = [r for r in results.values() if r.ok]
    if not ok:
        raise CalibrationError(
            "hand-eye: every method failed: " + "; ".join(f"{r.name}: {r.message}" for r in results.values())
        )
    best = min(ok, key=lambda r: r.residual_mm)
    assert best.T_base_camera is not None
    turned = rotation_error_deg(np.eye(3), best.T_base_camera[:3, :3])
    if "TSAI" in results and turned > TSAI_SINGULAR_DEG:
        warnings.append(
            f"TSAI: the camera is turned by {turned:.0f} deg in the base frame; TSAI's tan(theta/2) rotation "
            "parametrisation is singular at 180 deg, so its answer is unreliable here"
        )
    return HandEyeSolution(results, best.name, warnings, summary)
