"""Dataset generation: scenes -> rendered views -> labels -> files, resumable.

The unit of work is one scene.  For a scene, a worker samples the scene
description, renders its views, derives the labels and writes the images, then
writes a shard ``OUT/.parts/<scene_id:06d>.json`` with the scene's image
records and annotations.  A shard is written last and atomically, so a scene
either has a complete shard or is redone on resume.  When every scene is done
the shards are merged into ``OUT/annotations/<split>.json`` and
``OUT/dataset.json``.

Identifiers are fixed by the arguments alone: ``image_id = scene_id * views +
view + 1``; annotation ids count from 1 in image order within each split file.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from common.errors import InputError
from common.files import remove_stale_temporaries, write_bytes_atomic, write_json_atomic
from common.images import encode_png
from datagen.config import SPLIT_NAMES, GenConfig
from datagen.labels import view_annotations
from sim.depth_noise import apply_depth_noise
from sim.records import CATEGORIES, SceneSpec
from sim.render_sapien import Frame
from sim.sampling import sample_scene

FORMAT_VERSION = 1
PARTS = ".parts"
STAGES = ("scene", "render", "labels", "write")
RENDERERS = ("sapien", "pyrender")


class DatagenError(InputError):
    """The output folder or the arguments are not usable (reported as a one-line CLI error, exit status 2)."""


def config_digest(cfg: GenConfig) -> str:
    """Short hash of everything that changes the dataset's content."""
    return hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


def split_of_scenes(cfg: GenConfig) -> list[str]:
    """Split name of every scene: a seeded permutation cut by the split fractions."""
    order = np.random.default_rng([cfg.seed, 7919]).permutation(cfg.scenes)
    bounds = np.round(np.cumsum(cfg.splits) / sum(cfg.splits) * cfg.scenes).astype(int)
    out = [""] * cfg.scenes
    start = 0
    for name, end in zip(SPLIT_NAMES, bounds):
        for s in order[start:end]:
            out[int(s)] = name
        start = end
    return out


def image_id(cfg: GenConfig, scene_id: int, view: int) -> int:
    """Dataset-wide image id (>= 1) of a view."""
    return scene_id * cfg.views + view + 1


# ---------------------------------------------------------------- worker side
@dataclass
class SceneResult:
    """What a worker reports for one scene (also the content of its shard)."""

    scene_id: int
    split: str
    images: list[dict[str, Any]] = field(default_factory=list)
    annotations: list[dict[str, Any]] = field(default_factory=list)  # with image_id, without id
    skipped: dict[str, int] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


class Renderer(Protocol):
    """What a renderer offers: one call from a scene description to its frames."""

    def render(self, spec: SceneSpec) -> list[Frame]: ...


def make_renderer(cfg: GenConfig) -> Renderer:
    """The renderer named by ``cfg.renderer`` for this process."""
    if cfg.renderer == "sapien":
        from sim.render_sapien import SapienRenderer

        return SapienRenderer(cfg.view.camera)
    if cfg.renderer == "pyrender":
        from sim.render_pyrender import PyrenderRenderer

        return PyrenderRenderer(cfg.view.camera)
    raise DatagenError(f"unknown renderer {cfg.renderer!r}; expected sapien or pyrender")


