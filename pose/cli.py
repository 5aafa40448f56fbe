"""``python -m pose estimate`` and ``python -m pose eval``.

estimate
    poses of every detection of a split, written to a JSON file: per detection
    ``image_id``, ``category_id``, ``score``, ``bbox`` (COCO [x, y, w, h]),
    ``T_base_object``, position, yaw, uncertainty and, for methods with a yaw, the grasp
    and approach TCP poses; skipped detections with their reasons.
eval
    the error table against the labels for one or more datasets (e.g. the same scenes
    with the depth-noise model on and off), written as JSON as well.

Boxes come from ``--weights W`` (the detector) or ``--gt-boxes`` (the labels); the
camera pose from ``--handeye FILE`` (``calibration.load_handeye``; it describes the
fixed workstation camera, so only images of that camera are used) or ``--gt-camera``
(each image's labelled ``T_world_camera``).  Bad input: one line on stderr, exit 2; a bug: its
traceback, exit 1 (:mod:`common.cli`).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from common.cli import Parser, positive_int, run
from common.files import check_writable, write_json_atomic
from dataset import Split, read_split
from pose.config import RobustConfig, SupportConfig
from pose.errors import PoseError
from pose.estimate import METHODS
from pose.evaluate import Tally, format_table, match_boxes, summarize
from pose.grasp import approach_pose, grasp_pose
from pose.pipeline import FrameResult, load_detector, run_split

FORMAT_VERSION = 1


def _camera(args: argparse.Namespace, split: Split) -> tuple[np.ndarray | None, Split, str]:
    """The calibration to use (None: labels) and the frames it applies to."""
    if args.gt_camera:
        return None, split, "labels (T_world_camera)"
    from calibration import load_handeye

    T = load_handeye(args.handeye)
    frames = tuple(f for f in split.images if f.view == "workstation")
    if not frames:
        raise PoseError(f"--handeye calibrates the workstation camera, but {split.root} has no workstation-view image")
    return T, dataclasses.replace(split, images=frames), str(args.handeye)


def pose_split(root: Path, name: str) -> Split:
    """A split with what pose estimation and its evaluation need: images, cameras, depth and 6-D truth."""
    split = read_split(root, name)
    if not split.images:
        raise PoseError(f"split {name!r} of {root} has no images")
    for im in split.images:
        im.require_camera()
        for a in im.annotations:
            a.require_pose()
    return split


def _config(args: argparse.Namespace) -> RobustConfig:
    return RobustConfig(support=SupportConfig(table=args.table))


def _pictures(folder: Path, results: list[FrameResult], method: str) -> list[Path]:
    """PNG overlays and one rerun recording of the given frames for ``method``."""
    from pose.pictures import Recording, draw_overlay, write_overlay

    out = []
    rec = Recording(folder / "poses.rrd")
    for fr in results:
        poses, _ = fr.results[method]
        truths = fr.frame.annotations
        matches: dict[int, int] = {}
        if truths:
            idx = match_boxes(
                np.array([d.bbox_xyxy for d in fr.detections]).reshape(-1, 4),
                np.array([d.score for d in fr.detections]),
                np.array([g.bbox_xyxy for g in truths]).reshape(-1, 4),
            )
            matches = {i: j for i, j in enumerate(idx) if j >= 0}
        rgb, cam = fr.frame.rgb(), fr.frame.require_camera()
        img = draw_overlay(rgb, cam.K, fr.T_base_camera, fr.detections, poses, truths, matches)
        out.append(write_overlay(folder / f"{fr.frame.image_id:06d}_{method}.png", img))
        rec.log_image(rgb, cam.depth().astype(np.float64), cam.K, fr.T_base_camera, poses, truths)
    out.append(rec.close())
    return out


def cmd_estimate(args: argparse.Namespace) -> int:
    out = check_writable(args.out, args.overwrite, "--out", file=True)
    if args.pictures is not None:
        check_writable(args.pictures, args.overwrite, "--pictures")
    split = pose_split(args.data, args.split)
    T, split, camera = _camera(args, split)
    detector = load_detector(args.weights) if args.weights else None
    poses_out: list[dict[str, Any]] = []
    skipped_out: list[dict[str, Any]] = []
    keep: list[FrameResult] = []
    runner = run_split(split, [args.method], detector, T, _config(args), args.limit)
    total = len(split) if args.limit is None else min(args.limit, len(split))
    for fr in tqdm(runner, total=total, desc="pose estimate", unit="img", disable=not args.progress):
        poses, skipped = fr.results[args.method]
        for p in poses:
            d = p.to_dict()
            x1, y1, x2, y2 = (float(v) for v in p.bbox_xyxy)
            d.update(
                {"image_id": fr.frame.image_id, "detection": p.detection_index, "bbox": [x1, y1, x2 - x1, y2 - y1]}
            )
            d["bbox_xyxy"] = [x1, y1, x2, y2]
            if p.has_yaw:
                d["T_base_tcp_grasp"] = grasp_pose(p).tolist()
                d["T_base_tcp_approach"] = approach_pose(p).tolist()
            poses_out.append(d)
        for s in skipped:
            b = fr.detections[s.detection_index].bbox_xyxy
            skipped_out.append(
                {"image_id": fr.frame.image_id, "detection": s.detection_index, "bbox_xyxy": [float(v) for v in b],
                 "reason": s.reason}
            )  # fmt: skip
        if args.pictures is not None and len(keep) < args.pictures_n:
            keep.append(fr)
    write_json_atomic(
        out,
        {
            "format_version": FORMAT_VERSION,
            "method": args.method,
            "data": str(args.data),
            "split": args.split,
            "depth_noise": split.depth_noise,
            "boxes": str(args.weights) if args.weights else "ground truth",
            "camera": camera,
            "frames": "base (= world), metres; T_base_object maps clamp-frame points into the base frame",
            "images": total,
            "poses": poses_out,
            "skipped": skipped_out,
        },
        indent=1,
    )
    print(f"pose: {len(poses_out)} poses, {len(skipped_out)} skipped detections from {total} images -> {out}")
    if keep:
        files = _pictures(args.pictures, keep, args.method)
        print(f"pose: wrote {len(files)} pictures to {args.pictures} (open the recording with: rerun {files[-1]})")
    return 0


def evaluate_datasets(
    datasets: Sequence[Path],
    split_name: str,
    methods: Sequence[str],
    boxes: Sequence[str],
    weights: Path | None,
    config: RobustConfig,
    limit: int | None = None,
    progress: bool = True,
    camera_args: argparse.Namespace | None = None,
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], list[FrameResult]]]:
    """Error rows (noise x boxes x method) over the datasets, and the frame results kept for pictures."""
    detector = load_detector(weights) if "detector" in boxes and weights is not None else None
    rows: list[dict[str, Any]] = []
    kept: dict[tuple[str, str], list[FrameResult]] = {}
    for data in datasets:
        split = pose_split(data, split_name)
        T = None
        if camera_args is not None:
            T, split, _ = _camera(camera_args, split)
        for source in boxes:
            tallies = {m: Tally() for m in methods}
            spent = dict.fromkeys(methods, 0.0)
            n = len(split) if limit is None else min(limit, len(split))
            runner = run_split(split, methods, detector if source == "detector" else None, T, config, limit)
            t0 = time.perf_counter()
            frames: list[FrameResult] = []
            desc = f"pose eval {Path(data).name} {source}"
            for fr in tqdm(runner, total=n, desc=desc, unit="img", disable=not progress):
                truth_boxes = np.array([g.bbox_xyxy for g in fr.frame.annotations]).reshape(-1, 4)
                if source == "truth":
                    idx = list(range(len(fr.detections)))
                else:
                    idx = match_boxes(
                        np.array([d.bbox_xyxy for d in fr.detections]).reshape(-1, 4),
                        np.array([d.score for d in fr.detections]),
                        truth_boxes,
                    )
                for m in methods:
                    spent[m] += fr.seconds.get(m, 0.0)
                    tl = tallies[m]
                    tl.truths += len(fr.frame.annotations)
                    tl.detections += len(fr.detections)
                    tl.unmatched += sum(1 for j in idx if j < 0)
                    poses, skipped = fr.results[m]
                    for p in poses:
                        j = idx[p.detection_index]
                        if j >= 0:
                            tl.add(p, fr.frame.annotations[j])
                    for s in skipped:
                        tl.skip(s)
                if len(frames) < 4:
                    frames.append(fr)
            seconds = time.perf_counter() - t0
            kept[(str(data), source)] = frames
            for m in methods:
                rows.append(
                    {
                        "data": str(data),
                        "noise": split.depth_noise,
                        "seed": split.seed,
                        "boxes": source,
                        "method": m,
                        "images": n,
                        "seconds_all_methods": seconds,
                        "ms_per_detection": 1000.0 * spent[m] / max(tallies[m].detections, 1),
                        **summarize(tallies[m]),
                    }
                )
    return rows, kept


def cmd_eval(args: argparse.Namespace) -> int:
    out = check_writable(args.json, args.overwrite, "--json", file=True)
    if args.pictures is not None:
        check_writable(args.pictures, args.overwrite, "--pictures")
    methods = list(METHODS) if args.method == "all" else [args.method]
    boxes = (["truth"] if args.gt_boxes or not args.weights else []) + (["detector"] if args.weights else [])
    cam = None if args.gt_camera else args
    rows, kept = evaluate_datasets(
        args.data, args.split, methods, boxes, args.weights, _config(args), args.limit, args.progress, cam
    )
    print(format_table(rows))
    write_json_atomic(
        out,
        {
            "format_version": FORMAT_VERSION,
            "split": args.split,
            "camera": "labels (T_world_camera)" if args.gt_camera else str(args.handeye),
            "weights": str(args.weights) if args.weights else None,
            "rows": rows,
        },
        indent=1,
    )
    print(f"pose: wrote {out}")
    if args.pictures is not None:
        n = 0
        for (data, source), frames in kept.items():
            sub = args.pictures / f"{Path(data).name}_{source}"
            sub.mkdir(parents=True, exist_ok=True)
            for m in methods:
                n += len(_pictures(sub / m, frames, m))
        print(f"pose: wrote {n} pictures under {args.pictures}")
    return 0


def build_parser() -> Parser:
    p = Parser(prog="python -m pose", description="Clamp poses from detections and depth.")
    sub = p.add_subparsers(dest="command", required=True)

    def common(s: argparse.ArgumentParser) -> None:
        s.add_argument("--split", default="test", help="dataset split (default test)")
        s.add_argument("--weights", type=Path, default=None, help="detector weights: boxes from the detector")
        s.add_argument("--gt-boxes", action="store_true", help="boxes from the labels")
        cam = s.add_mutually_exclusive_group(required=True)
        cam.add_argument("--handeye", type=Path, help="handeye.json from `python -m calibration handeye`")
        cam.add_argument("--gt-camera", action="store_true", help="each image's labelled T_world_camera")
        s.add_argument(
            "--table", choices=["known", "ransac"], default="known", help="support surfaces: workcell or RANSAC"
        )
        s.add_argument("--limit", type=positive_int, default=None, help="only the first N images")
        s.add_argument("--pictures", type=Path, default=None, help="folder for PNG overlays and a rerun recording")
        s.add_argument("--overwrite", action="store_true", help="replace existing output")
        s.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")

    e = sub.add_parser("estimate", help="poses of every detection of a split -> JSON")
    e.add_argument("--data", type=Path, required=True, help="dataset folder (datagen output)")
    e.add_argument("--method", choices=METHODS, default="robust")
    e.add_argument("--out", type=Path, required=True, help="poses JSON file")
    e.add_argument("--pictures-n", type=positive_int, default=8, help="images drawn with --pictures")
    common(e)

    v = sub.add_parser("eval", help="error table against the labels -> stdout and JSON")
    v.add_argument("--data", type=Path, action="append", required=True, help="dataset folder; repeat for several")
    v.add_argument("--method", choices=[*METHODS, "all"], default="all")
    v.add_argument("--json", type=Path, default=Path("pose_eval.json"), help="numbers as JSON (default pose_eval.json)")
    common(v)
    return p


def run_command(args: argparse.Namespace) -> int:
    """The command ``args`` name (``estimate`` needs exactly one source of boxes)."""
    if args.command == "estimate":
        if args.weights and args.gt_boxes:
            raise PoseError("give either --weights (detector boxes) or --gt-boxes (labelled boxes), not both")
        if not args.weights and not args.gt_boxes:
            raise PoseError("give --weights W (detector boxes) or --gt-boxes (labelled boxes)")
        return cmd_estimate(args)
    return cmd_eval(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (see common.cli: 2 bad input, 1 a bug, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return run(f"{parser.prog} {args.command}", run_command, args)


if __name__ == "__main__":
    raise SystemExit(main())
