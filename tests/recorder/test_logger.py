"""The Data Logger: fixed-rate sampling, the atomic save that never overwrites, the views."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from common.files import OutputExistsError
from learning.demonstrations import read_demonstration, read_demonstrations
from recorder.config import LoggerConfig
from recorder.fsm import InvalidTransition
from recorder.logger import DemonstrationLogger, next_stem, save_take
from recorder.vision import SceneFrames, SeenClamp


def pose(x: float) -> np.ndarray:
    T = np.diag([1.0, -1.0, -1.0, 1.0])  # hand down
    T[:3, 3] = [x, 0.1, 0.3]
    return T


def recorded(folder: Path) -> DemonstrationLogger:
    """A logger that recorded 0.5 s of a TCP moving 0.1 m/s along x, offered 240 samples a second."""
    log = DemonstrationLogger(folder, LoggerConfig(rate_hz=60.0, skill="pick"))
    T_clamp = np.eye(4)
    T_clamp[:3, 3] = [0.45, 0.1, 0.012]
    log.handle("prepare", 1.0)
    log.prepared(SceneFrames([SeenClamp(T_clamp, 0.9, 1, "clamp_rail_0", T_clamp)], None, None, 1.0))
    log.handle("start", 2.0)
    for k in range(121):
        now = 2.0 + k / 240.0
        log.sample(now, pose(0.4 + 0.1 * (now - 2.0)), 0.08)
    log.handle("stop", 2.5)
    return log


def test_samples_at_the_fixed_rate(tmp_path: Path) -> None:
    log = recorded(tmp_path)
    np.testing.assert_allclose(log.take.t, np.arange(31) / 60.0, atol=1e-9)
    assert log.state == "stopped"


def test_no_samples_while_paused(tmp_path: Path) -> None:
    log = DemonstrationLogger(tmp_path, LoggerConfig())
    log.handle("prepare", 0.0)
    log.handle("start", 0.0)
    log.sample(0.0, pose(0.4), 0.08)
    log.handle("pause", 0.01)
    log.sample(0.05, pose(0.4), 0.08)
    log.handle("resume", 0.1)
    log.sample(0.1, pose(0.4), 0.08)
    assert log.take.t == [0.0, 0.1]
    assert [e for _, e in log.take.events] == ["pause", "resume"]


def test_save_writes_the_learning_format_with_frames(tmp_path: Path) -> None:
    log = recorded(tmp_path)
    assert log.handle("save", 2.6) == "saved pick_000.csv (31 samples)"
    demo, dropped = read_demonstration(tmp_path / "pick_000.csv")
    assert dropped == 0 and len(demo) == 31 and demo.rate_hz == 60.0
    np.testing.assert_allclose(demo.positions[-1], [0.45, 0.1, 0.3], atol=1e-12)
    assert sorted(demo.frames) == ["approach", "clamp"]
    np.testing.assert_allclose(demo.frames["clamp"][:3, 3], [0.45, 0.1, 0.012])
    extra = json.loads((tmp_path / "pick_000.recording.json").read_text())
    assert extra["gripper_opening"] == [0.08] * 31
    assert extra["vision"]["clamps"][0]["truth"] == "clamp_rail_0"
    assert extra["vision"]["clamps"][0]["error"] == {"translation_mm": 0.0, "rotation_deg": 0.0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pick_000.csv", "pick_000.json", "pick_000.recording.json"]


def test_save_never_overwrites(tmp_path: Path) -> None:
    (tmp_path / "pick_000.csv").write_text("precious")
    log = recorded(tmp_path)
    assert next_stem(tmp_path, "pick") == "pick_001"
    log.handle("save", 2.6)
    assert (tmp_path / "pick_000.csv").read_text() == "precious"
    assert (tmp_path / "pick_001.csv").exists()
    # save_take itself refuses an existing file before writing anything
    (tmp_path / "pick_002.json").write_text("{}")
    log2 = recorded(tmp_path)
    demo = read_demonstration(tmp_path / "pick_001.csv")[0]
    with pytest.raises(OutputExistsError, match="pick_002.json already exists"):
        save_take(tmp_path, "pick_002", demo, {})
    assert not (tmp_path / "pick_002.csv").exists() and not (tmp_path / "pick_002.recording.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]
    assert log2.state == "stopped"


def test_a_half_written_save_never_shows(tmp_path: Path) -> None:
    # a kill during a save leaves only the temporary folder: readers see the demonstrations saved before
    log = recorded(tmp_path)
    log.handle("save", 2.6)
    stale = tmp_path / ".tmp-pick_001.abc"
    stale.mkdir()
    (stale / "pick_001.csv").write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0")
    demos, _ = read_demonstrations(tmp_path)
    assert [d.name for d in demos] == ["pick_000"]


def test_invalid_events_change_nothing(tmp_path: Path) -> None:
    log = DemonstrationLogger(tmp_path, LoggerConfig())
    with pytest.raises(InvalidTransition):
        log.handle("start", 0.0)
    rec = recorded(tmp_path)
    with pytest.raises(ValueError, match="nothing to save"):
        empty = DemonstrationLogger(tmp_path, LoggerConfig())
        empty.handle("prepare", 0.0)
        empty.handle("start", 0.0)
        empty.handle("stop", 0.0)
        empty.handle("save", 0.0)
    assert empty.state == "stopped" and rec.state == "stopped"
    assert list(tmp_path.iterdir()) == []


def test_discard_and_visualise(tmp_path: Path) -> None:
    log = recorded(tmp_path)
    log.handle("discard", 2.6)
    assert log.take.t == [] and log.state == "discarded" and list(tmp_path.iterdir()) == []
    log = recorded(tmp_path)
    log.handle("save", 2.6)
    assert log.handle("visualise", 2.7) == "wrote pick_000.png, pick_000.rrd"
    assert (tmp_path / "pick_000.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "pick_000.rrd").stat().st_size > 100
    assert log.handle("visualise", 2.8) == "the views exist already: kept"


def test_learning_fits_a_skill_from_saved_takes(tmp_path: Path) -> None:
    from learning import SkillConfig, fit_skill

    for _ in range(3):
        recorded(tmp_path).handle("save", 2.6)
    demos, dropped = read_demonstrations(tmp_path)
    assert [d.name for d in demos] == ["pick_000", "pick_001", "pick_002"] and dropped == [0, 0, 0]
    skill = fit_skill(demos, SkillConfig(frame="approach", n_components=2))
    _, positions, _, _ = skill.plan(demos[0].frames["approach"])
    # three identical takes: the planned path is the recorded one, 0.4 -> 0.45 m along x
    np.testing.assert_allclose(positions[[0, -1]], [[0.4, 0.1, 0.3], [0.45, 0.1, 0.3]], atol=2e-3)
