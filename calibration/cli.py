"""``python -m calibration {capture-sim, intrinsics, handeye}``.

Bad input ends with one line, ``python -m calibration COMMAND: error: <what is
wrong and what was expected>``, and exit status 2 (:mod:`common.cli`; a bug
prints its traceback and exits with 1); flags are range-checked while parsing and
outputs are checked before any work, so that nothing is computed only to be
refused; outputs are written atomically.
Pictures (reprojection overlays and a rerun recording) go to ``--viz DIR``,
by default beside ``--out`` as ``<out stem>_viz/``; ``--no-viz`` skips them.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from calibration.board import parse_board
from calibration.bundle import DISTORTION_TERMS
from calibration.errors import CalibrationError
from calibration.handeye import ALL_METHODS
from calibration.io import write_json
from common.cli import Parser, name_list, nonnegative_float, nonnegative_int, positive_float, positive_int, run
from common.files import check_writable


def _viz_dir(args: argparse.Namespace) -> Path | None:
    if args.no_viz:
        return None
    out = Path(args.out)
    return Path(args.viz) if args.viz else out.with_name(f"{out.stem}_viz")


# ----------------------------------------------------------------- commands
def cmd_capture_sim(args: argparse.Namespace) -> int:
    from calibration.capture import CaptureConfig, simulate, write_capture
    from calibration.render import RenderConfig

    board = parse_board(args.board, args.square)
    out = Path(args.out)
    check_writable(out, args.overwrite, "--out")
    config = CaptureConfig(
        n_poses=args.poses,
        seed=args.seed,
        board=board,
        noise_std=args.noise,
        blur_sigma=args.blur,
        render=replace(RenderConfig(), supersample=args.supersample, shadows=not args.no_shadows),
    )
    capture = simulate(config, progress=not args.quiet)
    write_capture(capture, config, out, args.overwrite)
    s = capture.stats
    print(
        f"capture-sim: {len(capture.images)} images of a {board.describe()} board in {out}; "
        f"pairwise rotation median {s['median_rotation_deg']:.1f} deg, max {s['max_rotation_deg']:.1f} deg, "
        f"axis spread {s['axis_spread']:.2f}; rejected candidates {s['rejections']}"
    )
    return 0


def cmd_intrinsics(args: argparse.Namespace) -> int:
    from calibration.corners import DetectorConfig
    from calibration.intrinsics import IntrinsicsConfig, format_table
    from calibration.pipeline import intrinsics_report, run_intrinsics, write_intrinsics_viz

    board = parse_board(args.board, args.square)
    out = check_writable(args.out, args.overwrite, "--out")
    viz = _viz_dir(args)
    if viz is not None:
        check_writable(viz, args.overwrite, "--viz")
    config = IntrinsicsConfig(
        distortion=args.distortion,
        outlier_factor=args.outlier_factor,
        outlier_min_px=args.outlier_min_px,
        drop_outliers=args.drop_outliers,
    )
    result, det = run_intrinsics(args.images, board, config, DetectorConfig(detector=args.detector), not args.quiet)
    write_json(out, intrinsics_report(result, board), args.overwrite)
    print(format_table(result))
    if result.outliers and not args.drop_outliers:
        print(
            f"{len(result.outliers)} view(s) far above the rest; rerun with --drop-outliers to calibrate without them"
        )
    print(f"wrote {out}")
    if viz is not None:
        write_intrinsics_viz(viz, det, board, result, args.overwrite)
        print(f"wrote overlays to {viz}")
    return 0


def cmd_handeye(args: argparse.Namespace) -> int:
    from calibration.bundle import BundleConfig
    from calibration.corners import DetectorConfig
    from calibration.pipeline import format_handeye, run_handeye_images, run_handeye_samples, write_handeye_viz
    from calibration.refine import RefineConfig

    out = check_writable(args.out, args.overwrite, "--out")
    viz = _viz_dir(args)
    if viz is not None:
        check_writable(viz, args.overwrite, "--viz")
    methods = args.methods or ALL_METHODS
    if args.samples:
        if args.images or args.robot_poses or args.camera or args.refine_intrinsics or args.refine_distortion:
            raise CalibrationError("give either --samples, or --images with --robot-poses and --camera, not both")
        run = run_handeye_samples(args.samples, methods=methods, refine_poses_too=args.refine_poses)
    else:
        if args.refine_poses:
            raise CalibrationError("--refine-poses applies to --samples only (images are refined on their corners)")
        if args.refine_distortion and not args.refine_intrinsics:
            raise CalibrationError("--refine-distortion applies with --refine-intrinsics only")
        missing = [f"--{n.replace('_', '-')}" for n in ("images", "robot_poses", "camera") if not getattr(args, n)]
        if missing:
            raise CalibrationError(f"handeye from images needs {', '.join(missing)} (or use --samples samples.json)")
        board = parse_board(args.board, args.square)
        run = run_handeye_images(
            args.images,
            args.robot_poses,
            args.camera,
            board,
            refine=RefineConfig(intrinsics=args.refine_intrinsics),
            methods=methods,
            detector=DetectorConfig(detector=args.detector),
            progress=not args.quiet,
            bundle=BundleConfig(
                intrinsics=args.refine_intrinsics,
                distortion=args.refine_distortion or "auto",
                reject_sigma=args.reject_sigma,
            ),
        )
    write_json(out, run.report, args.overwrite)
    print(format_handeye(run.report))
    print(f"wrote {out}")
    if viz is not None:
        n_overlays = write_handeye_viz(viz, run, args.overwrite)
        print(f"wrote {n_overlays} overlays and handeye.rrd to {viz}")
    return 0


# ------------------------------------------------------------------- parser
def build_parser() -> Parser:
    p = Parser(
        prog="python -m calibration",
        description="Chessboard intrinsics and eye-to-hand calibration (camera fixed, board on the gripper). "
        "Bad input: one-line error, exit status 2.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    add_capture_parser(sub)
    add_intrinsics_parser(sub)
    add_handeye_parser(sub)
    return p


def add_common(sp: argparse.ArgumentParser, square: float) -> None:
    """The board and output flags every subcommand has."""
    sp.add_argument("--board", default="9x6", help="inner corners COLSxROWS (default 9x6)")
    sp.add_argument("--square", type=positive_float, default=square, help=f"square size in metres (default {square})")
    sp.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")


def add_capture_parser(sub: argparse._SubParsersAction[Parser]) -> None:
    """``capture-sim``."""
    c = sub.add_parser("capture-sim", help="render a calibration capture in the simulated workcell")
    c.add_argument("--out", required=True, help="output directory (images/, robot_poses.json, ground_truth.json)")
    c.add_argument("--poses", type=positive_int, default=20, help="number of robot poses / images (default 20)")
    c.add_argument("--seed", type=nonnegative_int, default=0, help="random seed (default 0)")
    c.add_argument(
        "--noise", type=nonnegative_float, default=0.0, help="Gaussian pixel noise, grey levels of 255 (default 0)"
    )
    c.add_argument("--blur", type=nonnegative_float, default=0.0, help="Gaussian blur sigma in pixels (default 0)")
    c.add_argument(
        "--supersample", type=positive_int, default=3, help="render at this multiple, then average (default 3)"
    )
    c.add_argument("--no-shadows", action="store_true", help="render without shadows")
    add_common(c, 0.03)
    c.set_defaults(func=cmd_capture_sim)


def add_intrinsics_parser(sub: argparse._SubParsersAction[Parser]) -> None:
    """``intrinsics``."""
    i = sub.add_parser("intrinsics", help="calibrate the camera from chessboard images")
    i.add_argument("--images", required=True, help="directory of images or a glob pattern (quote it)")
    i.add_argument("--out", required=True, help="camera.json to write")
    i.add_argument("--drop-outliers", action="store_true", help="recalibrate without views far above the rest")
    i.add_argument("--distortion", default="k1k2p1p2", choices=["none", "k1k2", "k1k2p1p2", "k1k2p1p2k3"])
    i.add_argument(
        "--outlier-factor", type=positive_float, default=2.5, help="outlier: RMS above this x median (default 2.5)"
    )
    i.add_argument(
        "--outlier-min-px", type=nonnegative_float, default=0.25, help="... and this many px above it (default 0.25)"
    )
    i.add_argument("--detector", default="auto", choices=["auto", "classic", "sb"])
    i.add_argument("--viz", help="directory for overlays (default <out stem>_viz beside --out)")
    i.add_argument("--no-viz", action="store_true", help="write no pictures")
    add_common(i, 0.025)
    i.set_defaults(func=cmd_intrinsics)


def add_handeye_parser(sub: argparse._SubParsersAction[Parser]) -> None:
    """``handeye``."""
    h = sub.add_parser("handeye", help="eye-to-hand calibration: T_base_camera")
    h.add_argument("--images", help="directory of images (paired with --robot-poses)")
    h.add_argument("--robot-poses", help="robot_poses.json: T_base_gripper per image")
    h.add_argument("--camera", help="camera.json from `intrinsics`")
    h.add_argument("--samples", help="samples.json: [{T_base_gripper, T_camera_board}, ...] instead of images")
    h.add_argument("--out", required=True, help="handeye.json to write")
    h.add_argument(
        "--methods",
        type=name_list(ALL_METHODS, upper=True),
        help=f"comma-separated subset of {','.join(ALL_METHODS)} (default all)",
    )
    h.add_argument("--detector", default="auto", choices=["auto", "classic", "sb"])
    h.add_argument(
        "--refine-intrinsics",
        action="store_true",
        help="also refine fx, fy, cx, cy, k1, k2, p1, p2 with the hand-eye chain (written as camera_refined)",
    )
    h.add_argument(
        "--refine-distortion",
        choices=["auto", *DISTORTION_TERMS],
        help="with --refine-intrinsics: the distortion model to fit; auto (default) keeps the coefficients the "
        "corners need (Bayesian information criterion over none, k1k2, k1k2p1p2 and the model of camera.json)",
    )
    h.add_argument(
        "--reject-sigma",
        type=nonnegative_float,
        default=4.5,
        help="leave out corners whose reprojection error exceeds this many corner-noise sigmas "
        "(and 0.1 px), and views that lose half their corners; 0 keeps every corner (default 4.5)",
    )
    h.add_argument(
        "--refine-poses",
        action="store_true",
        help="with --samples: refine the chosen answer on the pose residual too (off: it barely moves real data)",
    )
    h.add_argument("--viz", help="directory for overlays and handeye.rrd (default <out stem>_viz beside --out)")
    h.add_argument("--no-viz", action="store_true", help="write no pictures")
    add_common(h, 0.03)
    h.set_defaults(func=cmd_handeye)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (see common.cli: 2 bad input, 1 a bug, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return run(f"{parser.prog} {args.command}", args.func, args)
