"""Detector figures, all measured in this one run on this machine.

1. model: parameters and FLOPs at 640x480, batch 1 (torch's FlopCounterMode: 2 FLOPs per multiply-add);
2. CPU inference latency at batch 1, 640x480 (median of ``--runs`` after warm-up, the variants
   taking turns): the network alone in PyTorch (BN fused, channels-last) and in onnxruntime (the
   exported graph, uint8 input), and the whole ``Detector.detect`` call (letterbox + network + NMS)
   on real 640x480 images (``--data``, else drawn ones) for the backend ``Detector.load()`` picks
   for ``--weights`` (its ONNX twin when it matches) beside the forced PyTorch backend;
3. training throughput in images/s: optimiser steps (forward, loss with assignment, backward,
   AdamW, EMA) at the default 640x480 and batch, fed by the real data pipeline (mosaic and
   colour augmentation, ``--workers`` loader processes), on ``--train-data`` (default
   ``data/clamps`` when it exists, else a drawn 640x480 set from ``detector.toyset``);
4. accuracy of ``--weights`` on the held-out ``--data`` / ``--split`` (pycocotools AP, AP50,
   AP_small, AR100, per class), when both exist; otherwise it says what is missing.

``--budget small`` runs instead the small-budget comparison of issue 14: 360 training images
(``datagen --scenes 40 --views 10 --seed 4242 --splits 0.9,0.1,0``), 12 epochs with the default
recipe (whose batch for this run is 4, :func:`detector.train.auto_batch`; ``--set section.field=value``
changes it, ``--set train.batch=16`` gives the issue's batch), scored on 60 held-out images of another seed (12 scenes
x 5 views, seed 97); the data sets are rendered when missing and reused after.

Targets (issue 5): AP50 >= 0.95 and AP >= 0.75 on a held-out split rendered with another seed,
inference <= 25 ms per image on 2 cores; issue 14: ``detect`` end to end <= 20 ms median at batch 1 on
2 threads.  The load average is printed because other processes
on a shared machine slow every figure down.

Usage: ``.venv/bin/python bench/detector.py [--weights detector/weights/best.pt]
[--data data/clamps-heldout --split test] [--threads 2] [--runs 50] [--train-data DIR]
[--only model training latency accuracy]`` or ``bench/detector.py --budget small [--set ...]``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import onnxruntime as ort  # noqa: E402
import torch  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from common.cli import Parser, nonnegative_int, positive_int, run  # noqa: E402
from common.images import UnreadableImage  # noqa: E402
from datagen.config import GenConfig  # noqa: E402
from datagen.generate import generate  # noqa: E402
from dataset import Category, DatasetError, read_split  # noqa: E402
from detector.checkpoint import load_checkpoint, make_checkpoint, net_from_checkpoint  # noqa: E402
from detector.config import SECTIONS as CONFIG_SECTIONS  # noqa: E402
from detector.config import (  # noqa: E402
    AugmentConfig,
    LossConfig,
    ModelConfig,
    PostprocessConfig,
    TrainConfig,
    parse_set_options,
    with_overrides,
)
from detector.data import TrainDataset, collate  # noqa: E402
from detector.evaluate import evaluate_split, format_metrics  # noqa: E402
from detector.export import export_onnx  # noqa: E402
from detector.inference import DEFAULT_WEIGHTS, Detector, OnnxNet  # noqa: E402
from detector.loss import DetectionLoss  # noqa: E402
from detector.model import DecodedNet, YoloNet, count_parameters, fuse_batchnorm  # noqa: E402
from detector.toyset import draw_scene, write_toyset  # noqa: E402
from detector.train import AUTO_BATCHES, Configs, ModelEma, param_groups, run_training, with_batch  # noqa: E402

W, H = 640, 480
SECTIONS = ("model", "training", "latency", "accuracy")
SMALL_TRAIN = GenConfig(scenes=40, views=10, seed=4242, splits=(0.9, 0.1, 0.0))
"""The small budget's training data: 360 training and 40 validation images (issue 14)."""
SMALL_TEST = GenConfig(scenes=12, views=5, seed=97, splits=(0.0, 0.0, 1.0))
"""... and its held-out test split: 60 images of another seed."""
SMALL_EPOCHS = 12
"""The small budget's epochs; its batch is the default recipe's choice for 360 images x 12 epochs:
264 steps of 16 images leave the network step-starved (test AP 0.40), the same images and epochs in about the
same time as 540 steps of 8 reach 0.67, as 1080 steps of 4 (what ``auto_batch`` picks) 0.75."""
SMALL_BEFORE = {"AP": 0.406, "AP50": 0.627, "train_s": 732.0}
"""Our figures at this budget when issue 14 was filed (default recipe of that day, 2 cores)."""
SMALL_TARGET = {"AP": 1.25 * SMALL_BEFORE["AP"], "AP50": 0.85}


