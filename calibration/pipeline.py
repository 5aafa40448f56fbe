"""The user-facing procedures behind the CLI: intrinsics from images, hand-eye from images or pose pairs.

Each procedure validates its input up front (raising CalibrationError with
one line that names the problem), computes, and returns a plain dict in the
layout of its JSON output plus what the pictures need.  The JSON outputs are
written by the caller (:func:`calibration.io.write_json`); the picture folders
by :func:`write_intrinsics_viz` and :func:`write_handeye_viz`.  The CLI and
the demo both calibrate through these functions.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from calibration.board import Chessboard
from calibration.board_pose import BoardPose, BoardPoseConfig, board_pose, solve_pnp
from calibration.bundle import BundleConfig, BundleResult, bundle_adjust
from calibration.corners import DetectorConfig, detect_corners, list_images
from calibration.errors import CalibrationError
from calibration.handeye import (
    ALL_METHODS,
    HandEyeConfig,
    HandEyeSolution,
    calibrate_hand_eye,
    consistency,
    virtual_points,
)
from calibration.intrinsics import MIN_VIEWS, IntrinsicsConfig, IntrinsicsResult, calibrate_intrinsics
from calibration.io import load_camera, load_robot_poses, load_samples
from calibration.refine import RefineConfig, RefineResult, project_views, refine_poses
from calibration.viz import draw_overlay, write_picture_dir, write_recording
from common.images import read_rgb, write_png_atomic
from common.types import FloatArray
from geometry.transforms import transform_error


@dataclass
class Detections:
    """Corners found per image file."""

    files: list[Path]
    corners: dict[str, FloatArray | None]  # file name -> (m, 2) px or None
    image_size: tuple[int, int]  # (width, height) px


def detect_all(
    files: list[Path], board: Chessboard, config: DetectorConfig | None = None, progress: bool = True
) -> Detections:
    """Read every image and detect the board; all images must share one size.

    Raises
    ------
    CalibrationError
        For an unreadable image, mixed image sizes, or duplicate file names.
    """
    config = config or DetectorConfig()
    names = [f.name for f in files]
    if len(set(names)) != len(names):
        raise CalibrationError("--images: two image files share a name; put each capture in its own directory")
    corners: dict[str, FloatArray | None] = {}
    size: tuple[int, int] | None = None
    for f in tqdm(files, desc="corners", unit="img", disable=not progress):
        img = read_rgb(f)
        s = (int(img.shape[1]), int(img.shape[0]))
        if size is None:
            size = s
        elif s != size:
            raise CalibrationError(
                f"image {f} is {s[0]}x{s[1]} but the first image is {size[0]}x{size[1]}; one camera only"
            )
        corners[f.name] = detect_corners(img, board, config)
    assert size is not None
    return Detections(files, corners, size)


# ----------------------------------------------------------------- intrinsics
def intrinsics_overlays(det: Detections, board: Chessboard, result: IntrinsicsResult) -> dict[str, NDArray[np.uint8]]:
    """Overlay per image: detected corners and their reprojection through the calibrated camera."""
    out = {}
    obj = board.object_points()
    for f in det.files:
        c = det.corners[f.name]
        if c is None:
            out[f.name] = draw_overlay(read_rgb(f), None, None, f"{f.name}: board not found", ok=False)
            continue
        T, _ = solve_pnp(c, obj, result.K, result.dist)
        uv, _ = cv2.projectPoints(obj, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], result.K, result.dist)
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        rms = float(np.sqrt(np.mean(np.sum((uv - c) ** 2, axis=1))))
        note = result.rejected.get(f.name, "outlier" if f.name in result.outliers else "")
        out[f.name] = draw_overlay(read_rgb(f), c, uv, f"{f.name}: {rms:.3f} px {note}".rstrip(), ok=not note)
    return out


def intrinsics_report(result: IntrinsicsResult, board: Chessboard) -> dict[str, Any]:
    """camera.json's content: the calibration (:meth:`IntrinsicsResult.as_dict`) and the board it saw."""
    return {**result.as_dict(), "board": {"cols": board.cols, "rows": board.rows, "square": board.square}}


