"""``python -m demo bench``: many independent episodes of the whole task, and what went wrong, by cause.

Episode ``k`` of a bench with seed ``S`` is the episode of :class:`~demo.pipeline.DemoConfig`
with ``seed = episode_seed(S, k)``, ``scene="task"`` and the bin on the side
``--bin-side`` names (``random``: drawn from ``(S, k)``).  The skills are
taught once per bench (teacher seed ``S``, the bin on the right) and shared.

Files::

    DIR/bench.json                    settings, status, totals (written after every episode)
    DIR/skills/                       the demonstrations and skill files
    DIR/episodes/<k:04d>/report.json  one episode (written last: its presence means "done")
    DIR/episodes/<k:04d>/handeye.json that episode's calibration

An episode depends only on its settings, so a bench gives the same results
whether its episodes ran in this process's pool or on Ray, all at once or
resumed after a kill (``--resume`` runs only the episodes without a report).
Wall-clock figures are the exception.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from common.errors import InputError
from common.files import write_json_atomic
from demo.accounting import LEFT_CAUSES, OUTCOMES, left_cause
from demo.pipeline import DemoConfig, run_episode
from demo.planning import PLANNERS
from demo.skills import Skills, load_skills, teach
from demo.teacher import TeacherConfig
from sim import workcell as wc

FORMAT_VERSION = 1
BIN_CHOICES = (*wc.BIN_SIDES, "random")
EPISODE_THREADS = 1
"""Torch, OpenMP and lavapipe threads of one episode: fixed, so that its numbers do not depend on the machine's
core count or on how many episodes run side by side."""


class BenchError(InputError):
    """Bad arguments or an unusable output folder (one line, exit status 2)."""


@dataclass(frozen=True)
class BenchConfig:
    """Everything that changes a bench's results."""

    episodes: int = 200
    seed: int = 0
    bin_side: str = "random"  # right | left | random
    planner: str = "via"  # one of demo.planning.PLANNERS
    min_clamps: int = 5
    max_clamps: int = 7
    calibration_poses: int = 12

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def check_config(cfg: BenchConfig) -> None:
    """Raise :class:`BenchError` naming the first value out of range."""
    if cfg.episodes < 1:
        raise BenchError(f"--episodes must be >= 1, got {cfg.episodes}")
    if cfg.bin_side not in BIN_CHOICES:
        raise BenchError(f"--bin-side must be one of {', '.join(BIN_CHOICES)}, got {cfg.bin_side!r}")
    if cfg.planner not in PLANNERS:
        raise BenchError(f"--planner must be one of {', '.join(PLANNERS)}, got {cfg.planner!r}")
    if not 1 <= cfg.min_clamps <= cfg.max_clamps <= 12:
        raise BenchError(f"clamps must satisfy 1 <= MIN <= MAX <= 12, got {cfg.min_clamps}-{cfg.max_clamps}")
    if cfg.calibration_poses < 4:
        raise BenchError(f"--calibration-poses must be >= 4, got {cfg.calibration_poses}")


def config_digest(cfg: BenchConfig) -> str:
    """Short hash of everything that changes the results."""
    return hashlib.sha256(json.dumps(cfg.to_dict(), sort_keys=True).encode()).hexdigest()[:16]