def network(weights: Path | None) -> tuple[YoloNet, tuple[Category, ...], str]:
    """The shipped network if its weights exist, else a fresh default one (same cost, no accuracy)."""
    if weights is not None and weights.is_file():
        ckpt = load_checkpoint(weights)
        cats = tuple(Category(int(c["id"]), str(c["name"])) for c in ckpt["categories"])
        return net_from_checkpoint(ckpt, str(weights)).eval(), cats, f"weights {weights}"
    torch.manual_seed(0)
    cats = (Category(1, "clamp_on_rail"), Category(2, "clamp_off_rail"))
    return YoloNet(ModelConfig(), 2).eval(), cats, "default architecture, untrained (timing only)"


def bench_model(net: YoloNet) -> None:
    graph = DecodedNet(net, H, W).eval()
    with FlopCounterMode(display=False) as counter, torch.inference_mode():
        graph(torch.rand(1, 3, H, W))
    print(f"parameters              {count_parameters(net):,}")
    print(f"FLOPs at {W}x{H}        {counter.get_total_flops() / 1e9:.2f} G (batch 1, decode included, no NMS)")


def interleaved_ms(
    fns: dict[str, Callable[[int], object]], runs: int, warmup: int = 3
) -> dict[str, tuple[float, float]]:
    """Median and 90th percentile wall time in ms of each ``fn(k)``, the functions taking turns (A B, B A, ...).

    Taking turns spreads the load of other processes over all of them alike, so their ratio means something.
    """
    names = list(fns)
    for k in range(warmup):
        for name in names:
            fns[name](k)
    times: dict[str, list[float]] = {name: [] for name in names}
    for k in range(runs):
        for name in names if k % 2 == 0 else names[::-1]:
            t = time.perf_counter()
            fns[name](k)
            times[name].append((time.perf_counter() - t) * 1e3)
    return {n: (statistics.median(v), float(np.percentile(v, 90))) for n, v in times.items()}


def latency_images(data: Path, split_name: str, count: int = 24) -> tuple[list[np.ndarray], str]:
    """Up to ``count`` 640x480 images of the held-out split (real renders), else drawn scenes."""
    try:
        split = read_split(data, split_name)
        images = [im.rgb() for im in split.images[:count]]
        images = [im for im in images if im.shape[:2] == (H, W)]
        if images:
            return images, f"{len(images)} images of {data} split {split_name}"
    except (DatasetError, UnreadableImage):
        pass
    rng = np.random.default_rng(0)
    return [draw_scene(rng, W, H, (3, 6))[0] for _ in range(count)], f"{count} drawn {W}x{H} scenes"


def bench_latency(
    net: YoloNet,
    cats: tuple[Category, ...],
    runs: int,
    threads: int,
    tmp: Path,
    weights: Path,
    images: list[np.ndarray],
) -> None:
    x = torch.rand(1, 3, H, W)
    state = {k: v.clone() for k, v in net.state_dict().items()}
    torch_net = fuse_batchnorm(_clone(net, state)).to(memory_format=torch.channels_last)
    graph = DecodedNet(torch_net, H, W).eval()
    xc = x.contiguous(memory_format=torch.channels_last)
    ckpt_path = tmp / "bench.pt"
    torch.save(make_checkpoint(net, state, cats, (W, H), PostprocessConfig()), ckpt_path)
    report = export_onnx(ckpt_path, tmp / "bench.onnx")
    sess = OnnxNet(tmp / "bench.onnx", threads).session
    feed = {"images": images[0][None]}  # the graph takes the uint8 canvas (1, H, W, 3) and divides by 255 itself
    with torch.inference_mode():
        net_ms = interleaved_ms({"torch": lambda k: graph(xc), "onnx": lambda k: sess.run(None, feed)}, runs)
    med, p90 = net_ms["torch"]
    print(f"network, PyTorch       {med:6.1f} ms median ({p90:.1f} ms p90), batch 1 {W}x{H}, {threads} threads")
    med, p90 = net_ms["onnx"]
    print(
        f"network, ONNX Runtime {ort.__version__} {med:6.1f} ms median ({p90:.1f} ms p90), {threads} threads "
        f"(export parity: {report['max_abs_diff_boxes']:.1e} boxes, {report['max_abs_diff_scores']:.1e} scores)"
    )
    # end to end as a user calls it: the shipped weights (or these) through Detector.load(), which picks the backend
    source = weights if weights.is_file() else ckpt_path
    picked = Detector.load(source, "cpu")
    forced = Detector.load(source, "cpu", backend="torch")
    e2e = interleaved_ms(
        {
            "picked": lambda k: picked.detect(images[k % len(images)]),
            "torch": lambda k: forced.detect(images[k % len(images)]),
        },
        runs,
    )
    for label, key in ((f"Detector.load() -> {picked.backend}", "picked"), ("backend='torch'", "torch")):
        med, p90 = e2e[key]
        print(f"Detector.detect, {label:<24} {med:6.1f} ms median ({p90:.1f} ms p90), letterbox + network + NMS")
    print(f"  (end to end on {len(images)} images of {source.name}'s input size, taking turns; target <= 20 ms)")