def write_intrinsics_viz(
    viz: Path, det: Detections, board: Chessboard, result: IntrinsicsResult, overwrite: bool
) -> None:
    """Write the folder ``viz`` of overlays (``<image stem>_overlay.png``, :func:`intrinsics_overlays`)."""
    overlays = intrinsics_overlays(det, board, result)

    def fill(tmp: Path) -> None:
        for name, img in overlays.items():
            write_png_atomic(tmp / f"{Path(name).stem}_overlay.png", img)

    write_picture_dir(viz, overwrite, fill)


def run_intrinsics(
    images: str | os.PathLike[str],
    board: Chessboard,
    config: IntrinsicsConfig | None = None,
    detector: DetectorConfig | None = None,
    progress: bool = True,
) -> tuple[IntrinsicsResult, Detections]:
    """Detect the board in every image and calibrate the camera."""
    det = detect_all(list_images(images), board, detector, progress)
    return calibrate_intrinsics(det.corners, board, det.image_size, config or IntrinsicsConfig()), det


# ------------------------------------------------------------------- hand-eye
@dataclass(frozen=True)
class HandEyeRun:
    """Everything a hand-eye run produced: the report (handeye.json) and the data for pictures.

    Built with keywords; the image fields stay empty for a run from pose pairs (samples.json).
    """

    report: dict[str, Any]  # handeye.json's content
    solution: HandEyeSolution  # the closed-form methods and the best of them
    refined: RefineResult | None  # the refinement (a BundleResult from images), None when none ran
    T_base_gripper: FloatArray  # (n, 4, 4) robot poses of the pairs used, m
    T_camera_board: FloatArray  # (n, 4, 4) board poses in the camera of the pairs used (under K, dist), m
    names: list[str] = field(default_factory=list)  # image names of the pairs used
    corners: FloatArray | None = None  # (n, m, 2) detections of the pairs used, px
    files: list[Path] = field(default_factory=list)  # image files of the pairs used
    K: FloatArray | None = None  # (3, 3) intrinsics of the answer, px
    dist: FloatArray | None = None  # (k,) OpenCV distortion of the answer
    image_size: tuple[int, int] | None = None  # (width, height) px
    points: FloatArray | None = None  # (m, 3) board points (virtual cube corners for pose pairs), board frame, m


def pair_images_with_poses(files: list[Path], names: list[str] | None, T_base_gripper: FloatArray) -> FloatArray:
    """Robot pose (n, 4, 4) for each image file, by name when the pose file names images, else by order."""
    if names is None:
        if len(files) != len(T_base_gripper):
            raise CalibrationError(
                f"{len(files)} images but {len(T_base_gripper)} robot poses; they must pair up one to one "
                "(name the images in robot_poses.json to pair by name)"
            )
        return T_base_gripper
    by_name = dict(zip(names, T_base_gripper))
    have = {f.name for f in files}
    missing = sorted(have - set(by_name))
    extra = sorted(set(by_name) - have)
    if missing or extra:
        raise CalibrationError(
            f"{len(files)} images but {len(names)} robot poses: "
            + (f"no pose for {missing[:3]}{'...' if len(missing) > 3 else ''}; " if missing else "")
            + (f"no image for poses of {extra[:3]}{'...' if len(extra) > 3 else ''}" if extra else "")
        )
    return np.stack([by_name[f.name] for f in files])


def _method_table(solution: HandEyeSolution) -> dict[str, Any]:
    return {name: r.as_dict() for name, r in solution.methods.items()}


def _residuals(g: FloatArray, c: FloatArray, X: FloatArray, Y: FloatArray, pts: FloatArray) -> dict[str, float]:
    point, rot, trans = consistency(g, c, X, Y, pts)
    return {"point_mm": point, "rotation_deg": rot, "translation_mm": trans}


@dataclass
class _Views:
    """The images of a hand-eye run with their robot poses, corners and board poses, and which are usable."""

    files: list[Path]
    T_base_gripper: FloatArray  # (n_files, 4, 4)
    camera: dict[str, Any]  # load_camera's K, dist, image_size
    image_size: tuple[int, int]
    corners: dict[str, FloatArray | None]  # per file name
    board_poses: dict[int, BoardPose]  # per file index where the board was found
    views: dict[str, Any]  # the report's per-view entries
    used: list[int]  # indices of the usable files
    warnings: list[str]