def episode_seed(seed: int, k: int) -> int:
    """The seed of episode ``k``: a 31-bit number drawn from ``(seed, k)``."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0] >> 1)


def episode_config(cfg: BenchConfig, k: int) -> DemoConfig:
    """The settings of episode ``k``."""
    side = cfg.bin_side
    if side == "random":
        side = wc.BIN_SIDES[int(np.random.default_rng([cfg.seed, k, 1]).integers(2))]
    return DemoConfig(
        seed=episode_seed(cfg.seed, k),
        min_clamps=cfg.min_clamps,
        max_clamps=cfg.max_clamps,
        scene="task",
        bin_side=side,
        planner=cfg.planner,
        calibration_poses=cfg.calibration_poses,
        calibration_pictures=False,  # the worker keeps only handeye.json of its scratch folder
    )


# ---------------------------------------------------------------- worker side
def thread_env() -> dict[str, str]:
    """Environment of an episode worker (set before its libraries start their thread pools)."""
    n = str(EPISODE_THREADS)
    return {"OMP_NUM_THREADS": n, "OPENBLAS_NUM_THREADS": n, "MKL_NUM_THREADS": n, "LP_NUM_THREADS": n}


class EpisodeWorker:
    """Runs episodes in a scratch folder and hands back what the driver writes."""

    def __init__(self, skills: Skills) -> None:
        import torch

        torch.set_num_threads(EPISODE_THREADS)
        self.skills = skills

    def work(self, job: tuple[int, DemoConfig]) -> dict[str, Any]:
        k, cfg = job
        with tempfile.TemporaryDirectory(prefix=f"episode{k:04d}-") as tmp:
            report, _ = run_episode(cfg, Path(tmp), self.skills)
            handeye = (Path(tmp) / "calibration" / "handeye.json").read_text()
        return {"k": k, "report": report.to_dict(), "handeye": handeye}


# ---------------------------------------------------------------- driver side
def episode_dir(out: Path, k: int) -> Path:
    return out / "episodes" / f"{k:04d}"


def prepare_output(cfg: BenchConfig, out: Path, resume: bool, overwrite: bool) -> None:
    """Make ``out`` ready: refuse a folder holding another bench (or anything else) unless told."""
    meta = out / "bench.json"
    if out.exists() and not out.is_dir():
        raise BenchError(f"--out {out} exists and is not a folder")
    if overwrite and out.exists():
        for sub in ("episodes", "skills", "bench.json"):
            p = out / sub
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
    elif meta.exists():
        try:
            digest = json.loads(meta.read_text()).get("config_digest")
        except (OSError, json.JSONDecodeError) as exc:
            raise BenchError(f"{meta} is unreadable ({exc}); pass --overwrite to start again") from exc
        if not resume:
            raise BenchError(f"{out} holds a bench already; pass --resume to continue it or --overwrite to replace it")
        if digest != config_digest(cfg):
            raise BenchError(f"{out} holds a bench with other settings; choose another --out or pass --overwrite")
    elif out.exists() and any(out.iterdir()):
        raise BenchError(f"--out {out} is not empty and holds no bench.json; choose an empty folder or --overwrite")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BenchError(f"--out {out} cannot be created ({exc.strerror})") from exc


def finished(out: Path, cfg: BenchConfig) -> dict[int, dict[str, Any]]:
    """The episodes already written (their reports, by index), checked against their settings."""
    done = {}
    for k in range(cfg.episodes):
        path = episode_dir(out, k) / "report.json"
        try:
            report = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if report.get("seed") == episode_config(cfg, k).seed:
            done[k] = report
    return done


def summarise(cfg: BenchConfig, reports: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """bench.json's totals over the finished episodes."""
    eps = [reports[k] for k in sorted(reports)]
    clamps = sum(r["clamps"] for r in eps)
    reachable = sum(r["reachable"] for r in eps)
    placed = sum(r["placed"] for r in eps)
    placed_reachable = sum(r["placed_reachable"] for r in eps)
    failures: Counter[str] = Counter({name: 0 for name in OUTCOMES if name != "placed"})
    out_of_reach = 0  # attempts on clamps no grasp reaches: the robot cannot know, the bench does not blame it
    left: Counter[str] = Counter({cause: 0 for cause in LEFT_CAUSES})  # reachable clamps not in the bin, why
    for r in eps:
        unreachable = {c["name"] for c in r["clamp_records"] if not c["reachable"]}
        for a in r["attempts"]:
            if a["target"] in unreachable and a["outcome"] == "path_unreachable":
                out_of_reach += 1
            elif a["outcome"] != "placed":
                failures[a["outcome"]] += 1
            failures["disturbed"] += len(a["disturbed"])
        for c in r["clamp_records"]:
            if c["reachable"] and c["left"] in ("not_detected", "timeout"):
                failures[c["left"]] += 1
            if cause := left_cause(c):
                left[cause] += 1
    wall = sum(r["wall_seconds"] for r in eps)
    calibration = sum(r.get("calibration_seconds", 0.0) for r in eps)
    sim = sum(r["sim_seconds"] for r in eps)
    return {
        "episodes": len(eps),
        "seed": cfg.seed,
        "bin_side": cfg.bin_side,
        "planner": cfg.planner,
        "clamps": clamps,
        "reachable": reachable,
        "unreachable_fraction": round(1 - reachable / clamps, 4) if clamps else 0.0,
        "placed": placed,
        "placed_reachable": placed_reachable,
        "success_rate": round(placed_reachable / reachable, 4) if reachable else 0.0,
        "cleared_episodes": sum(r["placed_reachable"] == r["reachable"] for r in eps),
        "failures": dict(failures),
        "left_on_table": dict(left),
        "attempts_out_of_reach": out_of_reach,
        "checks": check_counts(eps),
        "wall_seconds_per_clamp": round(wall / clamps, 2) if clamps else 0.0,
        "calibration_seconds_per_clamp": round(calibration / clamps, 2) if clamps else 0.0,
        "sim_seconds_per_clamp": round(sim / clamps, 2) if clamps else 0.0,
        "per_episode": [
            {
                "episode": k,
                "seed": reports[k]["seed"],
                "bin_side": reports[k]["bin_side"],
                "clamps": reports[k]["clamps"],
                "reachable": reports[k]["reachable"],
                "placed": reports[k]["placed"],
                "attempts": [a["outcome"] for a in reports[k]["attempts"]],
            }
            for k in sorted(reports)
        ],
    }


