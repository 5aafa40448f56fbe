"""Ray scale-out: a local Ray instance produces the very dataset the local pool does."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from datagen.__main__ import main
from datagen.config import SPLIT_NAMES
from datagen.generate import DatagenError, generate, run_local
from datagen.scaleout import check_address, ray_executor

from .conftest import SMALL


@pytest.mark.slow
def test_ray_gives_the_same_labels_and_images_as_the_local_pool(small_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "ray"
    generate(SMALL, out, workers=2, executor=ray_executor("local"))
    for split in SPLIT_NAMES:
        a = json.loads((out / "annotations" / f"{split}.json").read_text())
        b = json.loads((small_dataset / "annotations" / f"{split}.json").read_text())
        assert a == b
        for im in a["images"]:
            assert (out / im["file_name"]).read_bytes() == (small_dataset / im["file_name"]).read_bytes()


@pytest.mark.parametrize("address", ["nonsense", "host:notaport", "ray://:10001"])
def test_malformed_addresses_are_refused(address: str) -> None:
    with pytest.raises(DatagenError, match="is not local, auto, HOST:PORT"):
        check_address(address)


def test_an_unreachable_cluster_is_a_one_line_error_with_status_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code = main(["--out", str(tmp_path / "o"), "--scenes", "1", "--ray", "127.0.0.1:1"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "cannot reach a Ray cluster" in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_an_unknown_renderer_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path / "o"), "--scenes", "1", "--renderer", "blender"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "argument --renderer: invalid choice: 'blender' (choose from 'sapien', 'pyrender')" in err
    assert not (tmp_path / "o").exists()


def labels_and_images(out: Path) -> tuple[list[dict], dict[str, bytes]]:
    """Every split's annotation file, and every image's bytes by file name."""
    anns = [json.loads((out / "annotations" / f"{s}.json").read_text()) for s in SPLIT_NAMES]
    images = {im["file_name"]: (out / im["file_name"]).read_bytes() for a in anns for im in a["images"]}
    return anns, images


def kill_after_first_scene(out: Path, pid_of: Callable[[], int]) -> threading.Thread:
    """From a thread: once the first scene's shard is written (others are in flight), SIGKILL ``pid_of()``."""

    def run() -> None:
        while not list((out / ".parts").glob("*.json")):
            time.sleep(0.05)
        os.kill(pid_of(), signal.SIGKILL)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
def test_a_killed_pool_worker_is_replaced_and_the_dataset_does_not_change(small_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    pools: list[list[int]] = []

    def on_start(pids: list[int]) -> None:
        pools.append(pids)
        if len(pools) == 1:
            kill_after_first_scene(out, lambda: pids[0])

    def executor(cfg, out_, jobs, workers):  # type: ignore[no-untyped-def]
        return run_local(cfg, out_, jobs, workers, on_start)

    generate(SMALL, out, workers=2, executor=executor)
    assert len(pools) == 2, "the pool was rebuilt once"
    assert labels_and_images(out) == labels_and_images(small_dataset)


@pytest.mark.slow
def test_a_killed_ray_actor_is_replaced_and_the_dataset_does_not_change(small_dataset: Path, tmp_path: Path) -> None:
    import ray

    out = tmp_path / "ray-killed"
    pid: list[int] = []

    def on_start(actors: list) -> None:
        pid.append(ray.get(actors[0].pid.remote()))
        kill_after_first_scene(out, lambda: pid[0])

    generate(SMALL, out, workers=2, executor=ray_executor("local", on_start))
    assert pid
    assert labels_and_images(out) == labels_and_images(small_dataset)


@pytest.mark.slow
def test_a_real_ray_cluster_and_then_a_private_local_instance(small_dataset: Path, tmp_path: Path) -> None:
    """``ray start --head`` is a real cluster to join by address; after ``ray stop`` it leaves
    /tmp/ray/ray_current_cluster behind, and ``--ray local`` must still start its own instance."""
    ray_cli = str(Path(sys.executable).with_name("ray"))
    port = "6391"
    started = subprocess.run(
        [ray_cli, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert started.returncode == 0, started.stderr[-2000:]
    try:
        generate(SMALL, tmp_path / "cluster", workers=2, executor=ray_executor(f"127.0.0.1:{port}"))
    finally:
        subprocess.run([ray_cli, "stop", "--force"], capture_output=True, timeout=120)
    assert labels_and_images(tmp_path / "cluster")[0] == labels_and_images(small_dataset)[0]
    generate(SMALL, tmp_path / "local", workers=2, executor=ray_executor("local"))
    assert labels_and_images(tmp_path / "local") == labels_and_images(small_dataset)