def _load_views(
    images: str | os.PathLike[str],
    robot_poses: str | os.PathLike[str],
    camera: str | os.PathLike[str],
    board: Chessboard,
    detector: DetectorConfig | None,
    pose_check: BoardPoseConfig,
    progress: bool,
    found: Detections | None = None,
) -> _Views:
    """Read images, robot poses and intrinsics, detect the board (unless ``found`` holds the corners of these
    very files), and keep the views whose board pose is sound."""
    files = list_images(images)
    names, T_bg_all = load_robot_poses(robot_poses)
    T_bg_all = pair_images_with_poses(files, names, T_bg_all)
    cam = load_camera(camera)
    if found is not None and [f.name for f in found.files] != [f.name for f in files]:
        raise CalibrationError(f"the corners given were found in other images than those of {images}")
    det = found or detect_all(files, board, detector, progress)
    if cam["image_size"] is not None and tuple(cam["image_size"]) != det.image_size:
        w, h = cam["image_size"]
        raise CalibrationError(
            f"the images are {det.image_size[0]}x{det.image_size[1]} but {camera} was calibrated at {w}x{h}"
        )
    if not any(det.corners[f.name] is not None for f in files):
        raise CalibrationError(
            f"the {board.cols}x{board.rows} board was found in none of the {len(files)} images; "
            "check --board: it must count the INNER corners, columns x rows (a board of 10x7 squares is 9x6)"
        )
    obj = board.object_points()
    views: dict[str, Any] = {}
    used: list[int] = []
    poses: dict[int, BoardPose] = {}
    for i, f in enumerate(files):
        c = det.corners[f.name]
        if c is None:
            views[f.name] = {"used": False, "reason": "board not found"}
            continue
        bp = board_pose(c, obj, cam["K"], cam["dist"], det.image_size, pose_check)
        poses[i] = bp
        views[f.name] = {"used": bp.agree, "reason": bp.message, "pnp": bp.as_dict()}
        if bp.agree:
            used.append(i)
    warnings = [f"{f.name}: rejected, {v['reason']}" for f in files if not (v := views[f.name])["used"]]
    if len(used) < MIN_VIEWS:
        raise CalibrationError(
            f"only {len(used)} usable views (board found and OpenCV/pycolmap poses agree) of {len(files)}; "
            f"at least {MIN_VIEWS} are needed"
        )
    return _Views(files, T_bg_all, cam, det.image_size, det.corners, poses, views, used, warnings)


def _note_bundle(v: _Views, ref: BundleResult, refined: bool, intrinsics: bool) -> list[int]:
    """Record the bundle adjustment in the views and warnings; returns the used views it left out whole."""
    used_names = [v.files[i].name for i in v.used]
    dropped = ref.dropped_views if refined else []
    if dropped:
        v.warnings.append(
            "bundle adjustment left out whole views (most of their corners far off the others' model: a wrong "
            "robot pose or detection?): " + ", ".join(used_names[i] for i in dropped)
        )
    if refined and intrinsics:
        v.warnings.append(
            "the intrinsics were refined with the hand-eye chain: use camera_refined (K, dist) of this file together "
            "with its T_base_camera, not camera.json"
        )
    for i, (name, e) in enumerate(zip(used_names, ref.per_view_rms.tolist())):
        entry = v.views[name]
        entry["reprojection_rms_px"] = e
        entry["corners_rejected"] = int((~ref.inliers[i]).sum())
        entry["left_out_by_bundle_adjustment"] = i in dropped
        if i in dropped:
            entry["used"] = False
            entry["reason"] = "left out by the bundle adjustment: its corners do not fit the other views"
    return list(dropped)


@dataclass(frozen=True)
class _Solved:
    """The hand-eye answer of a run from images: closed form, then the bundle adjustment when it helped."""

    solution: HandEyeSolution  # the closed-form methods and the best of them
    bundle: BundleResult  # the bundle adjustment over every corner, kept or not
    refined: bool  # the bundle adjustment lowered the reprojection error: X, Y (and K, dist) are its answer
    refined_intrinsics: bool  # ... and it estimated the intrinsics too: K, dist are its answer
    T_base_camera: FloatArray  # (4, 4) the answer X, m
    T_gripper_board: FloatArray  # (4, 4) the answer Y, m
    T_base_camera_closed_form: FloatArray  # (4, 4) the closed-form X the refinement started from, m
    K: FloatArray  # (3, 3) intrinsics of the answer, px
    dist: FloatArray  # (k,) OpenCV distortion of the answer
    T_base_gripper: FloatArray  # (n, 4, 4) robot poses of the n usable views, m
    T_camera_board: FloatArray  # (n, 4, 4) board poses of those views under K, dist, m
    corners: FloatArray  # (n, m, 2) their detected corners, px
    kept: list[int]  # indices into the n usable views of those the bundle adjustment kept


