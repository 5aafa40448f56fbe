"""Independent jobs on a local process pool or on Ray, with the same results and dead workers replaced.

A job is a picklable argument for a worker's ``work`` method; a worker is a
class built once per process (it may hold a renderer, a detector ...), whose
``work(job)`` returns a picklable result.  Results depend on the job alone, so
where a job runs, and how often it was started, does not change them.

Faults: a pool worker that dies (killed, out of memory) breaks the pool; the
jobs that had not finished go to a fresh pool and the run goes on.  A Ray
actor that dies is restarted by Ray (``max_restarts=-1``) and its unfinished
task retried (``max_task_retries=-1``).  A job that keeps killing its workers
ends the run after :data:`MAX_POOL_RESTARTS` restarts.

Ray addresses:

- ``local``: a private Ray instance on this machine (``ray.init(address="local")``),
  even where another cluster runs or once ran (``/tmp/ray/ray_current_cluster``);
- ``auto``: the cluster this machine already belongs to;
- ``HOST:PORT`` or ``ray://HOST:PORT``: that cluster.  The toolkit's code travels
  as the job's working directory; the nodes need the packages of requirements.txt.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import socket
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from common.errors import InputError

REPO = Path(__file__).resolve().parents[1]
# gitignore syntax; the shipped detector weights (package data) travel with the code, other checkpoints do not
RUNTIME_EXCLUDES = [".venv", "data", "runs", ".git", "*.rrd", "*.pt", "*.onnx"]
RUNTIME_EXCLUDES += ["!/detector/weights/best.pt", "!/detector/weights/best.onnx"]
MAX_POOL_RESTARTS = 8
"""A local run gives up after its pool broke this many times."""


class ScaleOutError(InputError):
    """A bad Ray address or an unreachable cluster (bad input: one line, exit status 2)."""


class WorkersDied(RuntimeError):
    """Workers kept dying: a job crashes the process that runs it."""


# ------------------------------------------------------------------ local pool
_WORKER: dict[str, Any] = {}


def _die_with_parent() -> None:
    """Ask Linux to end this worker when the driver dies (a killed run leaves no orphans)."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


@contextlib.contextmanager
def _environment(env: dict[str, str]) -> Iterator[None]:
    """``env`` added to this process's environment for the block, so that processes started in it get it
    from their first instruction on: a library reads its thread count once, when it loads, and unpickling
    a worker's class loads numpy, torch and their BLAS before any initializer runs."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _init(make: Callable[..., Any], args: tuple[Any, ...], env: dict[str, str]) -> None:
    _die_with_parent()
    os.environ.update(env)
    _WORKER["worker"] = make(*args)


def _work(job: Any) -> Any:
    return _WORKER["worker"].work(job)


def run_pool(
    make: Callable[..., Any],
    args: tuple[Any, ...],
    jobs: Sequence[Any],
    workers: int,
    env: dict[str, str] | None = None,
    on_start: Callable[[list[int]], None] | None = None,
) -> Iterator[tuple[Any, Any]]:
    """``(job, make(*args).work(job))`` for every job, in completion order, from ``workers`` processes.

    Each worker process is a fresh interpreter (``spawn``: Vulkan and OpenMP
    state are not fork-safe) started with ``env`` added to its environment, as
    a Ray actor is: BLAS and OpenMP read their thread counts when they load,
    and a different count gives results that differ in the last bits.
    ``on_start`` receives the worker PIDs of each new pool.
    """
    pending = list(range(len(jobs)))
    restarts = 0
    while pending:
        ctx = mp.get_context("spawn")
        ex = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init, initargs=(make, args, env or {}))
        broken = False
        try:
            with _environment(env or {}):  # the workers start in the submits
                futures: dict[Future[Any], int] = {ex.submit(_work, jobs[i]): i for i in pending}
            if on_start is not None:
                on_start(sorted(ex._processes))  # the pids are only known to the executor
            while futures and not broken:
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for f in done:
                    i = futures.pop(f)
                    try:
                        result = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    pending.remove(i)
                    yield jobs[i], result
        finally:
            ex.shutdown(wait=False, cancel_futures=True)
        if broken:
            restarts += 1
            if restarts > MAX_POOL_RESTARTS:
                raise WorkersDied(f"the worker pool broke {restarts} times; {len(pending)} jobs left undone")


# ------------------------------------------------------------------------- Ray
def check_address(address: str, timeout: float = 3.0) -> None:
    """Fail fast with :class:`ScaleOutError` when ``HOST:PORT`` cannot be reached (``local``/``auto`` pass)."""
    if address in ("local", "auto"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ScaleOutError(f"--ray {address!r} is not local, auto, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ScaleOutError(f"--ray {address}: cannot reach a Ray cluster there ({exc.strerror or exc})") from exc


def connect(address: str, workers: int) -> bool:
    """Initialise Ray; returns True when this call started the connection (so it must shut it down)."""
    import ray

    check_address(address)
    if ray.is_initialized():
        return False
    try:
        if address == "local":
            ray.init(
                address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False
            )
        else:
            ray.init(
                address=address,
                runtime_env={"working_dir": str(REPO), "excludes": RUNTIME_EXCLUDES},
                log_to_driver=False,
            )
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise ScaleOutError(f"--ray {address}: {str(exc).splitlines()[0]}") from exc
    return True


class _Actor:
    """The body of a Ray actor: one worker object, many jobs."""

    def __init__(self, make: Callable[..., Any], args: tuple[Any, ...], env: dict[str, str]) -> None:
        os.environ.update(env)
        self.worker = make(*args)

    def work(self, job: Any) -> Any:
        return self.worker.work(job)

    def pid(self) -> int:
        return os.getpid()


def run_ray(
    address: str,
    make: Callable[..., Any],
    args: tuple[Any, ...],
    jobs: Sequence[Any],
    workers: int,
    env: dict[str, str] | None = None,
    on_start: Callable[[list[Any]], None] | None = None,
) -> Iterator[tuple[Any, Any]]:
    """As :func:`run_pool`, on ``workers`` Ray actors at ``address``; ``on_start`` gets the actor handles."""
    import ray

    started = connect(address, workers)
    try:
        n = max(1, min(workers, len(jobs)))
        actor_cls = ray.remote(num_cpus=1, max_restarts=-1, max_task_retries=-1)(_Actor)
        # the constructor's arguments are held here for the whole run: a restarted actor reads them
        # again, and Ray frees an object nobody references (large arguments live in the object store)
        held = [ray.put(make), ray.put(args), ray.put(env or {})]
        actors = [actor_cls.remote(*held) for _ in range(n)]  # type: ignore[attr-defined]
        if on_start is not None:
            on_start(actors)
        queue = list(range(len(jobs)))
        pending: dict[Any, tuple[int, int]] = {}  # ref -> (job index, actor index)
        for k in range(min(len(queue), 2 * n)):  # two jobs per actor keep it busy while the driver writes
            i = queue.pop(0)
            pending[actors[k % n].work.remote(jobs[i])] = (i, k % n)  # type: ignore[attr-defined]
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            i, a = pending.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayError as exc:
                raise WorkersDied(f"a Ray worker failed on job {i}: {str(exc).splitlines()[0]}") from exc
            if queue:
                j = queue.pop(0)
                pending[actors[a].work.remote(jobs[j])] = (j, a)  # type: ignore[attr-defined]
            yield jobs[i], result
    finally:
        if started:
            ray.shutdown()
