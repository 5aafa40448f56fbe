"""Hand-eye accuracy on simulated captures: error of T_base_camera against ground truth.

One capture of 40 rendered poses in the simulated workcell (SAPIEN, the
workstation camera, the Panda holding the chessboard plate); corners are
detected in every image and Gaussian noise of 0.2 px per coordinate is added
to them.  The first 5, 10, 20 and 40 views are then calibrated:

[A] with the true intrinsics (the hand-eye stage alone), and
[B] with intrinsics calibrated by cv2.calibrateCamera from the same noisy views
    (the whole pipeline), where ``refined+K`` also refines fx, fy, cx, cy,
    k1, k2, p1, p2 with the hand-eye chain (``handeye --refine-intrinsics``).

Columns: every OpenCV method, the one the CLI chooses by the lowest consistency
residual, and the joint reprojection refinement started from it.  Each cell
is the mean over ``--trials`` noise draws.  Target at 20 poses: at most
0.05 degrees and 0.5 mm.

Usage: ``.venv/bin/python bench/calibration.py [--poses 40 --seed 7 --trials 5 --noise 0.2]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibration.board_pose import board_pose  # noqa: E402
from calibration.capture import CaptureConfig, simulate  # noqa: E402
from calibration.corners import detect_corners  # noqa: E402
from calibration.handeye import ALL_METHODS, calibrate_hand_eye  # noqa: E402
from calibration.intrinsics import calibrate_views  # noqa: E402
from calibration.refine import RefineConfig, refine_reprojection  # noqa: E402
from geometry.transforms import rotation_error_deg  # noqa: E402

SUBSETS = (5, 10, 20, 40)
SHORT = {"DANIILIDIS": "DANIIL", "RWHE_SHAH": "RW_SHAH", "RWHE_LI": "RW_LI"}


def errors(T: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """Rotation (deg) and translation (mm) error of a T_base_camera."""
    return rotation_error_deg(T[:3, :3], truth[:3, :3]), 1000.0 * float(np.linalg.norm(T[:3, 3] - truth[:3, 3]))


def run_subset(
    corners: list[np.ndarray],
    T_base_gripper: np.ndarray,
    board_points: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    truth: np.ndarray,
    with_intrinsics: bool,
) -> dict[str, tuple[float, float]]:
    """Errors of every method, the chosen one and the refinements for one set of views."""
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
    ref = refine_reprojection(g, obs, board_points, K, dist, sol.T_base_camera, sol.T_gripper_board)
    out["refined"] = errors(ref.T_base_camera, truth)
    if with_intrinsics:
        refk = refine_reprojection(
            g, obs, board_points, K, dist, sol.T_base_camera, sol.T_gripper_board, RefineConfig(intrinsics=True)
        )
        out["refined+K"] = errors(refk.T_base_camera, truth)
    return out


def table(title: str, cells: dict[int, dict[str, list[tuple[float, float]]]], columns: list[str]) -> list[str]:
    """Two blocks (rotation, translation) with one row per subset size."""
    head = f"{'poses':>5} " + " ".join(f"{SHORT.get(c, c):>9}" for c in columns)
    lines = [title]
    for k, unit in ((0, "rotation error, degrees"), (1, "translation error, mm")):
        lines += [f"  {unit}", "  " + head]
        for n, row in cells.items():
            vals = [np.nanmean([v[k] for v in row[c]]) for c in columns]
            lines.append("  " + f"{n:>5} " + " ".join(f"{v:9.3f}" if k else f"{v:9.4f}" for v in vals))
    return lines


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--poses", type=int, default=40, help="rendered poses (default 40)")
    p.add_argument("--seed", type=int, default=7, help="capture seed (default 7)")
    p.add_argument("--trials", type=int, default=5, help="noise draws averaged per cell (default 5)")
    p.add_argument("--noise", type=float, default=0.2, help="corner noise, px per coordinate (default 0.2)")
    args = p.parse_args()
    subsets = [n for n in SUBSETS if n <= args.poses]

    t0 = time.time()
    config = CaptureConfig(n_poses=args.poses, seed=args.seed)
    cap = simulate(config)
    board, P = config.board, config.board.object_points()
    detected = []
    for img in cap.images:
        c = detect_corners(cv2.cvtColor(img, cv2.COLOR_RGB2BGR), board)
        if c is None:
            raise SystemExit("bench: the board was not found in a render; this is a bug")
        detected.append(c)
    truth = cap.T_base_camera
    render_err = np.concatenate([np.linalg.norm(c - u, axis=1) for c, u in zip(detected, _projections(cap, P))])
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

    s = cap.stats
    print(
        f"calibration bench: {args.poses} rendered poses (seed {args.seed}, {board.describe()}), "
        f"pairwise rotation median {s['median_rotation_deg']:.0f} deg, axis spread {s['axis_spread']:.2f}; "
        f"render+detector corner error {render_err.mean():.3f} px mean; "
        f"+ {args.noise} px noise; mean of {args.trials} noise draws; {time.time() - t0:.0f} s"
    )
    cols = [*ALL_METHODS, "chosen", "refined"]
    for line in table("[A] true intrinsics (hand-eye alone)", A, cols):
        print(line)
    for line in table("[B] intrinsics calibrated from the same views", B, [*cols, "refined+K"]):
        print(line)
    if 20 in subsets:
        for name, cells, col in (("[A] refined", A, "refined"), ("[B] refined+K", B, "refined+K")):
            rot = float(np.mean([v[0] for v in cells[20][col]]))
            trans = float(np.mean([v[1] for v in cells[20][col]]))
            ok = "PASS" if rot <= 0.05 and trans <= 0.5 else "MISS"
            print(f"target at 20 poses (<= 0.05 deg, <= 0.5 mm): {name}: {rot:.4f} deg, {trans:.3f} mm  {ok}")
    return 0


def _projections(cap: object, P: np.ndarray) -> list[np.ndarray]:
    from geometry.camera import project
    from geometry.transforms import invert_transform, transform_points

    X, Y, K = cap.T_base_camera, cap.T_gripper_board, cap.K  # type: ignore[attr-defined]
    return [project(transform_points(invert_transform(X) @ T @ Y, P), K) for T in cap.T_base_gripper]  # type: ignore[attr-defined]


if __name__ == "__main__":
    raise SystemExit(main())
