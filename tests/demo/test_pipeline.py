"""The whole demo, small: calibrate, teach, detect, pick and place, with the shipped detector."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from demo.__main__ import main
from demo.accounting import OUTCOMES
from demo.pipeline import DemoConfig, demo_scene, run, run_episode
from demo.report import format_report
from demo.skills import teach
from demo.teacher import TeacherConfig
from sim.sampling import ViewConfig


@pytest.mark.slow
def test_a_small_demo_clears_the_table(tmp_path: Path) -> None:
    cfg = DemoConfig(seed=4, min_clamps=2, max_clamps=3, calibration_poses=8, max_attempts=5)
    report = run(cfg, tmp_path / "run", progress=False)
    # the camera was calibrated from the chessboard views, not copied from the simulator
    assert 0 < report.calibration["translation_mm"] < 5.0
    assert report.calibration["rotation_deg"] < 0.5
    assert report.attempts, "the detector found no clamp"
    assert all(a.outcome in OUTCOMES for a in report.attempts)
    for a in report.attempts:
        if a.target != "none":
            assert a.position_error_mm < 10.0
    assert report.placed >= report.clamps - 1
    assert report.reachable == report.clamps  # the demo's scenes keep every clamp within reach
    saved = json.loads((tmp_path / "run" / "report.json").read_text())
    assert saved["placed"] == report.placed
    assert [a["outcome"] for a in saved["attempts"]] == [a.outcome for a in report.attempts]
    assert saved["looks"] and all({"estimates", "unseen", "skipped"} <= set(look) for look in saved["looks"])
    assert (tmp_path / "run" / "demo.png").stat().st_size > 0
    assert (tmp_path / "run" / "demo.rrd").stat().st_size > 0
    assert (tmp_path / "run" / "skills" / "pick.npz").exists()
    assert f"placed {report.placed} of {report.clamps}" in format_report(report)


@pytest.mark.slow
def test_skills_taught_with_the_bin_on_the_right_serve_a_bin_on_the_left(tmp_path: Path) -> None:
    skills = teach(tmp_path / "skills", TeacherConfig(n_demos=6, seed=0))
    cfg = DemoConfig(seed=12, min_clamps=2, max_clamps=2, scene="task", bin_side="left", calibration_poses=6)
    report, cleanup = run_episode(cfg, tmp_path / "left", skills)
    assert report.bin_side == "left" and cleanup.T_bin[1, 3] > 0.5
    placed = [a for a in report.attempts if a.outcome == "placed"]
    assert placed, [(a.outcome, a.detail[:200]) for a in report.attempts]
    for frame in cleanup.frames:
        if "place" in frame.plans:
            assert frame.plans["place"][-1][1] > 0.4  # the carry ended over the bin on the left


def test_the_demo_scene_keeps_the_bin_and_every_clamp_within_reach() -> None:
    # seed 4's first scene has its bin 0.86 m out, beyond the 0.80 m where the Panda reaches the drop pose
    cfg = DemoConfig(seed=4, min_clamps=2, max_clamps=3)
    spec = demo_scene(cfg, ViewConfig())
    radius = {o.name: float(np.hypot(*o.T_world_object[:2, 3])) for o in spec.objects if o.shape in ("bin", "clamp")}
    assert radius.pop("bin") < cfg.bin_reach
    assert len(radius) >= cfg.min_clamps and max(radius.values()) < cfg.reach


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--clamps", "3-1"], "argument --clamps: expected MIN-MAX with 1 <= MIN <= MAX <= 12 (like 5-7), got '3-1'"),
        (["--clamps", "x"], "argument --clamps: expected MIN-MAX with 1 <= MIN <= MAX <= 12 (like 5-7), got 'x'"),
        (["--calibration-poses", "3"], "argument --calibration-poses: expected an integer >= 4, got '3'"),
        (["--max-attempts", "-1"], "argument --max-attempts: expected an integer >= 0, got '-1'"),
        (["--seed", "-1"], "argument --seed: expected an integer >= 0, got '-1'"),
    ],
)
def test_bad_arguments_are_one_line_errors(capsys: pytest.CaptureFixture[str], args: list[str], message: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"python -m demo: error: {message} (see --help)"]


def test_missing_weights_are_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["--weights", str(tmp_path / "none.pt"), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == f"python -m demo: error: --weights {tmp_path / 'none.pt'} does not exist\n"
    assert not (tmp_path / "o").exists()
