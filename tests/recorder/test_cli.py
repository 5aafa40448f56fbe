"""``python -m recorder``: bad input is one line on stderr and exit status 2, before any world is built."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO


def recorder(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "recorder", *args], cwd=REPO, capture_output=True, text=True, timeout=60
    )


def test_a_malformed_script_is_one_line_and_status_2(tmp_path: Path) -> None:
    script = tmp_path / "s.json"
    script.write_text('{"entries": [{"t": 0, "event": "jump"}]}')
    done = recorder("script", "--script", str(script), "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert done.stderr == (
        f"python -m recorder script: error: script {script}: entry 0: unknown event 'jump'; expected one of "
        "prepare, start, pause, resume, stop, save, discard, reset, visualise, teach, hold, open, close\n"
    )
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("port", ["0", "70000", "http"])
def test_a_bad_port_is_a_usage_error(port: str) -> None:
    done = recorder("gui", "--port", port)
    assert done.returncode == 2
    assert done.stderr.startswith("python -m recorder gui: error: argument --port: expected an integer in 1..65535")
    assert done.stderr.count("\n") == 1


def test_an_output_that_is_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    script = REPO / "recorder" / "scripts" / "pick.json"
    done = recorder("record", "--script", str(script), "--out", str(tmp_path / "f"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "is a file" in done.stderr


KILL_SCRIPT = {"skill": "probe", "entries": [
    {"t": 0.0, "event": "prepare"}, {"t": 1.5, "event": "teach"}, {"t": 1.5, "event": "start"},
    {"t": 1.6, "hand": {"force": [0, 0, 5]}}, {"t": 2.6, "hand": None},
    {"t": 2.7, "event": "stop"}, {"t": 2.7, "event": "save"},
    {"t": 2.8, "event": "start"}, {"t": 2.9, "hand": {"force": [0, 0, -2]}}, {"t": 2.9, "hand": None},
    {"t": 600.0, "event": "stop"}, {"t": 600.0, "event": "save"},
]}  # fmt: skip


@pytest.mark.slow
def test_a_kill_while_recording_loses_nothing_saved_before(
    tmp_path: Path, estimator: object, calibration_dir: Path
) -> None:
    import json
    import os
    import signal
    import time

    from learning.demonstrations import read_demonstrations

    script = tmp_path / "kill.json"
    script.write_text(json.dumps(KILL_SCRIPT))
    out = tmp_path / "out"
    args = ["record", "--script", str(script), "--out", str(out), "--calibration", str(calibration_dir)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "recorder", *args, "--calibration-poses", "6"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while not (out / "probe_000.csv").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert (out / "probe_000.csv").exists(), proc.communicate(timeout=10)[0][-2000:]
        time.sleep(1.0)  # recording the second take now
        assert proc.poll() is None
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    demos, _ = read_demonstrations(out)
    assert [d.name for d in demos] == ["probe_000"]
    assert demos[0].positions[-1, 2] - demos[0].positions[0, 2] == pytest.approx(0.05, abs=3e-3)
    assert not list(out.glob("probe_001*"))
