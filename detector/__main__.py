"""Command line: ``python -m detector {train, eval, predict, export} ...`` (``--help`` on each).

    python -m detector train --data data/clamps --out runs/NAME [--epochs 60 --imgsz 640x480 --batch B
                             --workers 2 --seed 0 --threads N --device cuda --set section.field=value ...]
    python -m detector train --data data/clamps --out runs/NAME --resume      # after a kill or Ctrl-C
    torchrun --nproc_per_node 4 -m detector train ...                           # DDP, same arguments
    python -m detector eval --weights runs/NAME/best.pt --data DIR --split test [--json m.json --plots DIR]
    python -m detector predict --weights W --data DIR --split test --out preds.json   # COCO results
    python -m detector predict --weights W a.png b.jpg [--out dets.json] [--draw DIR] [--conf 0.25]
    python -m detector export --weights W --out model.onnx [--imgsz 640x480 --opset 18]

A run folder holds ``last.pt`` (resumable), ``best.pt`` (inference weights,
class list and configs, a few MB), ``metrics.csv``, ``curves.png`` and
``args.json``.  Errors in the input (files, arguments, weights) print one
line and exit with status 2; an internal error prints its traceback and exits
with status 1 (:mod:`common.cli`).  Outputs are written atomically and never
replace an existing file without ``--overwrite`` (``train --resume``
continues its own run folder).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from common.cli import Parser, fraction, image_size, int_in, nonnegative_int, positive_int, run
from common.files import check_writable
from detector.config import (
    SECTIONS,
    DetectorError,
    parse_set_options,
    parse_value,
    with_overrides,
)

log = logging.getLogger("detector")


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        prefix = "detector: warning: " if record.levelno >= logging.WARNING else "detector: "
        return prefix + record.getMessage()


def setup_logging() -> None:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter())
    log.handlers[:] = [handler]
    log.setLevel(logging.INFO)
    log.propagate = False


IMGSZ = image_size(32, 4096)
"""--imgsz: WIDTHxHEIGHT or SIZE; the network also needs multiples of 32 (detector.model.check_input_size)."""
OPSET = int_in(7, 23)
"""--opset: the opsets torch.onnx names (torch.onnx._constants.ONNX_MIN_OPSET .. ONNX_MAX_OPSET)."""


def build_parser() -> Parser:
    p = Parser(prog="python -m detector", description="Compact YOLO-style clamp detector.")
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train a model (or --resume one)")
    t.add_argument("--data", required=True, type=Path, help="data set folder (datagen output)")
    t.add_argument("--out", required=True, type=Path, help="run folder, e.g. runs/NAME")
    t.add_argument("--epochs", type=positive_int, help="default 60")
    t.add_argument("--imgsz", type=IMGSZ, help="network input WIDTHxHEIGHT or SIZE (square); default 640x480")
    t.add_argument(
        "--batch",
        type=positive_int,
        help="global batch size; default 16, or 8 or 4 where 16 would make fewer than 1000 optimiser steps",
    )
    t.add_argument(
        "--workers",
        type=nonnegative_int,
        help="data loader processes, 0: in this process; default 2 (results do not depend on it)",
    )
    t.add_argument("--seed", type=nonnegative_int, help="default 0")
    t.add_argument("--threads", type=nonnegative_int, help="torch CPU threads, 0: all cores; default all cores")
    t.add_argument("--device", help="cpu, cuda or cuda:N; default CUDA when present")
    t.add_argument("--train-split", default="train")
    t.add_argument("--val-split", default="val")
    t.add_argument("--resume", action="store_true", help="continue the run in --out where it stopped")
    t.add_argument("--overwrite", action="store_true", help="start again in a folder that holds a run")
    t.add_argument("--no-progress", action="store_true", help="no progress bars")
    t.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.FIELD=VALUE",
        help=f"override any config field; sections: {', '.join(SECTIONS)} (see detector/config.py)",
    )

    e = sub.add_parser("eval", help="COCO evaluation of weights on a split")
    e.add_argument("--weights", required=True, type=Path)
    e.add_argument("--data", required=True, type=Path)
    e.add_argument("--split", default="test")
    e.add_argument("--json", type=Path, help="write the metrics (COCO stats, per-class AP, confusion) here")
    e.add_argument("--plots", type=Path, default=Path("runs/eval"), help="folder for the confusion PNG (runs/eval)")
    e.add_argument("--batch", type=positive_int, default=8)
    e.add_argument("--workers", type=nonnegative_int, default=0, help="data loader processes, 0: in this process")
    e.add_argument("--device")
    e.add_argument("--overwrite", action="store_true")
    e.add_argument("--no-progress", action="store_true")

    r = sub.add_parser("predict", help="detections for a split (COCO results JSON) or for image files")
    r.add_argument("--weights", required=True, type=Path)
    r.add_argument("images", nargs="*", type=Path, help="image files (instead of --data)")
    r.add_argument("--data", type=Path, help="data set folder: predict a whole --split")
    r.add_argument("--split", default="test")
    r.add_argument("--out", type=Path, help="JSON output; required with --data, else detections are printed")
    r.add_argument("--draw", type=Path, help="folder for copies of the images with boxes drawn")
    r.add_argument("--conf", type=fraction, help="score threshold; default 0.001 with --data (for AP), else 0.25")
    r.add_argument("--iou", type=fraction, help="NMS IoU threshold; default from the weights (0.6)")
    r.add_argument("--batch", type=positive_int, default=8)
    r.add_argument("--workers", type=nonnegative_int, default=0, help="data loader processes, 0: in this process")
    r.add_argument("--device")
    r.add_argument("--overwrite", action="store_true")
    r.add_argument("--no-progress", action="store_true")

    x = sub.add_parser("export", help="ONNX export, checked with onnxruntime")
    x.add_argument("--weights", required=True, type=Path)
    x.add_argument("--out", required=True, type=Path)
    x.add_argument("--imgsz", type=IMGSZ, help="input WIDTHxHEIGHT; default the training size")
    x.add_argument("--opset", type=OPSET, default=18)
    x.add_argument("--overwrite", action="store_true")
    return p


def cmd_train(a: argparse.Namespace) -> int:
    from dataset import read_split
    from detector.train import Configs, run_training

    explicit: dict[str, dict[str, Any]] = {}
    for section, values in parse_set_options(a.set).items():
        kind = SECTIONS[section]
        defaults = kind()
        explicit[section] = {}
        for name, text in values.items():
            with_overrides(defaults, {name: text})  # checks the field name and value
            explicit[section][name] = parse_value(text, getattr(defaults, name))
    flags = {"epochs": a.epochs, "batch": a.batch, "workers": a.workers, "seed": a.seed, "threads": a.threads}
    if a.imgsz is not None:
        flags["imgsz"] = a.imgsz
    for name, value in flags.items():
        if value is not None:
            explicit.setdefault("train", {})[name] = value
    if a.resume and a.overwrite:
        raise DetectorError("--resume and --overwrite exclude each other")
    sections = {s: SECTIONS[s](**explicit.get(s, {})) for s in SECTIONS}
    result = run_training(
        read_split(a.data, a.train_split),
        read_split(a.data, a.val_split),
        a.out,
        Configs(**sections),
        explicit,
        resume=a.resume,
        overwrite=a.overwrite,
        device=a.device,
        progress=not a.no_progress,
    )
    if not result["stopped"] and result["main"]:
        best = result["best"]
        log.info(
            "done: best val AP %.4f AP50 %.4f (epoch %s) -> %s",
            best.get("AP", -1),
            best.get("AP50", -1),
            best.get("epoch", "?"),
            a.out / "best.pt",
        )
    return 0


def cmd_eval(a: argparse.Namespace) -> int:
    from common.files import write_text_atomic
    from dataset import read_split
    from detector.data import check_same_categories
    from detector.evaluate import evaluate_split, format_metrics, plot_confusion
    from detector.inference import Detector

    png = a.plots / f"{a.weights.stem}_{a.split}_confusion.png"
    if a.json:
        check_writable(a.json, a.overwrite, "--json", file=True)
    check_writable(png, a.overwrite, "confusion plot (--plots)", file=True)
    det = Detector.load(a.weights, a.device)
    split = read_split(a.data, a.split)
    check_same_categories(det.categories, split.categories, f"weights {a.weights}", f"{split.ann_path}")
    metrics, _, cm = evaluate_split(det, split, a.batch, a.workers, not a.no_progress)
    metrics["weights"], metrics["data"], metrics["split"] = str(a.weights), str(a.data), a.split
    print(format_metrics(metrics))
    names = [c.name for c in split.categories]
    print(f"confusion at IoU 0.5, score >= {det.post.conf} (rows true, columns predicted; last = background):")
    for name, row in zip([*names, "background"], cm.tolist()):
        print(f"  {name:<16} {' '.join(f'{v:6d}' for v in row)}")
    if a.json:
        write_text_atomic(a.json, json.dumps(metrics, indent=2) + "\n")
    plot_confusion(cm, names, png, f"{a.split}: confusion at IoU 0.5, score >= {det.post.conf}")
    log.info("confusion matrix -> %s", png)
    return 0


def cmd_predict(a: argparse.Namespace) -> int:
    from common.files import write_text_atomic
    from common.images import UnreadableImage, read_rgb
    from dataset import read_split
    from detector.data import check_same_categories
    from detector.evaluate import coco_results, predict_records
    from detector.inference import Detector

    if bool(a.data) == bool(a.images):
        raise DetectorError("give either --data DIR (a split) or image files, not both or neither")
    if a.data and not a.out:
        raise DetectorError("--out FILE is required with --data (COCO results JSON)")
    if a.out:
        check_writable(a.out, a.overwrite, "--out", file=True)
    det = Detector.load(a.weights, a.device)
    if a.iou is not None:
        det.post = dataclasses.replace(det.post, iou=a.iou)
    if a.data:
        split = read_split(a.data, a.split)
        check_same_categories(det.categories, split.categories, f"weights {a.weights}", f"{split.ann_path}")
        conf = det.post.eval_conf if a.conf is None else a.conf
        dets, unread = predict_records(det, split.images, conf, a.batch, a.workers, not a.no_progress)
        results = coco_results(dets, split.category_ids)
        write_text_atomic(a.out, json.dumps(results) + "\n")
        n_skip = len(unread) + len(split.missing)
        log.info(
            "%d detections on %d images -> %s%s", len(results), len(dets), a.out, f" ({n_skip} skipped)" * bool(n_skip)
        )
        if a.draw:
            log.warning("--draw is only used with image files")
        return 0
    conf = det.post.conf if a.conf is None else a.conf
    names = {c.id: c.name for c in det.categories}
    if a.draw:
        for path in a.images:
            check_writable(a.draw / f"{path.stem}.png", a.overwrite, "--draw", file=True)
    out: list[dict[str, Any]] = []
    skipped = 0
    for path in a.images:
        try:
            image = read_rgb(path)
        except UnreadableImage:
            log.warning("skipped %s: missing, unreadable or not an image", path)
            skipped += 1
            continue
        found = det.detect(image, conf)
        out.append(
            {
                "file": str(path),
                "width": image.shape[1],
                "height": image.shape[0],
                "detections": [
                    {
                        "bbox_xyxy": [round(float(v), 2) for v in box],
                        "score": round(score, 5),
                        "category_id": cid,
                        "category": names[cid],
                    }
                    for box, score, cid in found
                ],
            }
        )
        if not a.out:
            for d in out[-1]["detections"]:
                x1, y1, x2, y2 = d["bbox_xyxy"]
                box = f"{x1:.1f} {y1:.1f} {x2:.1f} {y2:.1f}"
                print(f"{path}\t{box}\t{d['score']:.3f}\t{d['category_id']}\t{d['category']}")
        if a.draw:
            draw_detections(image, found, names, a.draw / f"{path.stem}.png")
    if a.out:
        write_text_atomic(a.out, json.dumps(out, indent=2) + "\n")
    if skipped:
        log.warning("%d of %d images skipped", skipped, len(a.images))
    if not out:
        raise DetectorError("none of the given images could be read")
    return 0


def draw_detections(image: Any, found: list[Any], names: dict[int, str], path: Path) -> None:
    """Write ``image`` with its detections drawn (colour per category) as a PNG, atomically."""
    import cv2

    from common.files import write_bytes_atomic

    colours = [(0, 200, 0), (230, 40, 40), (40, 120, 255), (230, 200, 0)]
    canvas = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ids = sorted(names)
    for box, score, cid in found:
        c = colours[ids.index(cid) % len(colours)]
        x1, y1, x2, y2 = (int(round(float(v))) for v in box)
        cv2.rectangle(canvas, (x1, y1), (x2, y2), c[::-1], 1)
        cv2.putText(canvas, f"{names[cid]} {score:.2f}", (x1, max(y1 - 3, 8)), 0, 0.35, c[::-1], 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", canvas)
    if not ok:
        raise DetectorError(f"could not encode {path}")
    write_bytes_atomic(path, png.tobytes())


def cmd_export(a: argparse.Namespace) -> int:
    from detector.export import export_onnx

    check_writable(a.out, a.overwrite, "--out", file=True)
    imgsz = a.imgsz
    report = export_onnx(a.weights, a.out, imgsz, a.opset)
    log.info(
        "wrote %s (%d bytes, input uint8 Bx%dx%dx3); onnxruntime vs PyTorch max abs diff: boxes %.2e (%.2e px), "
        "scores %.2e",
        a.out,
        report["bytes"],
        report["imgsz"][1],
        report["imgsz"][0],
        report["max_abs_diff_boxes"],
        report["max_abs_diff_boxes_px"],
        report["max_abs_diff_scores"],
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (see common.cli: 2 bad input, 1 a bug, 130 interrupted)."""
    setup_logging()
    parser = build_parser()
    args = parser.parse_args(argv)
    commands = {"train": cmd_train, "eval": cmd_eval, "predict": cmd_predict, "export": cmd_export}
    return run(f"{parser.prog} {args.command}", commands[args.command], args)


if __name__ == "__main__":
    raise SystemExit(main())
