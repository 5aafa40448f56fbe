from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from detector.checkpoint import load_checkpoint

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_torchrun_trains_with_two_processes_without_code_changes(toy_data: Path, tmp_path: Path) -> None:
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent)) or shutil.which("torchrun")
    if torchrun is None:
        pytest.skip("torchrun is not installed beside this Python")
    out = tmp_path / "ddp"
    cmd = [torchrun, "--standalone", "--nproc_per_node", "2", "-m", "detector", "train", "--data", str(toy_data)]
    cmd += ["--out", str(out), "--epochs", "1", "--batch", "4", "--imgsz", "128x96", "--workers", "0", "--threads", "1"]
    cmd += ["--no-progress", "--set", "train.bn_calib_images=4"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((out / "args.json").read_text())["world_size"] == 2
    assert proc.stderr.count("detector: done:") == 1  # rank 0 alone reports and writes
    ckpt = load_checkpoint(out / "last.pt")
    assert ckpt["state"]["epoch"] == 1 and ckpt["state"]["history"][0]["epoch"] == 1
    assert not any(k.startswith("module.") for k in ckpt["weights"])
