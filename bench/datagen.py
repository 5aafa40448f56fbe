"""Benchmark of the dataset generator: labelled images per second and where the time goes.

    .venv/bin/python bench/datagen.py [--scenes 8 --views 10 --workers 1,2 --runs sapien,pyrender,ray]

For each renderer (SAPIEN and pyrender, through the local process pool) and
for Ray (a local Ray instance with SAPIEN actors), and each worker count, it
renders a fresh 640x480 dataset into a temporary folder and prints the
overall rate (with process start and the first-frame shader compilation), the
steady rate (after every worker's first scene), and the share of worker time
per stage (scene build, render, labels, writing).  Beside them, the raw render
rate: frames per second of a bare ``take_picture`` loop on the first scene in
this one process, and of the same loop with the RGB, depth and segmentation
read back, so that the generator's overhead is a ratio (labelled images per
second of one worker over the raw rate).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common.cli import Parser, int_list, name_list, nonnegative_int, positive_int, run  # noqa: E402
from datagen.config import GenConfig  # noqa: E402
from datagen.generate import Executor, SceneResult, generate, run_local  # noqa: E402
from datagen.scaleout import ray_executor  # noqa: E402


def measure(cfg: GenConfig, workers: int, executor: Executor = run_local) -> dict[str, float]:
    stamps: list[tuple[float, int]] = []

    def timed(cfg: GenConfig, out: Path, jobs: list, n: int) -> Iterator[SceneResult]:
        for res in executor(cfg, out, jobs, n):
            stamps.append((time.perf_counter(), len(res.images)))
            yield res

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        meta = generate(cfg, Path(tmp) / "ds", workers=workers, executor=timed)
        wall = time.perf_counter() - t0
    n = sum(k for _, k in stamps)
    warm = stamps[workers - 1 :] if len(stamps) > workers else stamps
    steady = (sum(k for _, k in warm[1:]) / (warm[-1][0] - warm[0][0])) if len(warm) > 1 else float("nan")
    sec = meta["worker_seconds"]
    total = sum(sec.values())
    labels = sum(meta["counts"][s]["annotations"] for s in meta["counts"])
    return {
        "images": n,
        "labels": labels,
        "wall": wall,
        "rate": n / wall,
        "steady": steady,
        **{f"share_{k}": v / total for k, v in sec.items()},
    }


def raw_render(cfg: GenConfig, frames: int) -> dict[str, float]:
    """Frames per second of SAPIEN on the first scene of ``cfg``: bare ``take_picture``, and with the
    frame read back (RGB, depth, segmentation), after one warm-up frame per view."""
    from sim.render_sapien import SapienRenderer, read_depth, read_entity_ids, read_rgb, set_camera_view
    from sim.sampling import sample_scene

    spec = sample_scene(cfg.seed, 0, cfg.views, cfg.scene, cfg.view)
    r = SapienRenderer(cfg.view.camera)
    r.render(spec)  # loads the scene and compiles the shaders
    out = {}
    for name, read in (("bare", False), ("readback", True)):
        t0 = time.perf_counter()
        for k in range(frames):
            view = spec.views[k % len(spec.views)]
            set_camera_view(r.camera, view.K, view.T_world_camera, r.model.near, r.model.far)
            r.scene.update_render()
            r.camera.take_picture()
            if read:
                read_rgb(r.camera), read_depth(r.camera), read_entity_ids(r.camera)
        out[name] = frames / (time.perf_counter() - t0)
    return out


def bench(a: argparse.Namespace) -> None:
    print(f"datagen benchmark: {a.scenes} scenes x {a.views} views at 640x480 on {os.cpu_count()} cores")
    raw = raw_render(GenConfig(scenes=1, views=a.views, seed=123), a.raw_frames) if a.raw_frames else {}
    if raw:
        print(
            f"raw render, SAPIEN, this process (LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'all')}): "
            f"take_picture {raw['bare']:.2f} frames/s, with RGB + depth + segmentation read back "
            f"{raw['readback']:.2f} frames/s"
        )
    print(f"{'run':>15} {'images':>6} {'labels':>6} {'wall s':>7} {'img/s':>6} {'steady img/s':>12}  stage shares")
    for kind in a.runs:
        for w in a.workers:
            renderer = "sapien" if kind == "ray" else kind
            cfg = GenConfig(scenes=a.scenes, views=a.views, seed=123, renderer=renderer)
            executor = ray_executor("local") if kind == "ray" else run_local
            name = f"{'ray' if kind == 'ray' else 'pool'}/{renderer}"
            r = measure(cfg, w, executor)
            shares = "  ".join(f"{k[6:]} {r[k]:.0%}" for k in r if k.startswith("share_"))
            counts = f"{name + ' x' + str(w):>15} {r['images']:>6} {r['labels']:>6} {r['wall']:>7.1f}"
            print(f"{counts} {r['rate']:>6.2f} {r['steady']:>12.2f}  {shares}", flush=True)
            if raw and kind == "sapien" and w == 1:
                print(f"{'':>15} labelled / raw render rate (one worker, steady): {r['steady'] / raw['bare']:.2f}")
    print("target: >= 10 labelled images per second on 2 cores (steady, 2 workers)")


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="bench/datagen.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenes", type=positive_int, default=8)
    p.add_argument("--views", type=positive_int, default=10)
    p.add_argument("--workers", type=int_list(1), default=[1, 2], help="worker counts, comma-separated (1,2)")
    p.add_argument("--raw-frames", type=nonnegative_int, default=40, help="frames of the raw render loop (0: skip it)")
    p.add_argument(
        "--runs",
        type=name_list(("sapien", "pyrender", "ray")),
        default=("sapien", "pyrender", "ray"),
        help="which of sapien, pyrender, ray to measure (sapien,pyrender,ray)",
    )
    return run(p.prog, bench, p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
