"""Recorded folders into the demo's skill files, read back by the demo."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.errors import InputError
from common.files import OutputExistsError
from recorder.config import LoggerConfig
from recorder.logger import DemonstrationLogger
from recorder.skills import fit_recorded_skills
from recorder.vision import SceneFrames, SeenClamp


def record(folder: Path, skill: str, end: tuple[float, float, float], bin_seen: bool) -> None:
    """Save one take: the hand down, moving in a straight line from (0.4, 0.1, 0.3) to ``end`` in 1 s."""
    log = DemonstrationLogger(folder, LoggerConfig(rate_hz=60.0, skill=skill))
    T_clamp, T_bin = np.eye(4), np.eye(4)
    T_clamp[:3, 3] = [0.45, 0.1, 0.012]
    T_bin[:3, 3] = [0.45, -0.62, 0.0]
    log.handle("prepare", 0.0)
    log.prepared(SceneFrames([SeenClamp(T_clamp, 0.9, 1, "c", T_clamp)], T_bin if bin_seen else None, None, 0.0))
    log.handle("start", 0.0)
    a, b = np.array([0.4, 0.1, 0.3]), np.asarray(end)
    for k in range(61):
        T = np.diag([1.0, -1.0, -1.0, 1.0])
        T[:3, 3] = a + (b - a) * k / 60
        log.sample(k / 60, T, 0.08)
    log.handle("stop", 1.0)
    log.handle("save", 1.0)


def test_fitted_skills_are_the_demos_skill_files(tmp_path: Path) -> None:
    from demo.skills import load_skills

    for _ in range(3):
        record(tmp_path / "pick", "pick", (0.45, 0.1, 0.05), True)
        record(tmp_path / "place", "place", (0.45, -0.62, 0.11), True)
    paths = fit_recorded_skills(tmp_path / "pick", tmp_path / "place", tmp_path / "skills")
    assert [p.name for p in paths] == ["pick.npz", "place.npz", "place_bin.npz"]
    skills = load_skills(tmp_path / "skills")
    _, positions, _, _ = skills.pick.plan(_approach(tmp_path / "pick"))
    np.testing.assert_allclose(positions[-1], [0.45, 0.1, 0.05], atol=2e-3)
    with pytest.raises(OutputExistsError):
        fit_recorded_skills(tmp_path / "pick", tmp_path / "place", tmp_path / "skills")


def test_place_demonstrations_without_the_bin_are_refused(tmp_path: Path) -> None:
    record(tmp_path / "pick", "pick", (0.45, 0.1, 0.05), True)
    record(tmp_path / "place", "place", (0.45, -0.62, 0.11), False)
    with pytest.raises(InputError, match="place demonstrations place_000 carry no 'carry' frame"):
        fit_recorded_skills(tmp_path / "pick", tmp_path / "place", tmp_path / "skills")
    assert not (tmp_path / "skills").exists()


def _approach(folder: Path) -> np.ndarray:
    from learning.demonstrations import read_demonstration

    return read_demonstration(folder / "pick_000.csv")[0].frames["approach"]