def render_scene(cfg: GenConfig, scene_id: int, split: str, renderer: Renderer) -> tuple[SceneResult, dict[str, bytes]]:
    """Sample, render and label one scene; returns its shard and its encoded files (path -> PNG bytes).

    Nothing is written here, so a remote worker can send the result back to the driver.
    """
    res = SceneResult(scene_id, split, seconds=dict.fromkeys(STAGES, 0.0))
    t0 = time.perf_counter()
    spec = sample_scene(cfg.seed, scene_id, cfg.views, cfg.scene, cfg.view)
    t1 = time.perf_counter()
    frames = renderer.render(spec)
    t2 = time.perf_counter()
    res.seconds["scene"] += t1 - t0
    res.seconds["render"] += t2 - t1
    for k, v in spec.dropped.items():
        res.skipped[f"scene_{k}"] = res.skipped.get(f"scene_{k}", 0) + v
    files: dict[str, bytes] = {}
    for v, (view, frame) in enumerate(zip(spec.views, frames)):
        ta = time.perf_counter()
        iid = image_id(cfg, scene_id, v)
        anns, skipped = view_annotations(spec.objects, view, frame.object_index, cfg.label)
        for k, n in skipped.items():
            res.skipped[k] = res.skipped.get(k, 0) + n
        rng = np.random.default_rng([cfg.seed, scene_id, v, 1])
        depth = apply_depth_noise(frame.depth, cfg.depth_noise, rng)
        tb = time.perf_counter()
        name = f"{iid:06d}.png"
        # zlib level 1: 11 ms instead of 26 ms per 640x480 render at level 3, files 10 % larger, pixels identical
        files[f"images/{split}/{name}"] = encode_png(frame.rgb, compression=1)
        files[f"depth/{split}/{name}"] = encode_png(np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16))
        res.seconds["labels"] += tb - ta
        res.seconds["write"] += time.perf_counter() - tb
        res.images.append(
            {
                "id": iid,
                "file_name": f"images/{split}/{name}",
                "width": view.width,
                "height": view.height,
                "scene_id": scene_id,
                "view": view.name,
                "depth_file": f"depth/{split}/{name}",
                "depth_scale": 0.001,
                "K": np.asarray(view.K).tolist(),
                "T_world_camera": np.asarray(view.T_world_camera).tolist(),
            }
        )
        res.annotations += [{"image_id": iid, **a} for a in anns]
    return res, files


def write_scene(out: Path, res: SceneResult, files: dict[str, bytes]) -> None:
    """Write a scene's files atomically, then its shard (last, so a shard means 'complete')."""
    t0 = time.perf_counter()
    for rel, data in files.items():
        write_bytes_atomic(out / rel, data)
    res.seconds["write"] += time.perf_counter() - t0
    write_json_atomic(out / PARTS / f"{res.scene_id:06d}.json", res.__dict__)


def build_scene(cfg: GenConfig, scene_id: int, split: str, out: Path, renderer: Renderer) -> SceneResult:
    """Render one scene and write it (the local workers' unit of work)."""
    res, files = render_scene(cfg, scene_id, split, renderer)
    write_scene(out, res, files)
    return res


class SceneBuilder:
    """A local worker: one renderer, many scenes, written straight into ``out``."""

    def __init__(self, cfg: GenConfig, out: str) -> None:
        self.cfg, self.out = cfg, Path(out)
        self.renderer = make_renderer(cfg)

    def work(self, job: tuple[int, str]) -> SceneResult:
        return build_scene(self.cfg, job[0], job[1], self.out, self.renderer)


