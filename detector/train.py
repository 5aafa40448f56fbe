"""The training loop: AdamW, warm-up + cosine learning rate, EMA, validation, checkpoints, resume, DDP.

Reproducibility.  The model is initialised from ``seed``; the sample order of
epoch ``e`` is a permutation drawn from ``(seed, e)`` and each sample's
augmentation from ``(seed, e, index)``.  Nothing else is random, so the same
seed gives the same weights on the same machine and thread count, whatever
``--workers``; and since checkpoints hold the iteration within the epoch,
``--resume`` continues a killed run exactly where its last checkpoint left it.

Checkpoints: ``last.pt`` after every epoch, every ``save_every_iters``
iterations, and on SIGINT / SIGTERM; ``best.pt`` (EMA weights, highest
validation AP) when the AP improves.  ``metrics.csv`` and ``curves.png`` are
rewritten after each epoch.  All files are written atomically.

Distributed.  Under ``torchrun`` (``WORLD_SIZE`` > 1) each process takes its
slice of every global batch (``batch / world_size`` images), gradients are
averaged by DistributedDataParallel, and rank 0 alone validates and writes files.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import json
import logging
import math
import os
import platform
import signal
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from tqdm import tqdm

from common.files import write_bytes_atomic, write_text_atomic
from dataset import Split
from detector.checkpoint import (
    atomic_torch_save,
    load_checkpoint,
    make_checkpoint,
)
from detector.config import (
    SECTIONS,
    AugmentConfig,
    DetectorError,
    LossConfig,
    ModelConfig,
    PostprocessConfig,
    TrainConfig,
    config_from_dict,
)
from detector.data import TrainDataset, check_same_categories, collate, targets_to
from detector.evaluate import evaluate_split
from detector.inference import Detector
from detector.loss import DetectionLoss
from detector.model import YoloNet, check_input_size, count_parameters

log = logging.getLogger("detector")
FEW_STEPS = 1000
"""Fewer optimiser steps than this in a whole run: the step count, not the images seen, limits what it learns."""
AUTO_BATCHES = (16, 8, 4)
"""The global batches ``train.batch = 0`` chooses from, largest first (:func:`auto_batch`)."""

# settings that --resume may change: they do not change the weights a run produces
RESUME_FREE = {"train": {"workers", "threads", "stop_after_iters", "save_every_iters"}}

BN_MOMENTUM = 0.03  # batch-norm running-statistics momentum once past the first 1 / 0.03 steps

CSV_FIELDS = (
    "epoch",
    "iters",
    "lr",
    "loss",
    "box",
    "cls",
    "dfl",
    "AP",
    "AP50",
    "AP75",
    "AP_small",
    "AR100",
    "train_s",
    "images_per_s",
    "skipped_images",
)


@dataclass(frozen=True)
class Configs:
    """All sections of one run."""

    model: ModelConfig = field(default_factory=ModelConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    post: PostprocessConfig = field(default_factory=PostprocessConfig)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        return {name: asdict(getattr(self, name)) for name in SECTIONS}

    @classmethod
    def from_dict(cls, data: dict[str, dict[str, Any]]) -> Configs:
        return cls(**{name: config_from_dict(kind, data[name]) for name, kind in SECTIONS.items()})


class ModelEma:
    """Exponential moving average of weights: ``e = d e + (1 - d) w`` with ``d = decay (1 - exp(-n / tau))``.

    The ramp makes early averages short, so the EMA tracks a fast-changing
    model at first and smooths it later; buffers (BN statistics) are averaged too.
    """

    def __init__(self, model: YoloNet, decay: float, tau: float) -> None:
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, 0

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1.0 - math.exp(-self.updates / self.tau))
        msd = model.state_dict()
        for k, v in self.module.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(msd[k].detach(), alpha=1.0 - d)
            else:
                v.copy_(msd[k])


def learning_rate(step: int, total: int, warmup: int, lr: float, lr_final: float) -> float:
    """Linear warm-up to ``lr`` over ``warmup`` steps, then cosine to ``lr * lr_final`` at ``total``.

    ``lr(t) = lr * min(1, (t + 1) / warmup) * (f + (1 - f) (1 + cos(pi t / total)) / 2)``.
    """
    warm = min(1.0, (step + 1) / max(warmup, 1))
    cos = lr_final + (1.0 - lr_final) * 0.5 * (1.0 + math.cos(math.pi * step / max(total, 1)))
    return lr * warm * cos


def set_bn_momentum(model: nn.Module, step: int, base: float) -> None:
    """Bias-corrected batch-norm statistics: momentum ``max(base, 1 / (step + 1))``.

    The first steps average all batches so far, so the running statistics
    forget their initial values (mean 0, variance 1, far from the data's) at
    once, instead of after the ~1 / base = 30+ steps, which short runs never
    leave; later it is the usual exponential average.
    """
    m = max(base, 1.0 / (step + 1))
    for mod in model.modules():
        if isinstance(mod, nn.BatchNorm2d):
            mod.momentum = m


@torch.no_grad()
def recalibrate_bn(
    model: YoloNet, dataset: TrainDataset, indices: list[int], batch: int, device: torch.device
) -> YoloNet:
    """A copy of ``model`` whose batch-norm statistics are averages over ``indices`` under its own weights.

    PreciseBN (Wu & Johnson 2021): running statistics gathered while the
    weights moved, and EMA-averaged ones, do not describe the final (EMA)
    weights; a few forward passes with them do.  Deterministic for fixed indices.
    """
    calib = copy.deepcopy(model)
    norms = [m for m in calib.modules() if isinstance(m, nn.BatchNorm2d)]
    for m in norms:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the calibration batches
    calib.train()
    for start in range(0, len(indices), batch):
        b = collate([dataset[i] for i in indices[start : start + batch]])
        if b["images"] is not None:
            calib(b["images"].to(device).float().div_(255.0).contiguous(memory_format=torch.channels_last))
    for m in norms:
        m.momentum = BN_MOMENTUM
    return calib.eval()


def warmup_iters(cfg: TrainConfig, iters_per_epoch: int) -> int:
    """``warmup_epochs`` of iterations, at least ``warmup_min_iters``, at most a quarter of the run."""
    total = cfg.epochs * iters_per_epoch
    return max(1, min(max(round(cfg.warmup_epochs * iters_per_epoch), cfg.warmup_min_iters), total // 4))


def epoch_order(n: int, seed: int, epoch: int) -> np.ndarray:
    """The shuffled sample order of an epoch, a function of (seed, epoch) only."""
    return np.random.default_rng((seed, 7919, epoch)).permutation(n)


def param_groups(model: nn.Module, weight_decay: float) -> list[dict[str, Any]]:
    """Weight decay on convolution kernels only; none on batch-norm scales and biases."""
    decay: list[nn.Parameter] = []
    no_decay: list[nn.Parameter] = []
    for p in model.parameters():
        (decay if p.ndim > 1 else no_decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_distributed(device: str | None) -> tuple[Dist, torch.device]:
    """Process group from torchrun's environment (NCCL on CUDA, Gloo on CPU) and this process's device."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    d = Dist(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))
    cuda = torch.cuda.is_available() and (device is None or device.startswith("cuda"))
    if device is not None and device.startswith("cuda") and not torch.cuda.is_available():
        raise DetectorError(f"--device {device}: CUDA is not available on this machine")
    if cuda:
        # deterministic cuBLAS reductions (torch.use_deterministic_algorithms asks for this on CUDA)
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo")
    if cuda:
        dev = torch.device("cuda", d.local_rank) if world > 1 else torch.device(device or "cuda")
        torch.cuda.set_device(dev)
    else:
        dev = torch.device("cpu")
    return d, dev


def check_run_folder(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse to clobber a run (unless ``overwrite``) or to resume nothing."""
    last = out / "last.pt"
    if resume:
        if not last.is_file():
            raise DetectorError(f"nothing to resume: {last} does not exist")
        return
    existing = [p.name for p in (last, out / "best.pt", out / "metrics.csv") if p.exists()]
    if existing and not overwrite:
        raise DetectorError(
            f"{out} already holds a training run ({', '.join(existing)}); pass --resume to continue it "
            "or --overwrite to start again"
        )
    if out.exists() and not out.is_dir():
        raise DetectorError(f"--out {out} exists and is not a folder")


def resume_configs(saved: Configs, explicit: dict[str, dict[str, Any]], out: Path) -> Configs:
    """The saved configs, with those explicitly given settings applied that --resume may change.

    Any other explicit setting that differs from the saved one is an error: a
    resumed run must produce the weights the uninterrupted run would have.
    """
    sections = {s: asdict(getattr(saved, s)) for s in SECTIONS}
    for section, values in explicit.items():
        for name, value in values.items():
            old = getattr(getattr(saved, section), name)
            if name in RESUME_FREE.get(section, set()):
                sections[section][name] = value
            elif old != value:
                raise DetectorError(
                    f"--resume continues {out} with its saved settings: {section}.{name} = {value!r} "
                    f"differs from the saved {old!r} (start a new run with --overwrite to change it)"
                )
    return Configs.from_dict(sections)


def write_metrics_csv(path: Path, history: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=CSV_FIELDS, extrasaction="ignore")
    writer.writeheader()
    for row in history:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    write_text_atomic(path, buf.getvalue())


def plot_curves(path: Path, history: list[dict[str, Any]]) -> None:
    """PNG: training losses (left) and validation AP / AP50 (right) per epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = [r["epoch"] for r in history]
    fig, (ax_l, ax_m) = plt.subplots(1, 2, figsize=(11, 4))
    for key in ("loss", "box", "cls", "dfl"):
        ax_l.plot(epochs, [r[key] for r in history], label=key, marker="." if len(epochs) < 30 else None)
    ax_l.set_xlabel("epoch")
    ax_l.set_ylabel("training loss (weighted total and unweighted parts)")
    ax_l.legend()
    val = [r for r in history if r.get("AP", "") != ""]
    for key in ("AP", "AP50", "AP_small"):
        ax_m.plot([r["epoch"] for r in val], [r[key] for r in val], label=key, marker=".")
    ax_m.set_xlabel("epoch")
    ax_m.set_ylabel("validation (pycocotools)")
    ax_m.set_ylim(0, 1)
    ax_m.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())


class StopFlag:
    """Set by SIGINT / SIGTERM; the loop saves a checkpoint at the next iteration boundary and stops."""

    def __init__(self) -> None:
        self.raised = False
        self._old: dict[int, Any] = {}

    def install(self) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: Any) -> None:
        self.raised = True

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_training(
    train: Split,
    val: Split,
    out: str | Path,
    configs: Configs | None = None,
    explicit: dict[str, dict[str, Any]] | None = None,
    resume: bool = False,
    overwrite: bool = False,
    device: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Train (or resume) a run in ``out`` on the ``train`` split, validating on ``val``; returns the best metrics.

    ``configs`` are used for a new run; with ``resume`` the run's saved configs
    are used and ``explicit`` (the settings the user typed) may only change
    what does not alter the result (``RESUME_FREE``).  A resumed run must be
    given the splits it was started on.
    """
    out = Path(out)
    dd, dev = init_distributed(device)
    check_run_folder(out, resume, overwrite)
    ckpt: dict[str, Any] = {}
    if resume:
        ckpt = load_checkpoint(out / "last.pt")
        if "state" not in ckpt:
            raise DetectorError(f"{out / 'last.pt'} holds no training state (is it an exported best.pt?)")
        cfgs = resume_configs(Configs.from_dict(ckpt["run"]["configs"]), explicit or {}, out)
        check_same_run(ckpt["run"], train, val)
    else:
        cfgs = configs or Configs()
    cfgs = with_batch(cfgs, len(train.images), dd.world)
    tc = cfgs.train
    check_input_size(*tc.imgsz)
    if tc.epochs < 1 or tc.batch < 1:
        raise DetectorError(f"--epochs and --batch must be >= 1, got {tc.epochs}, {tc.batch}")
    if tc.batch % dd.world:
        raise DetectorError(f"--batch {tc.batch} must be divisible by the {dd.world} torchrun processes")
    check_splits(train, val, tc.batch)
    run = Run(cfgs, train, val, out, dd, dev, run_info(cfgs, train, val, dd, dev, ckpt), progress)
    threads_before = torch.get_num_threads()
    if tc.threads > 0:
        torch.set_num_threads(tc.threads)
    try:
        return _train(run, ckpt.get("state"))
    finally:
        torch.set_num_threads(threads_before)


def auto_batch(n_images: int, epochs: int, world: int = 1) -> int:
    """The largest of :data:`AUTO_BATCHES` (divisible by the ``world`` processes) with which ``epochs`` over
    ``n_images`` make at least :data:`FEW_STEPS` optimiser steps, else the smallest of them.

    A short run is limited by its steps, not by the images it sees: 360 images x 12 epochs reach test
    AP 0.75 at batch 4 (1080 steps), 0.67 at 8 and 0.40 at 16 (264 steps) in about the same time.
    """
    batches = [b for b in AUTO_BATCHES if b % world == 0] or [AUTO_BATCHES[-1] * world]
    for b in batches:
        if epochs * (n_images // b) >= FEW_STEPS:
            return b
    return batches[-1]


def with_batch(cfgs: Configs, n_images: int, world: int = 1) -> Configs:
    """``cfgs`` with ``train.batch = 0`` replaced by :func:`auto_batch` of the run; other batches as they are."""
    tc = cfgs.train
    if tc.batch != 0:
        return cfgs
    batch = auto_batch(n_images, tc.epochs, world)
    log.info("batch %d (chosen for %d images x %d epochs: --batch sets it)", batch, n_images, tc.epochs)
    return replace(cfgs, train=replace(tc, batch=batch))


def check_same_run(saved: dict[str, Any], train: Split, val: Split) -> None:
    """Refuse to resume a run on other data than it started on."""
    was = (Path(saved["data"]), saved["train_split"], saved["val_split"])
    now = (train.root.resolve(), train.name, val.name)
    if was != now or val.root.resolve() != now[0]:
        raise DetectorError(
            f"--resume: the run was trained on {was[0]} (splits {was[1]}, {was[2]}), "
            f"not on {now[0]} (splits {now[1]}, {now[2]})"
        )
    if saved.get("train_ann_sha256") not in (None, file_sha256(train.ann_path)):
        raise DetectorError(f"--resume: {train.ann_path} changed since the run started")


def check_splits(train: Split, val: Split, batch: int) -> None:
    """Refuse splits that cannot be trained or validated on."""
    if not val.images:
        raise DetectorError(f"split {val.name} lists no images: nothing to validate on (--val-split)")
    check_same_categories(train.categories, val.categories, f"split {train.name}", f"split {val.name}")
    if len(train.images) // batch < 1:
        raise DetectorError(f"split {train.name} has {len(train.images)} usable images, fewer than --batch {batch}")


def run_info(
    cfgs: Configs, train: Split, val: Split, dd: Dist, dev: torch.device, ckpt: dict[str, Any]
) -> dict[str, Any]:
    """The run's provenance (args.json, and inside every checkpoint)."""
    return {
        "configs": cfgs.as_dict(),
        "data": str(train.root.resolve()),
        "train_split": train.name,
        "val_split": val.name,
        "train_ann_sha256": file_sha256(train.ann_path),
        "categories": [{"id": c.id, "name": c.name} for c in train.categories],
        "train_images": len(train.images),
        "params": count_parameters(YoloNet(cfgs.model, len(train.categories))),
        "commands": [*ckpt.get("run", {}).get("commands", []), sys.argv],
        "world_size": dd.world,
        "device": str(dev),
        "versions": {
            "python": platform.python_version(),
            "torch": str(torch.__version__),
            "numpy": str(np.__version__),
        },
        "dataset_json": train.meta if len(json.dumps(train.meta)) <= 200_000 else None,
    }


@dataclass(frozen=True)
class Run:
    """What a training call works with, checked: configs, splits, folder, processes, provenance."""

    cfgs: Configs
    train: Split
    val: Split
    out: Path
    dd: Dist
    dev: torch.device
    info: dict[str, Any]
    progress: bool

    @property
    def iters_per_epoch(self) -> int:
        return len(self.train.images) // self.cfgs.train.batch


@dataclass
class State:
    """The training state: networks, optimiser, position, history (``last.pt`` holds it all)."""

    net: YoloNet
    ema: ModelEma
    opt: torch.optim.Optimizer
    epoch: int = 0
    iter: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    best_ap: float = -1.0
    epoch_sums: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.net.state_dict(),
            "ema": self.ema.module.state_dict(),
            "ema_updates": self.ema.updates,
            "optimizer": self.opt.state_dict(),
            "epoch": self.epoch,
            "iter": self.iter,
            "history": self.history,
            "best_ap": self.best_ap,
            "epoch_sums": self.epoch_sums,
        }

    def load(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["model"])
        self.ema.module.load_state_dict(state["ema"])
        self.ema.updates = int(state["ema_updates"])
        self.opt.load_state_dict(state["optimizer"])
        self.epoch, self.iter = int(state["epoch"]), int(state["iter"])
        self.history, self.best_ap = list(state["history"]), float(state["best_ap"])
        self.epoch_sums = dict(state["epoch_sums"])


