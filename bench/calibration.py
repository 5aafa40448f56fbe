"""Hand-eye accuracy on simulated captures: error of T_base_camera against ground truth, beside the noise floor.

Part 1: one capture of 40 rendered poses in the simulated workcell (SAPIEN,
the workstation camera, the Panda holding the chessboard plate); corners are
detected in every image and Gaussian noise of 0.2 px per coordinate is added
to them.  The first 5, 10, 20 and 40 views are then calibrated:

[A] with the true intrinsics (the hand-eye stage alone), and
[B] with intrinsics calibrated by cv2.calibrateCamera from the same noisy views
    (the whole pipeline).

Columns: every OpenCV method, the one the CLI chooses by the lowest consistency
residual, ``refined`` (``refine_reprojection``: X and Y on every corner, Huber
loss; ``refined+K`` also fx, fy, cx, cy, k1, k2, p1, p2: the CLI's
``handeye --refine-intrinsics`` before the bundle adjustment), ``bundle``
(``bundle_adjust``, what the CLI runs now: X and Y with corner rejection;
``bundle+K`` also the intrinsics, with the distortion model chosen by the
information criterion) and the noise floors.  Each method cell is the mean over
``--trials`` noise draws.

Part 2, the CLI's case: captures of 20 poses for each of ``--seeds`` with the
detected corners as they are (no added noise) and K calibrated from the same
views: the error of ``refined+K`` and of ``bundle+K``, beside the floors.

The noise floor
---------------
What a perfect solver would reach at this corner noise with these views
(:func:`calibration.bundle.noise_floor`): the true K, zero distortion,
T_base_camera, T_gripper_board and robot poses of the capture give the true
corner of every view, Gaussian noise is added with the sigma actually measured
on the renders (the RMS per coordinate of the detected corners against the true
projections, in quadrature with the added noise), and the maximum-likelihood
estimator (least squares over every corner, started at the truth) solves each
of ``--floor-draws`` draws; the floor is the median error.  It depends on what
is estimated: ``floor`` in [A] estimates X and Y only (K known); in [B]
``floor4`` estimates K and k1 k2 p1 p2 as well (the model of camera.json) and
``floor0`` K without distortion (the model the information criterion picks on
these distortion-free renders).  A solver cannot beat the floor of the model it
fits except by luck of the draw (medians of few draws scatter by tens of per
cent); the gap between a method and the floor is what a better solver could
still gain.  The detector's error on the renders is not quite independent
Gaussian noise (it depends on the board's tilt and position), so the errors of
part 2 may sit somewhat above their floor.  Targets at 20 poses: at most
0.05 degrees and 0.5 mm.

Usage: ``.venv/bin/python bench/calibration.py [--poses 40 --seed 7 --trials 5 --noise 0.2 --floor-draws 50
--seeds 31337,1,2,3,4]`` (``--seeds ""`` skips part 2)
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibration.board_pose import board_pose  # noqa: E402
from calibration.bundle import BundleConfig, bundle_adjust, corner_noise, noise_floor  # noqa: E402
from calibration.capture import Capture, CaptureConfig, simulate  # noqa: E402
from calibration.corners import detect_corners  # noqa: E402
from calibration.handeye import ALL_METHODS, calibrate_hand_eye  # noqa: E402
from calibration.intrinsics import calibrate_views  # noqa: E402
from calibration.refine import RefineConfig, project_views, refine_reprojection  # noqa: E402
from common.cli import Parser, int_in, int_list, nonnegative_float, nonnegative_int, positive_int, run  # noqa: E402
from geometry.transforms import transform_error  # noqa: E402

SUBSETS = (5, 10, 20, 40)
SHORT = {"DANIILIDIS": "DANIIL", "RWHE_SHAH": "RW_SHAH", "RWHE_LI": "RW_LI"}
TARGET_DEG, TARGET_MM = 0.05, 0.5
FLOORS_A: dict[str, str | None] = {"floor": None}
FLOORS_B: dict[str, str | None] = {"floor4": "k1k2p1p2", "floor0": "none"}
"""Floor columns: the distortion model the ideal estimator fits (None: K and distortion known)."""


def errors(T: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Rotation (deg) and translation (mm) error of a T_base_camera."""
    return transform_error(T, truth)


def run_subset(
    corners: list[np.ndarray],
    T_base_gripper: np.ndarray,
    board_points: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    truth: np.ndarray,
    with_intrinsics: bool,
) -> dict[str, tuple[float, float]]:
    """Errors of every method, the chosen one, the refinements and the bundle adjustment for one set of views."""
    poses, used = [], []
    for i, c in enumerate(corners):
        bp = board_pose(c, board_points, K, dist, (640, 480))
        if bp.agree:
            poses.append(bp.T_camera_board)
            used.append(i)
    g = T_base_gripper[used]
    sol = calibrate_hand_eye(g, np.stack(poses), board_points)
    out = {name: (errors(r.T_base_camera, truth) if r.ok else (np.nan, np.nan)) for name, r in sol.methods.items()}
    out["chosen"] = errors(sol.T_base_camera, truth)
    obs = np.stack([corners[i] for i in used])
    X0, Y0 = sol.T_base_camera, sol.T_gripper_board
    ref = refine_reprojection(g, obs, board_points, K, dist, X0, Y0)
    out["refined"] = errors(ref.T_base_camera, truth)
    ba = bundle_adjust(g, obs, board_points, K, dist, X0, Y0, BundleConfig(intrinsics=False))
    out["bundle"] = errors(ba.T_base_camera, truth)
    if with_intrinsics:
        refk = refine_reprojection(g, obs, board_points, K, dist, X0, Y0, RefineConfig(intrinsics=True))
        out["refined+K"] = errors(refk.T_base_camera, truth)
        bak = bundle_adjust(g, obs, board_points, K, dist, X0, Y0, BundleConfig(intrinsics=True))
        out["bundle+K"] = errors(bak.T_base_camera, truth)
    return out