def run_local(
    cfg: GenConfig,
    out: Path,
    jobs: list[tuple[int, str]],
    workers: int,
    on_start: Callable[[list[int]], None] | None = None,
) -> Iterator[SceneResult]:
    """Build scenes in this process (workers = 1) or a process pool, one renderer per process.

    A pool worker that dies is replaced and its scene built again (:func:`common.scaleout.run_pool`).
    """
    if workers <= 1 or len(jobs) <= 1:
        os.environ["LP_NUM_THREADS"] = str(os.cpu_count() or 1)
        builder = SceneBuilder(cfg, str(out))
        for job in jobs:
            yield builder.work(job)
        return
    from common.scaleout import run_pool

    threads = str(max(1, (os.cpu_count() or 1) // workers))
    for _, res in run_pool(SceneBuilder, (cfg, str(out)), jobs, workers, {"LP_NUM_THREADS": threads}, on_start):
        yield res


# ---------------------------------------------------------------- driver side
def check_config(cfg: GenConfig) -> None:
    """Raise DatagenError for impossible numbers."""
    cam = cfg.view.camera
    problems = []
    if cfg.scenes < 1:
        problems.append(f"--scenes must be >= 1, got {cfg.scenes}")
    if cfg.views < 1:
        problems.append(f"--views must be >= 1, got {cfg.views}")
    if not (16 <= cam.width <= 4096 and 16 <= cam.height <= 4096):
        problems.append(f"image size must be 16..4096 pixels, got {cam.width}x{cam.height}")
    if len(cfg.splits) != 3 or any(f < 0 for f in cfg.splits) or sum(cfg.splits) <= 0:
        problems.append(f"--splits must be three non-negative fractions, got {list(cfg.splits)}")
    if cfg.depth_noise not in ("none", "kinect"):
        problems.append(f"--depth-noise must be none or kinect, got {cfg.depth_noise!r}")
    if not (0 < cfg.scene.min_clamps <= cfg.scene.max_clamps):
        problems.append(
            f"clamps per scene must satisfy 0 < min <= max, got {cfg.scene.min_clamps}..{cfg.scene.max_clamps}"
        )
    if problems:
        raise DatagenError("; ".join(problems))


def prepare_output(cfg: GenConfig, out: Path, overwrite: bool) -> bool:
    """Make ``out`` ready; return True when it already holds this exact, complete dataset.

    Refuses (DatagenError) a folder holding a dataset made with other arguments
    or unrelated files, unless ``overwrite``, which removes only the dataset's
    own files and says so.
    """
    meta_path = out / "dataset.json"
    if out.exists() and not out.is_dir():
        raise DatagenError(f"--out {out} exists and is not a folder")
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DatagenError(f"{meta_path} is unreadable ({exc}); use --overwrite to start again") from exc
        same = meta.get("config_digest") == config_digest(cfg)
        if same and not overwrite and meta.get("status") == "complete":
            return True
        if not same and not overwrite:
            raise DatagenError(
                f"{out} holds a dataset made with other arguments (config {meta.get('config_digest')}, "
                f"now {config_digest(cfg)}); choose another --out or pass --overwrite"
            )
    elif out.exists() and any(out.iterdir()) and not overwrite:
        raise DatagenError(f"--out {out} is not empty and holds no dataset.json; choose an empty folder or --overwrite")
    if overwrite and out.exists():
        for sub in ("images", "depth", "annotations", PARTS, "dataset.json", "preview.png"):
            p = out / sub
            if p.is_dir():
                shutil.rmtree(p)
                print(f"datagen: --overwrite removed {p}/")
            elif p.exists():
                p.unlink()
                print(f"datagen: --overwrite removed {p}")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-probe"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise DatagenError(f"--out {out} is not writable ({exc.strerror})") from exc
    remove_stale_temporaries(out)
    return False


def package_versions() -> dict[str, str]:
    """Versions of the packages that shape the output."""
    out = {}
    for name in ("sapien", "numpy", "trimesh", "opencv-python-headless", "pycocotools", "scipy", "manifold3d"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def load_shard(path: Path) -> SceneResult | None:
    """A finished scene's shard, or None when it is missing or unreadable."""
    try:
        d = json.loads(path.read_text())
        return SceneResult(**d)
    except (OSError, json.JSONDecodeError, TypeError):
        return None


def shard_complete(res: SceneResult, out: Path) -> bool:
    """True when every image and depth file the shard names exists."""
    return all((out / im["file_name"]).exists() and (out / im["depth_file"]).exists() for im in res.images)


def merge(cfg: GenConfig, out: Path, results: list[SceneResult], extra: dict[str, Any]) -> dict[str, Any]:
    """Write annotations/<split>.json and the final dataset.json; returns the dataset.json content."""
    results = sorted(results, key=lambda r: r.scene_id)
    counts: dict[str, Any] = {}
    skipped: dict[str, int] = {}
    seconds: dict[str, float] = dict.fromkeys(STAGES, 0.0)
    for split in SPLIT_NAMES:
        part = [r for r in results if r.split == split]
        images = sorted((im for r in part for im in r.images), key=lambda im: im["id"])
        anns = sorted((a for r in part for a in r.annotations), key=lambda a: (a["image_id"], a["object_name"]))
        anns = [{"id": k + 1, **a} for k, a in enumerate(anns)]
        write_json_atomic(
            out / "annotations" / f"{split}.json",
            {
                "info": {"description": "synthetic grid-clamp workstation", "version": FORMAT_VERSION},
                "images": images,
                "annotations": anns,
                "categories": list(CATEGORIES),
            },
        )
        per_cat = {c["name"]: sum(a["category_id"] == c["id"] for a in anns) for c in CATEGORIES}
        counts[split] = {"scenes": len(part), "images": len(images), "annotations": len(anns), **per_cat}
    for r in results:
        for k, v in r.skipped.items():
            skipped[k] = skipped.get(k, 0) + v
        for stage, sec in r.seconds.items():
            seconds[stage] += sec
    meta = {
        "format_version": FORMAT_VERSION,
        "status": "complete",
        "config": cfg.to_dict(),
        "config_digest": config_digest(cfg),
        "seed": cfg.seed,
        "versions": package_versions(),
        "counts": counts,
        "skipped": skipped,
        "skipped_meaning": {
            "outside_view": "clamp not in the image",
            "too_few_pixels": f"fewer than {cfg.label.min_pixels} visible pixels",
            "mostly_occluded": f"visible fraction below {cfg.label.min_visib_fract}",
            "scene_no_free_space": "object not placed: no collision-free spot left on the table",
            "scene_fell_off_table": "object removed: it left the table while settling",
        },
        "worker_seconds": {k: round(v, 3) for k, v in seconds.items()},
        **extra,
    }
    write_json_atomic(out / "dataset.json", meta, indent=2)
    return meta


Executor = Callable[[GenConfig, Path, list[tuple[int, str]], int], Iterator[SceneResult]]


def generate(
    cfg: GenConfig, out: Path, workers: int = 1, overwrite: bool = False, executor: Executor = run_local
) -> dict[str, Any]:
    """Generate (or finish) the dataset ``cfg`` in ``out``; returns dataset.json's content."""
    check_config(cfg)
    if workers < 1:
        raise DatagenError(f"--workers must be >= 1, got {workers}")
    if prepare_output(cfg, out, overwrite):
        print(f"datagen: {out} already holds this dataset, complete; nothing to do")
        return json.loads((out / "dataset.json").read_text())
    write_json_atomic(
        out / "dataset.json",
        {
            "format_version": FORMAT_VERSION,
            "status": "in_progress",
            "config": cfg.to_dict(),
            "config_digest": config_digest(cfg),
        },
        indent=2,
    )
    splits = split_of_scenes(cfg)
    done: list[SceneResult] = []
    todo: list[tuple[int, str]] = []
    for sid in range(cfg.scenes):
        shard = load_shard(out / PARTS / f"{sid:06d}.json")
        if shard is not None and shard.split == splits[sid] and shard_complete(shard, out):
            done.append(shard)
        else:
            todo.append((sid, splits[sid]))
    if done:
        print(f"datagen: resuming, {len(done)} of {cfg.scenes} scenes already done")
    t0 = time.perf_counter()
    with tqdm(total=len(todo) * cfg.views, unit="img", desc="datagen", dynamic_ncols=True) as bar:
        for res in executor(cfg, out, todo, workers):
            done.append(res)
            bar.update(len(res.images))
    wall = time.perf_counter() - t0
    n_new = len(todo) * cfg.views
    extra = {"last_run": {"workers": workers, "images": n_new, "wall_seconds": round(wall, 3)}}
    return merge(cfg, out, done, extra)
