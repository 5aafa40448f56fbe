"""Spread scene generation over a Ray cluster.

Each Ray actor owns one renderer (one SAPIEN scene, paying the first-frame
cost once) and returns a scene's labels and encoded PNG files to the driver,
which writes them.  Workers therefore need no shared filesystem, and the
output is byte-identical to a local run with the same arguments: a scene
depends only on ``(seed, scene_id)``.

Addresses (``--ray``):

- ``local``: start a private Ray instance on this machine (``ray.init()``);
- ``auto``: join the cluster this machine already belongs to;
- ``HOST:PORT`` or ``ray://HOST:PORT``: join that cluster.  The toolkit's
  code is shipped to the cluster as the job's working directory; the nodes
  need the Python packages of requirements.txt.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from datagen.config import GenConfig
from datagen.generate import DatasetError, SceneResult, make_renderer, render_scene, write_scene

REPO = Path(__file__).resolve().parents[1]
RUNTIME_EXCLUDES = [".venv", "data", "runs", "assets/generated", ".git", "*.rrd", "*.pt", "*.onnx"]


def check_address(address: str, timeout: float = 3.0) -> None:
    """Fail fast with DatasetError when ``HOST:PORT`` cannot be reached (``local``/``auto`` pass)."""
    if address in ("local", "auto"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise DatasetError(f"--ray {address!r} is not local, auto, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise DatasetError(f"--ray {address}: cannot reach a Ray cluster there ({exc.strerror or exc})") from exc


def connect(address: str, workers: int) -> bool:
    """Initialise Ray; returns True when this call started the instance (so it must shut it down)."""
    import ray

    check_address(address)
    if ray.is_initialized():
        return False
    try:
        if address == "local":
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(
                address=address,
                runtime_env={"working_dir": str(REPO), "excludes": RUNTIME_EXCLUDES},
                log_to_driver=False,
            )
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise DatasetError(f"--ray {address}: {str(exc).splitlines()[0]}") from exc
    return True


class _SceneWorker:
    """The body of a Ray actor: one renderer, many scenes."""

    def __init__(self, cfg: GenConfig, lp_threads: int) -> None:
        os.environ["LP_NUM_THREADS"] = str(lp_threads)
        self.cfg = cfg
        self.renderer = make_renderer(cfg)

    def build(self, scene_id: int, split: str) -> tuple[SceneResult, dict[str, bytes]]:
        return render_scene(self.cfg, scene_id, split, self.renderer)


def ray_executor(address: str) -> Any:
    """An executor for :func:`datagen.generate.generate` that runs scenes on Ray actors."""

    def run(cfg: GenConfig, out: Path, jobs: list[tuple[int, str]], workers: int) -> Iterator[SceneResult]:
        import ray

        started = connect(address, workers)
        try:
            n_actors = max(1, min(workers, len(jobs)))
            cpus = int(ray.cluster_resources().get("CPU", n_actors))
            threads = max(1, cpus // n_actors) if address == "local" else 1
            actor_cls = ray.remote(num_cpus=1)(_SceneWorker)
            actors = [actor_cls.remote(cfg, threads) for _ in range(n_actors)]  # type: ignore[attr-defined]
            pending: dict[Any, int] = {}
            queue = list(jobs)
            # two scenes in flight per actor keep it busy while the driver writes
            for k in range(min(len(queue), 2 * n_actors)):
                sid, split = queue.pop(0)
                pending[actors[k % n_actors].build.remote(sid, split)] = k % n_actors  # type: ignore[attr-defined]
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                ref = ready[0]
                actor = pending.pop(ref)
                try:
                    res, files = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    raise DatasetError(f"a Ray worker failed: {str(exc).splitlines()[0]}") from exc
                if queue:
                    sid, split = queue.pop(0)
                    pending[actors[actor].build.remote(sid, split)] = actor  # type: ignore[attr-defined]
                write_scene(out, res, files)
                yield res
        finally:
            if started:
                ray.shutdown()

    return run