def _clone(net: YoloNet, state: dict[str, torch.Tensor]) -> YoloNet:
    copy = YoloNet(net.config, net.num_classes)
    copy.load_state_dict(state)
    return copy.eval()


def bench_training(train_data: Path | None, workers: int, iters: int, tmp: Path) -> None:
    cfg = TrainConfig(batch=AUTO_BATCHES[0])  # the full recipe's batch
    if train_data is None:
        count = cfg.batch * (iters + 1)
        train_data = write_toyset(tmp / "train640", {"train": count}, size=(W, H), seed=1)
        source = f"drawn {W}x{H} set ({count} images)"
    else:
        source = str(train_data)
    split = read_split(train_data, "train")
    dataset = TrainDataset(split, cfg.imgsz, AugmentConfig(), seed=0)
    dataset.set_epoch(0, mosaic=True)
    n = min(len(dataset), cfg.batch * (iters + 1))
    loader = torch.utils.data.DataLoader(
        torch.utils.data.Subset(dataset, list(range(n))),
        batch_size=cfg.batch,
        num_workers=workers,
        collate_fn=collate,
        drop_last=True,
    )
    torch.manual_seed(0)
    net = YoloNet(ModelConfig(), len(split.categories)).to(memory_format=torch.channels_last).train()
    ema = ModelEma(net, cfg.ema_decay, cfg.ema_tau)
    opt = torch.optim.AdamW(param_groups(net, cfg.weight_decay), lr=cfg.lr, betas=(0.937, 0.999))
    loss_fn = DetectionLoss(LossConfig(), len(split.categories), net.config.reg_max)
    points, stride = net.anchors(cfg.imgsz[1], cfg.imgsz[0])
    done, images, start = 0, 0, 0.0
    for k, batch in enumerate(loader):
        if k == 1:  # the first step pays for allocator and kernel set-up
            start = time.perf_counter()
        x = batch["images"].float().div_(255.0).contiguous(memory_format=torch.channels_last)
        loss, _ = loss_fn(net(x), points, stride, batch["targets"])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        ema.update(net)
        if k >= 1:
            done += 1
            images += x.shape[0]
    elapsed = time.perf_counter() - start
    if done == 0:
        print(f"training throughput: not measured ({source} has fewer than {2 * cfg.batch} images)")
        return
    print(
        f"training throughput     {images / elapsed:.1f} images/s at {cfg.imgsz[0]}x{cfg.imgsz[1]}, batch {cfg.batch}, "
        f"{workers} loader workers, mosaic on ({done} steps on {source})"
    )


def bench_accuracy(weights: Path, data: Path, split_name: str, threads: int) -> None:
    if not weights.is_file():
        print(f"accuracy: not available: {weights} does not exist yet (phase 2: make train-detector ships it)")
        return
    try:
        split = read_split(data, split_name)
    except DatasetError as exc:
        print(f"accuracy: not available: {exc}")
        return
    det = Detector.load(weights, "cpu")
    metrics, _, _ = evaluate_split(det, split, batch=8, workers=0, progress=True)
    print(f"accuracy of {weights} on {data} split {split_name} (pycocotools):")
    print("  " + format_metrics(metrics).replace("\n", "\n  "))
    ok50, ok = metrics["AP50"] >= 0.95, metrics["AP"] >= 0.75
    print(f"  targets: AP50 >= 0.95 {'met' if ok50 else 'NOT met'}, AP >= 0.75 {'met' if ok else 'NOT met'}")


def budget_configs(options: list[str]) -> Configs:
    """The default recipe at the small budget (12 epochs, the batch chosen at the start), with ``--set``
    overrides."""
    parsed = parse_set_options(options)
    defaults = {name: kind() for name, kind in CONFIG_SECTIONS.items()}
    defaults["train"] = TrainConfig(epochs=SMALL_EPOCHS)
    return Configs(**{name: with_overrides(c, parsed.get(name, {})) for name, c in defaults.items()})