def _solve_views(
    v: _Views, board: Chessboard, handeye: HandEyeConfig, methods: tuple[str, ...], bundle: BundleConfig
) -> _Solved:
    """Solve the usable views: closed form, then the bundle adjustment, kept only when it lowers the
    reprojection error; notes both in ``v``'s warnings and per-view entries."""
    K, dist, obj, used = v.camera["K"], v.camera["dist"], board.object_points(), v.used
    g = v.T_base_gripper[used]
    c_poses = np.stack([v.board_poses[i].T_camera_board for i in used])
    corners = np.stack([v.corners[v.files[i].name] for i in used])  # type: ignore[misc]
    solution = calibrate_hand_eye(g, c_poses, obj, handeye, methods)
    v.warnings.extend(solution.warnings)
    X0, Y0 = solution.T_base_camera, solution.T_gripper_board
    ref = bundle_adjust(g, corners, obj, K, dist, X0, Y0, bundle)
    refined = ref.success and ref.rms <= ref.initial_rms + 1e-9
    if refined:
        X, Y = ref.T_base_camera, ref.T_gripper_board
    else:
        v.warnings.append(f"refinement did not improve the reprojection error ({ref.message}); keeping {solution.best}")
        X, Y = X0, Y0
    dropped = _note_bundle(v, ref, refined, bundle.intrinsics)
    K_out = ref.K if refined and bundle.intrinsics and ref.K is not None else K
    d_out = ref.dist if refined and bundle.intrinsics and ref.dist is not None else dist
    if K_out is not K:
        # the board poses under the refined intrinsics: the consistency residuals compare like with like
        c_poses = np.stack([solve_pnp(c, obj, K_out, d_out)[0] for c in corners])
    return _Solved(
        solution=solution,
        bundle=ref,
        refined=refined,
        refined_intrinsics=refined and bundle.intrinsics,
        T_base_camera=X,
        T_gripper_board=Y,
        T_base_camera_closed_form=X0,
        K=K_out,
        dist=d_out,
        T_base_gripper=g,
        T_camera_board=c_poses,
        corners=corners,
        kept=[i for i in range(len(used)) if i not in dropped],
    )


def run_handeye_images(
    images: str | os.PathLike[str],
    robot_poses: str | os.PathLike[str],
    camera: str | os.PathLike[str],
    board: Chessboard,
    handeye: HandEyeConfig | None = None,
    pose_check: BoardPoseConfig | None = None,
    refine: RefineConfig | None = None,
    detector: DetectorConfig | None = None,
    methods: tuple[str, ...] = ALL_METHODS,
    progress: bool = True,
    bundle: BundleConfig | None = None,
    found: Detections | None = None,
) -> HandEyeRun:
    """Hand-eye calibration from images, robot poses and intrinsics (see the module docstring of handeye).

    ``found``: the corners :func:`run_intrinsics` detected in the same images (they are not detected again).

    The closed-form answer is refined by :func:`calibration.bundle.bundle_adjust` over every corner: X and Y,
    and with ``refine.intrinsics`` the intrinsics and the distortion model too.  ``bundle`` defaults to the
    robust settings of :class:`BundleConfig` with ``intrinsics``, ``loss`` and ``f_scale_px`` taken from ``refine``.
    """
    handeye, pose_check, refine = handeye or HandEyeConfig(), pose_check or BoardPoseConfig(), refine or RefineConfig()
    if bundle is None:
        bundle = BundleConfig(intrinsics=refine.intrinsics, loss=refine.loss, f_scale_px=refine.f_scale_px)
    v = _load_views(images, robot_poses, camera, board, detector, pose_check, progress, found)
    s = _solve_views(v, board, handeye, methods, bundle)
    return HandEyeRun(
        report=_handeye_report(v, s, board, str(camera)),
        solution=s.solution,
        refined=s.bundle,
        T_base_gripper=s.T_base_gripper,
        T_camera_board=s.T_camera_board,
        names=[v.files[i].name for i in v.used],
        corners=s.corners,
        files=[v.files[i] for i in v.used],
        K=s.K,
        dist=s.dist,
        image_size=v.image_size,
        points=board.object_points(),
    )


