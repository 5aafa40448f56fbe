"""Sessions: a recorder with its world, camera estimator and rerun session recording, run headless or served."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from common.files import check_writable
from recorder.config import RecorderConfig
from recorder.display import InformationDisplay
from recorder.inputs import Script
from recorder.session import DemoRecorder, build_world, recorder_config
from recorder.vision import build_estimator


def session_path(out: Path) -> Path:
    """``out/session_<NNN>.rrd``, the next free number."""
    n = 0
    while (out / f"session_{n:03d}.rrd").exists():
        n += 1
    return out / f"session_{n:03d}.rrd"


@contextmanager
def recorder_session(
    cfg: RecorderConfig, out: Path, calibration: Path | None, terminal: bool = True
) -> Iterator[DemoRecorder]:
    """A recorder on the demo's world of ``cfg.seed``, saving into ``out``, its session recorded to rerun.

    The camera is calibrated into ``calibration`` (default ``out/calibration``; reused when done before).
    """
    from common.recording import rerun_recording

    out = Path(out)
    check_writable(out / "x", overwrite=True, what="output folder")
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file, expected a folder")
    out.mkdir(parents=True, exist_ok=True)
    display = InformationDisplay(sys.stdout if terminal else None)
    display.log(
        0.0, "recorder", f"calibrating the camera ({cfg.calibration_poses} chessboard poses) and loading the detector"
    )
    estimator = build_estimator(calibration or out / "calibration", cfg.calibration_poses, cfg.calibration_seed)
    world = build_world(cfg.seed, cfg.depth_noise)
    with rerun_recording(session_path(out), "tidybot-recorder", overwrite=False) as rec:
        display.rec = rec
        yield DemoRecorder(world, estimator, out, cfg, display)
        display.rec = None


def run_script_session(cfg: RecorderConfig, script: Script, out: Path, calibration: Path | None = None) -> list[Path]:
    """Run ``script`` headless into ``out``; the demonstrations it saved."""
    with recorder_session(recorder_config(cfg, script), out, calibration) as rec:
        rec.run_script(script)
        return list(rec.logger.saved)