def floors(
    cap: Capture, n: int, board_points: np.ndarray, sigma: float, draws: int, models: dict[str, str | None]
) -> dict[str, tuple[float, float]]:
    """Median (rotation deg, translation mm) of the ideal estimator on the first n views, per floor column."""
    g = cap.T_base_gripper[:n]
    X, Y = cap.T_base_camera, cap.T_gripper_board
    return {
        name: noise_floor(g, board_points, cap.K, np.zeros(5), X, Y, sigma, draws, seed=n, distortion=model).median
        for name, model in models.items()
    }


def table(
    title: str,
    cells: dict[int, dict[str, list[tuple[float, float]]]],
    floor: dict[int, dict[str, tuple[float, float]]],
    columns: list[str],
) -> list[str]:
    """Two blocks (rotation, translation) with one row per subset size: methods (mean), then floors (median)."""
    fcols = list(next(iter(floor.values())))
    head = f"{'poses':>5} " + " ".join(f"{SHORT.get(c, c):>9}" for c in [*columns, *fcols])
    lines = [title]
    for k, unit in ((0, "rotation error, degrees"), (1, "translation error, mm")):
        lines += [f"  {unit}", "  " + head]
        for n, row in cells.items():
            vals = [np.nanmean([v[k] for v in row[c]]) for c in columns] + [floor[n][c][k] for c in fcols]
            lines.append("  " + f"{n:>5} " + " ".join(f"{v:9.3f}" if k else f"{v:9.4f}" for v in vals))
    return lines


def detect_all(cap: Capture, config: CaptureConfig) -> list[np.ndarray]:
    """Corners of every render; a render without a board is a bug."""
    detected = []
    for img in cap.images:
        c = detect_corners(img, config.board)
        if c is None:
            raise RuntimeError("the board was not found in a render")
        detected.append(c)
    return detected


def true_corners(cap: Capture, P: np.ndarray) -> np.ndarray:
    """(n, m, 2) projections of the board corners through the true chain and camera (no distortion)."""
    return project_views(cap.T_base_camera, cap.T_gripper_board, cap.T_base_gripper, P, cap.K, np.zeros(5))


def verdict(rot: float, trans: float) -> str:
    """PASS when both errors are within the targets."""
    return "PASS" if rot <= TARGET_DEG and trans <= TARGET_MM else "MISS"


def part_one(args: argparse.Namespace) -> list[str]:
    """[A] and [B] on the first 5 ... 40 views of one capture with added corner noise."""
    subsets = [n for n in SUBSETS if n <= args.poses]
    t0 = time.time()
    config = CaptureConfig(n_poses=args.poses, seed=args.seed)
    cap = simulate(config, progress=False)
    board, P = config.board, config.board.object_points()
    detected = detect_all(cap, config)
    truth = cap.T_base_camera
    render_sigma = corner_noise(np.stack(detected), true_corners(cap, P))
    sigma = float(np.hypot(render_sigma, args.noise))
    rng = np.random.default_rng(0)
    A: dict[int, dict[str, list[tuple[float, float]]]] = {n: {} for n in subsets}
    B: dict[int, dict[str, list[tuple[float, float]]]] = {n: {} for n in subsets}
    for _ in range(args.trials):
        noisy = [c + rng.normal(0.0, args.noise, c.shape) for c in detected]
        for n in subsets:
            views, g = noisy[:n], cap.T_base_gripper[:n]
            for key, val in run_subset(views, g, P, cap.K, np.zeros(5), truth, False).items():
                A[n].setdefault(key, []).append(val)
            _, K, dist, _, _, _ = calibrate_views(views, board, (640, 480), "k1k2p1p2")
            for key, val in run_subset(views, g, P, K, dist, truth, True).items():
                B[n].setdefault(key, []).append(val)
    floor_a = {n: floors(cap, n, P, sigma, args.floor_draws, FLOORS_A) for n in subsets}
    floor_b = {n: floors(cap, n, P, sigma, args.floor_draws, FLOORS_B) for n in subsets}

    s = cap.stats
    lines = [
        f"calibration bench: {args.poses} rendered poses (seed {args.seed}, {board.describe()}), "
        f"pairwise rotation median {s['median_rotation_deg']:.0f} deg, axis spread {s['axis_spread']:.2f}; "
        f"render+detector corner error {render_sigma:.3f} px per coordinate (RMS against the true projections); "
        f"+ {args.noise} px noise = {sigma:.3f} px; methods: mean of {args.trials} noise draws; "
        f"floors: median of {args.floor_draws}; {time.time() - t0:.0f} s"
    ]
    cols = [*ALL_METHODS, "chosen", "refined", "bundle"]
    lines += table("[A] true intrinsics (hand-eye alone)", A, floor_a, cols)
    lines += table("[B] intrinsics calibrated from the same views", B, floor_b, [*cols, "refined+K", "bundle+K"])
    if 20 in subsets:
        for name, cells, col in (
            ("[A] refined  ", A, "refined"),
            ("[A] bundle   ", A, "bundle"),
            ("[B] refined+K", B, "refined+K"),
            ("[B] bundle+K ", B, "bundle+K"),
        ):
            rot = float(np.mean([v[0] for v in cells[20][col]]))
            trans = float(np.mean([v[1] for v in cells[20][col]]))
            fl = floor_a[20]["floor"] if name.startswith("[A]") else floor_b[20]["floor0"]
            lines.append(
                f"target at 20 poses (<= {TARGET_DEG} deg, <= {TARGET_MM} mm): {name}: {rot:.4f} deg, {trans:.3f} mm "
                f"{verdict(rot, trans)}  (floor {fl[0]:.4f} deg, {fl[1]:.3f} mm)"
            )
    return lines