def _handeye_report(v: _Views, s: _Solved, board: Chessboard, camera_source: str) -> dict[str, Any]:
    """handeye.json's content, from the views of a run and their answer; ``camera_source``: camera.json's path."""
    size = list(v.image_size)
    X, Y, X0, ref, kept = s.T_base_camera, s.T_gripper_board, s.T_base_camera_closed_form, s.bundle, s.kept
    return {
        "T_base_camera": X,
        "T_gripper_board": Y,
        "method": s.solution.best,
        "refined": s.refined,
        "methods": _method_table(s.solution),
        "residuals": {
            **_residuals(s.T_base_gripper[kept], s.T_camera_board[kept], X, Y, board.object_points()),
            "reprojection_rms_px": ref.rms,
            "reprojection_rms_px_before_refinement": ref.initial_rms,
            "reprojection_rms_px_all_corners": ref.rms_all,
        },
        "refinement": ref.as_dict(),
        "refinement_change": _change(X0, X),
        "pairs_used": len(kept),
        "pairs_total": len(v.files),
        "views": v.views,
        "motion": s.solution.motion,
        "warnings": v.warnings,
        "board": {"cols": board.cols, "rows": board.rows, "square": board.square},
        "camera": {"K": v.camera["K"], "dist": v.camera["dist"], "image_size": size, "source": camera_source},
        **(
            {"camera_refined": {"K": ref.K, "dist": ref.dist, "image_size": size, "distortion_model": ref.distortion}}
            if s.refined_intrinsics
            else {}
        ),
        "frames": "T_a_b maps b coordinates into a; base = robot base, camera = OpenCV camera, "
        "gripper = the robot's reported TCP frame, board = first inner corner, z into the board",
    }


def _change(X0: FloatArray, X: FloatArray) -> dict[str, float]:
    """How far the refinement moved T_base_camera (4, 4) from the closed form X0 (4, 4): degrees and mm."""
    rotation_deg, translation_mm = transform_error(X0, X)
    return {"rotation_deg": rotation_deg, "translation_mm": translation_mm}


def handeye_overlays(run: HandEyeRun) -> dict[str, NDArray[np.uint8]]:
    """Overlay per used image: detections and their reprojection through the final T_base_camera, T_gripper_board."""
    assert run.corners is not None and run.K is not None and run.dist is not None and run.points is not None
    X = np.asarray(run.report["T_base_camera"])
    Y = np.asarray(run.report["T_gripper_board"])
    uv = project_views(X, Y, run.T_base_gripper, run.points, run.K, run.dist)
    out = {}
    for f, name, c, p in zip(run.files, run.names, run.corners, uv):
        rms = float(np.sqrt(np.mean(np.sum((p - c) ** 2, axis=1))))
        out[name] = draw_overlay(read_rgb(f), c, p, f"{name}: hand-eye reprojection {rms:.3f} px")
    return out


def write_handeye_viz(viz: Path, run: HandEyeRun, overwrite: bool) -> int:
    """Write the folder ``viz``: an overlay per used image (``<image stem>_reprojection.png``,
    :func:`handeye_overlays`; none for pose pairs) and ``handeye.rrd``; returns the number of overlays."""
    overlays = handeye_overlays(run) if run.corners is not None else {}
    X = np.asarray(run.report["T_base_camera"])
    Y = np.asarray(run.report["T_gripper_board"])

    def fill(tmp: Path) -> None:
        for name, img in overlays.items():
            write_png_atomic(tmp / f"{Path(name).stem}_reprojection.png", img)
        images = [read_rgb(f) for f in run.files] if run.files else None
        points = run.points if run.points is not None else np.zeros((1, 3))
        write_recording(
            tmp / "handeye.rrd", X, run.K, run.image_size, run.T_base_gripper, Y, run.T_camera_board, points,
            images, run.names or None,
        )  # fmt: skip

    write_picture_dir(viz, overwrite, fill)
    return len(overlays)


