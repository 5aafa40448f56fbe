"""Benchmark of pose estimation: the error table on a held-out test split.

    .venv/bin/python bench/pose.py [--seed 101 --scenes 30 --views 4 --weights detector/weights/best.pt]

The test split is rendered with a seed that no development data uses (0: the
detector's training set data/clamps; 57: the pose development set; 11: the pose
tests), once with the Kinect-like depth-noise model and once without (the same
scenes: labels and colour images are identical, only the depth differs), into
data/pose_test_noisy and data/pose_test_clean (generated when missing, reused
otherwise).  For ground-truth boxes and, when the detector's weights exist, for
detector boxes, it prints position error (mean, median, 95th percentile; per axis)
and yaw error of every method (plus the robust method with the table plane found by
RANSAC instead of taken from the workcell model, noise on), and checks the robust method against the targets
with noise on: median position error <= 2 mm, 95th percentile <= 5 mm, median yaw
error <= 3 degrees.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.cli import Parser, nonnegative_int, positive_int, run  # noqa: E402
from common.errors import InputError  # noqa: E402
from datagen.config import GenConfig  # noqa: E402
from datagen.generate import generate  # noqa: E402
from detector.inference import DEFAULT_WEIGHTS  # noqa: E402
from pose.cli import evaluate_datasets  # noqa: E402
from pose.config import RobustConfig, SupportConfig  # noqa: E402
from pose.estimate import METHODS  # noqa: E402
from pose.evaluate import format_table  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEVELOPMENT_SEEDS = (0, 57, 11)
"""Seeds of the data the method was developed and tested on (never benchmarked)."""
TARGETS = {"median": 2.0, "p95": 5.0, "yaw_median": 3.0}
"""Targets with sensor noise on: position median and 95th percentile (mm), yaw median (degrees)."""


def ensure_split(out: Path, seed: int, scenes: int, views: int, noise: str) -> Path:
    """The test split at ``out``, rendered (resumably) if it is not complete yet."""
    cfg = GenConfig(scenes=scenes, views=views, seed=seed, splits=(0.0, 0.0, 1.0), depth_noise=noise)
    meta = generate(cfg, out, workers=1)
    c = meta["counts"]["test"]
    print(f"bench/pose: {out} (seed {seed}, depth noise {noise}): {c['images']} images, {c['annotations']} clamps")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="bench/pose.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=nonnegative_int, default=101)
    p.add_argument("--scenes", type=positive_int, default=30)
    p.add_argument("--views", type=positive_int, default=4)
    p.add_argument("--noisy", type=Path, default=REPO / "data" / "pose_test_noisy")
    p.add_argument("--clean", type=Path, default=REPO / "data" / "pose_test_clean")
    p.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    p.add_argument("--limit", type=positive_int, default=None, help="only the first N images of each split")
    return run(p.prog, bench, p.parse_args(argv))


def bench(a: argparse.Namespace) -> int:
    if a.seed in DEVELOPMENT_SEEDS:
        raise InputError(f"--seed {a.seed} was used for development {DEVELOPMENT_SEEDS}; choose another seed")
    datasets = [
        ensure_split(a.noisy, a.seed, a.scenes, a.views, "kinect"),
        ensure_split(a.clean, a.seed, a.scenes, a.views, "none"),
    ]
    boxes = ["truth"]
    if a.weights.is_file():
        boxes.append("detector")
    else:
        print(
            f"bench/pose: detector weights {a.weights} are missing: no detector-box rows (train: make train-detector)"
        )
    t0 = time.perf_counter()
    rows, _ = evaluate_datasets(datasets, "test", METHODS, boxes, a.weights, RobustConfig(), a.limit)
    # the table height not trusted: the table plane found by RANSAC in each image (noise on)
    ransac = RobustConfig(support=SupportConfig(table="ransac"))
    extra, _ = evaluate_datasets(datasets[:1], "test", ["robust"], boxes, a.weights, ransac, a.limit)
    for r in extra:
        r["method"] = "robust+ransac"
    rows += extra
    print(f"\nbench/pose: {time.perf_counter() - t0:.0f} s for {len(rows)} rows")
    print(format_table(rows))
    print("\nper row: clamps, boxes, boxes matching no clamp, skipped, ms per box; median |e|/std, share within 2 std")
    for r in rows:
        reasons = "; ".join(f"{k}: {v}" for k, v in r["skip_reasons"].items())
        cal = r["std_calibration"]
        std = "" if cal["within_2_std"] is None else f"{cal['median_abs_error_over_std']:.2f} {cal['within_2_std']:.2f}"
        print(
            f"  {r['noise']:<7}{r['boxes']:<10}{r['method']:<15}{r['truths']:>5}{r['detections']:>6}"
            f"{r['unmatched_detections']:>5}{r['skipped']:>5}{r['ms_per_detection']:>7.0f}  {std:<11} {reasons}"
        )
    print(f"\ntargets with noise on (robust): median <= {TARGETS['median']} mm, p95 <= {TARGETS['p95']} mm, "
          f"median yaw <= {TARGETS['yaw_median']} deg")  # fmt: skip
    for r in rows:
        if r["noise"] == "kinect" and r["method"] == "robust":
            pm, yaw = r["position_mm"], r["yaw_deg"]["median"]
            ok = pm["median"] <= TARGETS["median"] and pm["p95"] <= TARGETS["p95"] and yaw <= TARGETS["yaw_median"]
            print(
                f"  {r['boxes']:<9} median {pm['median']:.2f} mm, p95 {pm['p95']:.2f} mm, yaw {yaw:.2f} deg: "
                + ("met" if ok else "NOT met")
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