def part_two(args: argparse.Namespace, seeds: list[int]) -> list[str]:
    """The CLI's case: 20-pose captures, corners as detected, K from the same views."""
    t0 = time.time()
    rows = []
    for seed in seeds:
        config = CaptureConfig(n_poses=args.seed_poses, seed=seed)
        cap = simulate(config, progress=False)
        P = config.board.object_points()
        detected = detect_all(cap, config)
        sigma = corner_noise(np.stack(detected), true_corners(cap, P))
        _, K, dist, _, _, _ = calibrate_views(detected, config.board, (640, 480), "k1k2p1p2")
        res = run_subset(detected, cap.T_base_gripper, P, K, dist, cap.T_base_camera, True)
        fl = floors(cap, args.seed_poses, P, sigma, args.floor_draws, FLOORS_B)
        rows.append((seed, sigma, res["refined+K"], res["bundle+K"], fl["floor4"], fl["floor0"]))
    n = args.seed_poses
    lines = [
        f"[C] the CLI's case: {n} rendered poses per seed, corners as detected, K calibrated from the same views "
        f"(methods: one run; floors: median of {args.floor_draws} draws); {time.time() - t0:.0f} s",
        f"  {'seed':>6} {'noise px':>8}   {'refined+K':>17}   {'bundle+K':>17}   {'floor4':>17}   {'floor0':>17}",
    ]
    fmt = lambda e: f"{e[1]:6.3f} mm {e[0]:.4f} deg"  # noqa: E731
    for seed, sigma, *cells in rows:
        lines.append(f"  {seed:>6} {sigma:8.3f}   " + "   ".join(fmt(c) for c in cells))
    means = [tuple(np.mean([r[k][j] for r in rows]) for j in range(2)) for k in range(2, 6)]
    lines.append(f"  {'mean':>6} {np.mean([r[1] for r in rows]):8.3f}   " + "   ".join(fmt(c) for c in means))
    worst = [tuple(np.max([r[k][j] for r in rows]) for j in range(2)) for k in (2, 3)]
    for name, w in zip(("refined+K", "bundle+K"), worst):
        lines.append(
            f"target at {n} poses (<= {TARGET_DEG} deg, <= {TARGET_MM} mm), worst seed: {name}: "
            f"{w[0]:.4f} deg, {w[1]:.3f} mm  {verdict(*w)}"
        )
    return lines


def bench(args: argparse.Namespace) -> int:
    for line in part_one(args):
        print(line, flush=True)
    if args.seeds:
        for line in part_two(args, args.seeds):
            print(line, flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="bench/calibration.py", description=__doc__.splitlines()[0])
    p.add_argument(
        "--poses", type=int_in(SUBSETS[0]), default=40, help=f"rendered poses of part 1, >= {SUBSETS[0]} (default 40)"
    )
    p.add_argument("--seed", type=nonnegative_int, default=7, help="capture seed of part 1 (default 7)")
    p.add_argument("--trials", type=positive_int, default=5, help="noise draws averaged per cell (default 5)")
    p.add_argument(
        "--noise", type=nonnegative_float, default=0.2, help="added corner noise, px per coordinate (default 0.2)"
    )
    p.add_argument(
        "--floor-draws", type=positive_int, default=50, help="Monte Carlo draws per noise floor (default 50)"
    )
    p.add_argument(
        "--seeds",
        type=int_list(0, allow_empty=True),
        default=[31337, 1, 2, 3, 4],
        help="capture seeds of part 2, comma-separated ('' skips it; default 31337,1,2,3,4)",
    )
    p.add_argument(
        "--seed-poses", type=int_in(3), default=20, help="rendered poses per capture of part 2, >= 3 (default 20)"
    )
    return run(p.prog, bench, p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