def check_counts(reports: list[dict[str, Any]]) -> dict[str, int]:
    """The hand's checks of doubtful targets over ``reports``: how many, how many it refused, and how many
    of those were clamps after all (from the truth each check's look was recorded with)."""
    looks = [L for r in reports for L in r["looks"] if L.get("camera") == "check"]
    refused = [L for L in looks if not L["confirmed"]]
    clamps = sum(c["left"] == "refused" for r in reports for c in r["clamp_records"])
    return {"looks": len(looks), "refused": len(refused), "refused_clamps": clamps}


Executor = Callable[[Skills, list[tuple[int, DemoConfig]], int], Iterator[tuple[Any, dict[str, Any]]]]


def local_executor(on_start: Callable[[list[Any]], None] | None = None) -> Executor:
    """Episodes on a local pool of worker processes."""
    from common.scaleout import run_pool

    def run(skills: Skills, jobs: list[tuple[int, DemoConfig]], workers: int) -> Iterator[tuple[Any, dict[str, Any]]]:
        return run_pool(EpisodeWorker, (skills,), jobs, workers, thread_env(), on_start)

    return run


def ray_executor(address: str, on_start: Callable[[list[Any]], None] | None = None) -> Executor:
    """Episodes on Ray actors at ``address`` (see :mod:`common.scaleout`)."""
    from common.scaleout import run_ray

    def run(skills: Skills, jobs: list[tuple[int, DemoConfig]], workers: int) -> Iterator[tuple[Any, dict[str, Any]]]:
        return run_ray(address, EpisodeWorker, (skills,), jobs, workers, thread_env(), on_start)

    return run


def skills_for(cfg: BenchConfig, out: Path) -> Skills:
    """The bench's skills: taught once (teacher seed = the bench seed), then read back."""
    folder = out / "skills"
    stamp = folder / "teacher.json"
    if stamp.exists() and json.loads(stamp.read_text()) == {"seed": cfg.seed}:
        return load_skills(folder)
    skills = teach(folder, TeacherConfig(seed=cfg.seed))
    write_json_atomic(stamp, {"seed": cfg.seed})
    return skills