def new_state(run: Run, saved: dict[str, Any] | None) -> State:
    """The seeded initial networks and optimiser, or those of ``saved`` (a resumed run)."""
    tc = run.cfgs.train
    torch.manual_seed(tc.seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.backends.cudnn.benchmark = False
    net = YoloNet(run.cfgs.model, len(run.train.categories)).to(run.dev).to(memory_format=torch.channels_last)
    ema = ModelEma(net, tc.ema_decay, tc.ema_tau)
    opt = torch.optim.AdamW(param_groups(net, tc.weight_decay), lr=tc.lr, betas=(0.937, 0.999))
    st = State(net, ema, opt)
    if saved is not None:
        st.load(saved)
    return st


@dataclass
class Loop:
    """What the iterations share: the data, the loss, the schedule, and the stop conditions."""

    model: nn.Module  # the network, or its DistributedDataParallel wrapper
    dataset: TrainDataset
    loss_fn: DetectionLoss
    points: torch.Tensor
    stride: torch.Tensor
    total: int  # iterations of the whole run
    warmup: int
    stop: StopFlag
    iters_this_call: int = 0
    warned: set[str] = field(default_factory=set)


def new_loop(run: Run, st: State) -> Loop:
    tc, n_classes = run.cfgs.train, len(run.train.categories)
    model: nn.Module = st.net
    if run.dd.world > 1:
        ids = [run.dev.index] if run.dev.type == "cuda" else None
        model = nn.parallel.DistributedDataParallel(st.net, device_ids=ids)
    points, stride = st.net.anchors(tc.imgsz[1], tc.imgsz[0], run.dev)
    return Loop(
        model,
        TrainDataset(run.train, tc.imgsz, run.cfgs.augment, tc.seed),
        DetectionLoss(run.cfgs.loss, n_classes, run.cfgs.model.reg_max),
        points,
        stride,
        tc.epochs * run.iters_per_epoch,
        warmup_iters(tc, run.iters_per_epoch),
        StopFlag(),
    )


def _train(run: Run, saved: dict[str, Any] | None) -> dict[str, Any]:
    """The epochs of :func:`run_training` once arguments, splits and run folder are checked."""
    tc, dd = run.cfgs.train, run.dd
    st = new_state(run, saved)
    loop = new_loop(run, st)
    if dd.main:
        run.out.mkdir(parents=True, exist_ok=True)
        write_text_atomic(run.out / "args.json", json.dumps(run.info, indent=2) + "\n")
        log.info(
            "training %s params on %d images (%s), %d classes, %d epochs x %d iterations, batch %d, %s",
            f"{count_parameters(st.net):,}",
            len(run.train.images),
            run.train.name,
            len(run.train.categories),
            tc.epochs,
            run.iters_per_epoch,
            tc.batch,
            run.dev,
        )
        if loop.total < FEW_STEPS and tc.batch > 4:
            log.warning(
                "only %d optimiser steps: a run this short learns faster with a smaller --batch (360 images x 12 "
                "epochs: test AP 0.75 at batch 4, 0.67 at 8, 0.40 at 16; bench/detector.py --budget small)",
                loop.total,
            )
    if dd.world == 1:
        loop.stop.install()
    try:
        for epoch in range(st.epoch, tc.epochs):
            stopped_at = train_epoch(run, st, loop, epoch)
            if stopped_at is not None:
                return {"stopped": True, "epoch": epoch, "iter": stopped_at}
            end_epoch(run, st, loop, epoch)
            if loop.stop.raised:
                if dd.main:
                    log.info("stopped after epoch %d; --resume continues", epoch + 1)
                return {"stopped": True, "epoch": epoch + 1, "iter": 0}
    finally:
        loop.stop.restore()
    return finish(run, st)


def train_epoch(run: Run, st: State, loop: Loop, epoch: int) -> int | None:
    """The iterations of one epoch from ``st.iter`` on; the iteration it stopped at, or None when it ran through."""
    tc, dd, ipe = run.cfgs.train, run.dd, run.iters_per_epoch
    local = tc.batch // dd.world
    loop.dataset.set_epoch(epoch, epoch < tc.epochs - run.cfgs.augment.close_mosaic)
    order = epoch_order(len(run.train.images), tc.seed, epoch)
    first = st.iter if epoch == st.epoch else 0
    if first == 0:
        st.epoch_sums = {"loss": 0.0, "box": 0.0, "cls": 0.0, "dfl": 0.0, "n": 0, "images": 0, "time": 0.0}
        st.epoch_sums["skipped"] = 0
    indices = [
        int(i)
        for b in range(first, ipe)
        for i in order[b * tc.batch + dd.rank * local : b * tc.batch + (dd.rank + 1) * local]
    ]
    loader = torch.utils.data.DataLoader(
        torch.utils.data.Subset(loop.dataset, indices),
        batch_size=local,
        shuffle=False,
        num_workers=tc.workers,
        collate_fn=collate,
        pin_memory=run.dev.type == "cuda",
    )
    loop.model.train()
    show = run.progress and dd.main
    bar = tqdm(
        loader,
        total=ipe - first,
        desc=f"epoch {epoch + 1}/{tc.epochs}",
        unit="it",
        disable=not show,
        dynamic_ncols=True,
    )
    tick = time.perf_counter()
    for it, batch in enumerate(bar, start=first):
        train_step(run, st, loop, epoch * ipe + it, batch, bar)
        loop.iters_this_call += 1
        done = it + 1
        stopping = loop.stop.raised or (tc.stop_after_iters > 0 and loop.iters_this_call >= tc.stop_after_iters)
        periodic = tc.save_every_iters > 0 and done % tc.save_every_iters == 0
        if done < ipe and (stopping or periodic):
            st.epoch_sums["time"] += time.perf_counter() - tick
            tick = time.perf_counter()
            save_last(run, st, epoch, done)
        if stopping and done < ipe:
            bar.close()
            if dd.main:
                log.info("stopped at epoch %d, iteration %d/%d; --resume continues", epoch + 1, done, ipe)
            return done
    bar.close()
    st.epoch_sums["time"] += time.perf_counter() - tick
    return None


def train_step(run: Run, st: State, loop: Loop, step: int, batch: dict[str, Any], bar: tqdm) -> None:
    """One optimiser step on ``batch`` at the learning rate of global iteration ``step``."""
    tc, sums = run.cfgs.train, st.epoch_sums
    lr = learning_rate(step, loop.total, loop.warmup, tc.lr, tc.lr_final)
    for g in st.opt.param_groups:
        g["lr"] = lr
    set_bn_momentum(st.net, step, BN_MOMENTUM)
    for file, why in batch["skipped"]:
        if file not in loop.warned:  # once per file; metrics.csv counts them per epoch
            log.warning("skipped image %s: %s", file, why)
            loop.warned.add(file)
    sums["skipped"] += len(batch["skipped"])
    if batch["images"] is None:
        return
    images = batch["images"].to(run.dev, non_blocking=True).float().div_(255.0)
    images = images.contiguous(memory_format=torch.channels_last)
    raw = loop.model(images)
    loss, parts = loop.loss_fn(raw, loop.points, loop.stride, targets_to(batch["targets"], run.dev))
    st.opt.zero_grad(set_to_none=True)
    loss.backward()
    nn.utils.clip_grad_norm_(st.net.parameters(), tc.grad_clip)
    st.opt.step()
    st.ema.update(st.net)
    sums["loss"] += float(loss.detach())
    for k, v in parts.items():
        sums[k] += v
    sums["n"] += 1
    sums["images"] += images.shape[0] * run.dd.world
    bar.set_postfix(loss=f"{sums['loss'] / max(sums['n'], 1):.3f}", lr=f"{lr:.2e}")


def end_epoch(run: Run, st: State, loop: Loop, epoch: int) -> None:
    """After an epoch's last iteration: validate when due, record the row, save, report."""
    tc, ipe = run.cfgs.train, run.iters_per_epoch
    row = epoch_row(
        st.epoch_sums, epoch, ipe, learning_rate((epoch + 1) * ipe - 1, loop.total, loop.warmup, tc.lr, tc.lr_final)
    )
    validate = (epoch + 1) % tc.val_every == 0 or epoch + 1 == tc.epochs
    calibrated = None
    if run.dd.main and validate:
        order = epoch_order(len(run.train.images), tc.seed, epoch)
        calibrated, metrics = validate_epoch(run, st, loop, [int(i) for i in order[: tc.bn_calib_images]])
        row.update({k: metrics[k] for k in VAL_FIELDS})
        if metrics["AP"] > st.best_ap:
            st.best_ap = metrics["AP"]
            best = make_checkpoint(
                st.net, calibrated.state_dict(), run.train.categories, tc.imgsz, run.cfgs.post, metrics, run.info
            )
            best["metrics"]["epoch"] = epoch + 1
            atomic_torch_save(run.out / "best.pt", best)
    else:
        row.update({k: "" for k in VAL_FIELDS})
    st.history.append(row)
    if run.dd.main:
        log_epoch(row, tc.epochs, validate)
        write_metrics_csv(run.out / "metrics.csv", st.history)
        plot_curves(run.out / "curves.png", st.history)
    save_last(run, st, epoch + 1, 0, calibrated)
    if run.dd.world > 1:
        dist.barrier()


VAL_FIELDS = ("AP", "AP50", "AP75", "AP_small", "AR100")


def epoch_row(sums: dict[str, float], epoch: int, ipe: int, lr: float) -> dict[str, Any]:
    """The epoch's ``metrics.csv`` row, before validation."""
    n = max(sums["n"], 1)
    return {
        "epoch": epoch + 1,
        "iters": (epoch + 1) * ipe,
        "lr": lr,
        "loss": sums["loss"] / n,
        "box": sums["box"] / n,
        "cls": sums["cls"] / n,
        "dfl": sums["dfl"] / n,
        "train_s": sums["time"],
        "images_per_s": sums["images"] / max(sums["time"], 1e-9),
        "skipped_images": int(sums["skipped"]),
    }


def validate_epoch(run: Run, st: State, loop: Loop, calib_idx: list[int]) -> tuple[YoloNet, dict[str, Any]]:
    """The EMA network with recalibrated batch norm, and its COCO metrics on the validation split."""
    tc = run.cfgs.train
    local = tc.batch // run.dd.world
    ema = st.ema.module
    calibrated = recalibrate_bn(ema, loop.dataset, calib_idx, local, run.dev) if calib_idx else ema
    det = Detector(copy.deepcopy(calibrated), run.train.categories, tc.imgsz, run.cfgs.post, run.dev)
    metrics, _, _ = evaluate_split(det, run.val, batch=max(local, 1), workers=tc.workers, progress=run.progress)
    return calibrated, metrics


def log_epoch(row: dict[str, Any], epochs: int, validated: bool) -> None:
    log.info(
        "epoch %d/%d: loss %.4f (box %.4f cls %.4f dfl %.4f)%s, %.1f images/s%s",
        row["epoch"],
        epochs,
        row["loss"],
        row["box"],
        row["cls"],
        row["dfl"],
        f", val AP {row['AP']:.4f} AP50 {row['AP50']:.4f}" if validated else "",
        row["images_per_s"],
        f", {row['skipped_images']} images skipped" if row["skipped_images"] else "",
    )


def save_last(run: Run, st: State, epoch: int, it: int, inference: YoloNet | None = None) -> None:
    """last.pt: the training state, and as inference weights the calibrated EMA when there is one."""
    st.epoch, st.iter = epoch, it
    if not run.dd.main:
        return
    weights = (inference or st.ema.module).state_dict()
    tc = run.cfgs.train
    ckpt = make_checkpoint(st.net, weights, run.train.categories, tc.imgsz, run.cfgs.post, {}, run.info)
    ckpt["state"] = st.to_dict()
    atomic_torch_save(run.out / "last.pt", ckpt)


def finish(run: Run, st: State) -> dict[str, Any]:
    """The run's result once every epoch ran; ``best.pt`` exists afterwards."""
    dd, out, tc = run.dd, run.out, run.cfgs.train
    if dd.main and not (out / "best.pt").exists():
        # no validation ran in this call (a resumed, already finished run): keep best.pt consistent
        weights = st.ema.module.state_dict()
        atomic_torch_save(
            out / "best.pt", make_checkpoint(st.net, weights, run.train.categories, tc.imgsz, run.cfgs.post)
        )
    best_metrics = load_checkpoint(out / "best.pt")["metrics"] if dd.main else {}
    if dd.world > 1:
        dist.destroy_process_group()
    return {"stopped": False, "best": best_metrics, "history": st.history, "main": dd.main}