def bench_small_budget(options: list[str], threads: int, data: Path, out: Path) -> None:
    """Render the two data sets (when missing), train at the small budget and score on the test split."""
    cfgs = budget_configs(options)
    train_root, test_root = data / "budget-small", data / "budget-small-test"
    generate(SMALL_TRAIN, train_root, workers=2)
    generate(SMALL_TEST, test_root, workers=2)
    cfgs = dataclasses.replace(cfgs, train=dataclasses.replace(cfgs.train, threads=threads))
    train = read_split(train_root, "train")
    cfgs = with_batch(cfgs, len(train.images))
    t0 = time.perf_counter()
    run_training(train, read_split(train_root, "val"), out, cfgs, overwrite=True)
    train_s = time.perf_counter() - t0
    det = Detector.load(out / "best.pt", "cpu", backend="torch")
    metrics, _, _ = evaluate_split(det, read_split(test_root, "test"), batch=8, workers=0, progress=True)
    settings = " ".join(options) or "defaults"
    tc = cfgs.train
    print(f"small budget: {tc.epochs} epochs, batch {tc.batch}, {threads} threads, settings: {settings}")
    print("  " + format_metrics(metrics).replace("\n", "\n  "))
    print(f"  {'':<22}{'AP':>7}{'AP50':>7}{'train s':>9}")
    b = SMALL_BEFORE
    print(f"  {'before (issue 14)':<22}{b['AP']:>7.3f}{b['AP50']:>7.3f}{b['train_s']:>9.0f}")
    print(f"  {'this run':<22}{metrics['AP']:>7.3f}{metrics['AP50']:>7.3f}{train_s:>9.0f}")
    ok = metrics["AP"] >= SMALL_TARGET["AP"] and metrics["AP50"] >= SMALL_TARGET["AP50"]
    print(
        f"  target AP >= {SMALL_TARGET['AP']:.3f} ({metrics['AP'] / SMALL_BEFORE['AP']:.2f}x before) and "
        f"AP50 >= {SMALL_TARGET['AP50']:.2f}: {'met' if ok else 'NOT met'}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="bench/detector.py", description=__doc__.splitlines()[0])
    p.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    p.add_argument("--data", type=Path, default=Path("data/clamps-heldout"), help="held-out data set (another seed)")
    p.add_argument("--split", default="test")
    p.add_argument(
        "--threads", type=positive_int, default=2, help="CPU threads for inference and training (2 = the target)"
    )
    p.add_argument("--runs", type=positive_int, default=50, help="timed runs per latency figure (50)")
    p.add_argument(
        "--train-data",
        type=Path,
        help="data set for the throughput figure (default: data/clamps if present, else drawn)",
    )
    p.add_argument(
        "--workers", type=nonnegative_int, default=TrainConfig().workers, help="loader processes, 0: in this one"
    )
    p.add_argument("--train-iters", type=positive_int, default=6, help="timed optimiser steps (6)")
    p.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS), help="sections to run (default: all)")
    p.add_argument("--budget", choices=("small",), help="instead: train and score at the small budget of issue 14")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE", help="with --budget")
    p.add_argument("--budget-data", type=Path, default=Path("data"), help="folder of the --budget data sets (data)")
    p.add_argument("--budget-out", type=Path, default=Path("runs/budget-small"), help="--budget run folder")
    return run(p.prog, bench, p.parse_args(argv))


def bench(a: argparse.Namespace) -> int:
    if a.train_data is None and (Path("data/clamps") / "annotations" / "train.json").is_file():
        a.train_data = Path("data/clamps")
    torch.set_num_threads(a.threads)
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine                 {cpu}, {os.cpu_count()} cores, load average {load:.2f} at start")
    print(f"software                torch {torch.__version__}, onnxruntime {ort.__version__}, numpy {np.__version__}")
    if a.budget == "small":
        bench_small_budget(list(a.set), a.threads, a.budget_data, a.budget_out)
        return 0
    net, cats, what = network(a.weights)
    print(f"network                 {what}")
    if "model" in a.only:
        bench_model(net)
    with tempfile.TemporaryDirectory() as tmp:
        # training first: its loader workers are forked, which is unsafe once onnxruntime's thread pool runs
        if "training" in a.only:
            bench_training(a.train_data, a.workers, a.train_iters, Path(tmp))
        if "latency" in a.only:
            images, where = latency_images(a.data, a.split)
            print(f"latency images          {where}")
            bench_latency(net, cats, a.runs, a.threads, Path(tmp), a.weights, images)
    if "accuracy" in a.only:
        bench_accuracy(a.weights, a.data, a.split, a.threads)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average at the end {load:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
