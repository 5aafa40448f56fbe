"""Spread scene generation over a Ray cluster (see :mod:`common.scaleout` for the addresses).

Each Ray actor owns one renderer (one SAPIEN scene, paying the first-frame
cost once) and returns a scene's labels and encoded PNG files to the driver,
which writes them.  Workers therefore need no shared filesystem, and the
output is byte-identical to a local run with the same arguments: a scene
depends only on ``(seed, scene_id)``.  An actor that dies is restarted and its
scene rendered again.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from common import scaleout
from datagen.config import GenConfig
from datagen.generate import DatagenError, SceneResult, make_renderer, render_scene, write_scene


def check_address(address: str) -> None:
    """Fail fast with DatagenError when ``HOST:PORT`` cannot be reached (``local``/``auto`` pass)."""
    try:
        scaleout.check_address(address)
    except scaleout.ScaleOutError as exc:
        raise DatagenError(str(exc)) from None


class SceneRenderer:
    """The body of a Ray actor: one renderer, many scenes, nothing written."""

    def __init__(self, cfg: GenConfig) -> None:
        self.cfg = cfg
        self.renderer = make_renderer(cfg)

    def work(self, job: tuple[int, str]) -> tuple[SceneResult, dict[str, bytes]]:
        return render_scene(self.cfg, job[0], job[1], self.renderer)


def ray_executor(address: str, on_start: Callable[[list[Any]], None] | None = None) -> Any:
    """An executor for :func:`datagen.generate.generate` that runs scenes on Ray actors."""

    def run(cfg: GenConfig, out: Path, jobs: list[tuple[int, str]], workers: int) -> Iterator[SceneResult]:
        try:
            results = scaleout.run_ray(address, SceneRenderer, (cfg,), jobs, workers, {"LP_NUM_THREADS": "1"}, on_start)
            for _, (res, files) in results:
                write_scene(out, res, files)
                yield res
        except scaleout.ScaleOutError as exc:
            raise DatagenError(str(exc)) from None
        except scaleout.WorkersDied as exc:
            raise DatagenError(str(exc)) from exc

    return run