def run_handeye_samples(
    samples: str | os.PathLike[str],
    handeye: HandEyeConfig | None = None,
    refine: RefineConfig | None = None,
    methods: tuple[str, ...] = ALL_METHODS,
    refine_poses_too: bool = False,
) -> HandEyeRun:
    """Hand-eye calibration from measured pose pairs (samples.json).

    The answer is the method with the lowest consistency residual.  With
    ``refine_poses_too`` it is then refined on the pose residual itself (there
    are no corners to reproject); on the real MoveIt samples that lowers the
    residual by hundredths of a millimetre only, so it is off by default.
    """
    handeye, refine = handeye or HandEyeConfig(), refine or RefineConfig()
    g, c = load_samples(samples)
    solution = calibrate_hand_eye(g, c, None, handeye, methods)
    warnings = list(solution.warnings)
    pts = virtual_points(handeye.virtual_board_half)
    X0, Y0 = solution.T_base_camera, solution.T_gripper_board
    X, Y, ref, refined = X0, Y0, None, False
    if refine_poses_too:
        ref = refine_poses(g, c, pts, X0, Y0, refine)
        refined = ref.success and ref.rms <= ref.initial_rms + 1e-9
        if refined:
            X, Y = ref.T_base_camera, ref.T_gripper_board
        else:
            warnings.append(f"refinement did not improve the pose residual ({ref.message}); keeping {solution.best}")
    report = {
        "T_base_camera": X,
        "T_gripper_board": Y,
        "method": solution.best,
        "refined": refined,
        "methods": _method_table(solution),
        "residuals": _residuals(g, c, X, Y, pts),
        "refinement": None if ref is None else ref.as_dict(),
        "refinement_change": _change(X0, X),
        "pairs_used": len(g),
        "pairs_total": len(g),
        "motion": solution.motion,
        "warnings": warnings,
        "residual_points": f"corners of a {2 * handeye.virtual_board_half:g} m cube around the board origin",
        "frames": "T_a_b maps b coordinates into a; base = robot base, camera = OpenCV camera, "
        "gripper = the robot's reported TCP frame",
    }
    return HandEyeRun(report=report, solution=solution, refined=ref, T_base_gripper=g, T_camera_board=c, points=pts)


def format_handeye(report: dict[str, Any]) -> str:
    """A short table a person can read: per-method residuals, then the answer."""
    lines = [f"{'method':<12} {'residual mm':>11} {'rot deg':>8} {'trans mm':>9}  note"]
    for name, r in report["methods"].items():
        if r["ok"]:
            mark = "<- chosen" if name == report["method"] else ""
            lines.append(
                f"{name:<12} {r['residual_mm']:11.3f} {r['rotation_deg']:8.4f} {r['translation_mm']:9.3f}  {mark}"
            )
        else:
            lines.append(f"{name:<12} {'failed':>11} {'':>8} {'':>9}  {r['message']}")
    res = report["residuals"]
    X = np.asarray(report["T_base_camera"])
    lines.append(
        f"final ({report['method']}{' + refinement' if report['refined'] else ''}, {report['pairs_used']} pairs): "
        f"residual {res['point_mm']:.3f} mm, {res['rotation_deg']:.4f} deg, {res['translation_mm']:.3f} mm"
        + (f", reprojection {res['reprojection_rms_px']:.3f} px" if "reprojection_rms_px" in res else "")
    )
    ba = report.get("refinement") or {}
    if report["refined"] and "corners_used" in ba:
        lines.append(
            f"bundle adjustment: {ba['corners_used']} of {ba['corners_total']} corners kept, "
            f"corner noise {ba['noise_px']:.3f} px, distortion {ba['distortion']}"
            + (f", {len(ba['dropped_views'])} view(s) left out" if ba["dropped_views"] else "")
        )
    lines.append(f"camera position in base frame: ({X[0, 3]:.4f}, {X[1, 3]:.4f}, {X[2, 3]:.4f}) m")
    for w in report["warnings"]:
        lines.append(f"warning: {w}")
    return "\n".join(lines)