def write_summary(cfg: BenchConfig, out: Path, reports: dict[int, dict[str, Any]], status: str) -> dict[str, Any]:
    summary = {
        "format_version": FORMAT_VERSION,
        "status": status,
        "config": cfg.to_dict(),
        "config_digest": config_digest(cfg),
        **summarise(cfg, reports),
    }
    write_json_atomic(out / "bench.json", summary, indent=2)
    return summary


def bench(
    cfg: BenchConfig,
    out: Path,
    workers: int = 1,
    executor: Executor | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or finish) the bench ``cfg`` into ``out``; returns bench.json's content."""
    check_config(cfg)
    if workers < 1:
        raise BenchError(f"--workers must be >= 1, got {workers}")
    prepare_output(cfg, out, resume, overwrite)
    reports = finished(out, cfg)
    write_summary(cfg, out, reports, "in_progress")
    todo = [(k, episode_config(cfg, k)) for k in range(cfg.episodes) if k not in reports]
    if reports and progress:
        print(f"demo bench: resuming, {len(reports)} of {cfg.episodes} episodes already done")
    skills = skills_for(cfg, out)
    run = executor or local_executor()
    t0 = time.perf_counter()
    with tqdm(total=len(todo), unit="episode", desc="demo bench", disable=not progress, dynamic_ncols=True) as bar:
        for _, result in run(skills, todo, min(workers, max(1, len(todo)))) if todo else ():
            k = result["k"]
            write_json_atomic(episode_dir(out, k) / "handeye.json", json.loads(result["handeye"]), indent=2)
            write_json_atomic(episode_dir(out, k) / "report.json", result["report"], indent=2)
            reports[k] = result["report"]
            summary = write_summary(cfg, out, reports, "in_progress")
            bar.set_postfix(success=f"{summary['success_rate']:.3f}", cleared=summary["cleared_episodes"])
            bar.update(1)
    summary = write_summary(cfg, out, reports, "complete")
    wall = time.perf_counter() - t0
    run_clamps = sum(reports[k]["clamps"] for k, _ in todo)
    summary["last_run"] = {
        "workers": workers,
        "episodes": len(todo),
        "wall_seconds": round(wall, 1),
        # the bench's own time per clamp: with K workers about 1 / K of an episode's wall per clamp
        "wall_seconds_per_clamp": round(wall / run_clamps, 2) if run_clamps else 0.0,
    }
    write_json_atomic(out / "bench.json", summary, indent=2)
    return summary


def format_summary(s: dict[str, Any]) -> str:
    """The bench's headline figures, a few lines."""
    fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items() if v) or "none"
    lines = [
        f"demo bench: {s['episodes']} episodes (seed {s['seed']}, bin {s['bin_side']}, planner {s['planner']})",
        f"  {s['placed_reachable']} of {s['reachable']} reachable clamps in the bin "
        f"({100 * s['success_rate']:.1f} %);"
        f" {s['cleared_episodes']} of {s['episodes']} tables cleared;"
        f" {s['clamps'] - s['reachable']} of {s['clamps']} clamps out of reach",
        f"  failures: {fails}",
        f"  {s['wall_seconds_per_clamp']:.2f} s wall per clamp in its episode "
        f"({s['calibration_seconds_per_clamp']:.2f} s of it the episode's calibration), "
        f"{s['sim_seconds_per_clamp']:.1f} s simulated",
    ]
    run = s.get("last_run")
    if run and run["episodes"]:
        lines.append(
            f"  this run: {run['episodes']} episodes on {run['workers']} workers in {run['wall_seconds']:.0f} s, "
            f"{run['wall_seconds_per_clamp']:.2f} s of the bench's time per clamp"
        )
    return "\n".join(lines)
