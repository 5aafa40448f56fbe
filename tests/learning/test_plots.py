"""Figures and recordings: the via-point length-scale behaviour of thesis Fig. 4.3, PNG and .rrd files."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from learning.plots import VIA_LENGTH_SCALES, figure, record, save_figure, via_adaptations
from learning.skill import Learned, SkillConfig, learn
from tests.learning.helpers import synthetic_demos


@pytest.fixture(scope="module")
def learned() -> Learned:
    return learn(synthetic_demos(4, 150), SkillConfig(n_components=6, n_samples=100, n_database=100))


def test_via_point_adaptation_at_three_length_scales(learned: Learned) -> None:
    assert VIA_LENGTH_SCALES == (0.01, 0.1, 0.3)
    phase, end, adapted, free = via_adaptations(learned, end_offset=(0.0, 0.1, 0.0))
    # all reach the new end point within 0.5 mm with the default via covariance
    for a in adapted:
        assert np.linalg.norm(a[-1] - end) < 5e-4
    # small l: the change comes late and abruptly (Fig. 4.3a); larger l spreads it deeper into the trajectory
    early = phase < 0.9
    shift = [float(np.mean(np.linalg.norm(a[early] - f[early], axis=1))) for a, f in zip(adapted, free)]
    assert shift[0] < 1e-4 < 1e-3 < shift[1] < shift[2]


def test_figure_and_png(learned: Learned, tmp_path: Path) -> None:
    fig = figure(learned)
    assert len(fig.axes) == 18
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0].startswith("demonstrations before DTW") and titles[-1].startswith("new end point, l = 0.3")
    path = save_figure(learned, tmp_path / "fig.png")
    assert path.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(FileExistsError):
        save_figure(learned, path)


def test_rerun_recording(learned: Learned, tmp_path: Path) -> None:
    path = record(learned, synthetic_demos(4, 150), tmp_path / "traj.rrd")
    data = path.read_bytes()
    assert data[:4] == b"RRF2"
    for entity in (
        b"base/demos/demo_0",
        b"object/kmp",
        b"object/gmr",
        b"object/via/length_scale_0.1",
        b"object/via/end",
    ):
        assert entity in data
    assert not list(tmp_path.glob(".tmp-*"))
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent))
    if rerun:
        res = subprocess.run([rerun, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stderr
