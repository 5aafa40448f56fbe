"""The bench: small real episodes, the same results from the pool, from Ray, after a kill and after dead workers."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from demo.__main__ import main
from demo.bench import BenchConfig, bench, episode_config, local_executor, ray_executor
from tests.conftest import REPO

TINY = BenchConfig(episodes=2, seed=7, bin_side="random", min_clamps=1, max_clamps=2, calibration_poses=6)
"""Two episodes of one or two clamps: a minute or two on two cores."""


def results(out: Path) -> list[dict[str, Any]]:
    """Every episode's report without its wall-clock figures (which no two runs share)."""
    reports = []
    for path in sorted((out / "episodes").glob("*/report.json")):
        report = json.loads(path.read_text())
        report.pop("wall_seconds")
        report.pop("calibration_seconds")
        for a in report["attempts"]:
            a.pop("wall_seconds")
        reports.append(report)
    return reports


@pytest.fixture(scope="module")
def pool_bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bench") / "pool"
    bench(TINY, out, workers=2, progress=False)
    return out


@pytest.fixture
def scratch(monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A private TMPDIR for the workers (short: Ray puts its sockets there too), so that the test sees
    their episodes' scratch folders appear."""
    folder = Path(tempfile.mkdtemp(prefix="tb", dir="/tmp"))
    monkeypatch.setenv("TMPDIR", str(folder))
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def kill_mid_episode(scratch: Path, pid_of: Callable[[], int]) -> threading.Thread:
    """From a thread: once a worker has begun an episode (its scratch folder exists), SIGKILL ``pid_of()``."""

    def run() -> None:
        while not list(scratch.glob("episode*")):
            time.sleep(0.05)
        time.sleep(1.0)  # into the calibration
        os.kill(pid_of(), signal.SIGKILL)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
def test_the_bench_writes_every_episode_and_its_totals(pool_bench: Path) -> None:
    summary = json.loads((pool_bench / "bench.json").read_text())
    assert summary["status"] == "complete" and summary["episodes"] == 2
    assert [e["seed"] for e in summary["per_episode"]] == [episode_config(TINY, k).seed for k in range(2)]
    reports = results(pool_bench)
    assert summary["clamps"] == sum(r["clamps"] for r in reports)
    assert summary["placed"] == sum(r["placed"] for r in reports) <= summary["clamps"]
    assert set(summary["failures"]) == {
        "not_detected", "false_detection", "pose_error", "path_unreachable", "grasp_missed", "slipped",
        "dropped_outside_bin", "disturbed", "timeout",
    }  # fmt: skip
    assert set(summary["left_on_table"]) == {"hidden", "not_detected", "refused", "given_up", "timeout", "lost"}
    checks = [L for r in reports for L in r["looks"] if L.get("camera") == "check"]
    assert summary["checks"]["looks"] == len(checks)
    assert summary["checks"]["refused"] == sum(not L["confirmed"] for L in checks)
    left = sum(c["reachable"] and not c["placed"] for r in reports for c in r["clamp_records"])
    assert sum(summary["left_on_table"].values()) == left
    # every episode calibrates its camera, inside its wall time; the bench's own time per clamp is the last run's
    assert 0.0 < summary["calibration_seconds_per_clamp"] < summary["wall_seconds_per_clamp"]
    assert summary["last_run"]["episodes"] == 2 and summary["last_run"]["wall_seconds_per_clamp"] > 0.0
    for r in reports:
        assert r["scene"] == "task" and 1 <= r["clamps"] <= 2
        assert r["attempts"], "every episode tried at least once"
        assert (pool_bench / "episodes" / f"{reports.index(r):04d}" / "handeye.json").exists()


@pytest.mark.slow
def test_ray_gives_the_results_of_the_pool(pool_bench: Path, tmp_path: Path) -> None:
    bench(TINY, tmp_path / "ray", workers=2, executor=ray_executor("local"), progress=False)
    assert results(tmp_path / "ray") == results(pool_bench)


@pytest.mark.slow
def test_a_killed_pool_worker_is_replaced_and_the_results_do_not_change(
    pool_bench: Path, tmp_path: Path, scratch: Path
) -> None:
    pools: list[list[int]] = []

    def on_start(workers: list[int]) -> None:
        pools.append(workers)
        if len(pools) == 1:  # the first pool loses a worker mid-episode; its replacement is left alone
            kill_mid_episode(scratch, lambda: workers[0])

    bench(TINY, tmp_path / "killed", workers=2, executor=local_executor(on_start), progress=False)
    assert len(pools) == 2, "the pool was rebuilt once"
    assert results(tmp_path / "killed") == results(pool_bench)


@pytest.mark.slow
def test_a_killed_ray_actor_is_replaced_and_the_results_do_not_change(
    pool_bench: Path, tmp_path: Path, scratch: Path
) -> None:
    import ray

    killed: list[int] = []

    def on_start(actors: list[Any]) -> None:
        killed.append(ray.get(actors[0].pid.remote()))  # asked now: a busy actor answers only after its episode
        kill_mid_episode(scratch, lambda: killed[0])

    bench(TINY, tmp_path / "ray-killed", workers=2, executor=ray_executor("local", on_start), progress=False)
    assert killed
    assert results(tmp_path / "ray-killed") == results(pool_bench)


@pytest.mark.slow
def test_a_killed_bench_resumes_where_it_stopped(pool_bench: Path, tmp_path: Path) -> None:
    out = tmp_path / "resumed"
    args = ["-m", "demo", "bench", "--episodes", "2", "--seed", "7", "--clamps", "1-2", "--calibration-poses", "6"]
    proc = subprocess.Popen([sys.executable, *args, "--out", str(out), "--no-progress"], cwd=REPO)
    first = out / "episodes" / "0000" / "report.json"
    while not first.exists() and proc.poll() is None:
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.exists() and not (out / "episodes" / "0001" / "report.json").exists()
    assert json.loads((out / "bench.json").read_text())["status"] == "in_progress"
    assert main(["bench", *args[3:], "--out", str(out), "--no-progress"]) == 2  # it holds a bench: refused
    summary = bench(TINY, out, workers=1, resume=True, progress=False)
    assert summary["status"] == "complete" and summary["last_run"]["episodes"] == 1
    assert results(out) == results(pool_bench)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--episodes", "0"], "argument --episodes: expected an integer >= 1, got '0' (see --help)"),
        (["--workers", "0"], "argument --workers: expected an integer >= 1, got '0' (see --help)"),
        (["--bin-side", "up"], "argument --bin-side: invalid choice: 'up' (choose from 'right', 'left', 'random')"),
        (["--planner", "rrt"], "argument --planner: invalid choice: 'rrt' (choose from 'via', 'vanilla')"),
        (["--clamps", "3-1"], "argument --clamps: expected MIN-MAX with 1 <= MIN <= MAX <= 12 (like 5-7), got '3-1'"),
        (["--calibration-poses", "2"], "argument --calibration-poses: expected an integer >= 4, got '2'"),
        (["--ray", "nonsense"], "is not local, auto, HOST:PORT"),
        (["--ray", "127.0.0.1:1"], "cannot reach a Ray cluster"),
    ],
)
def test_bad_bench_arguments_are_one_line_errors(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str], message: str
) -> None:
    try:
        code = main(["bench", "--out", str(tmp_path / "b"), *args])
    except SystemExit as exc:  # argparse refuses a value while parsing
        code = exc.code  # type: ignore[assignment]
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("python -m demo bench: error: ") and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "b").exists()


def test_an_out_folder_with_other_files_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["bench", "--out", str(tmp_path), "--episodes", "1"]) == 2
    assert "not empty and holds no bench.json" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine"
