"""The Demo Recorder on the live world: the controller's hold and response, refusals, a scripted recording."""

from __future__ import annotations

import queue
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learning.demonstrations import read_demonstration
from recorder.config import RecorderConfig
from recorder.display import InformationDisplay
from recorder.inputs import Command, Hand, parse_script
from recorder.session import DemoRecorder

pytestmark = pytest.mark.slow  # a live world, the camera calibrated
TICKS_PER_S = 60


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("demos")


@pytest.fixture(scope="module")
def rec(world: Any, estimator: Any, out: Path) -> DemoRecorder:
    return DemoRecorder(world, estimator, out, RecorderConfig(calibration_poses=6), InformationDisplay(None))


def send(rec: DemoRecorder, event: str) -> tuple[bool, str]:
    reply: queue.Queue[tuple[bool, str]] = queue.Queue()
    rec.submit(Command("test", event=event, reply=reply))
    rec.tick()
    return reply.get_nowait()


def run(rec: DemoRecorder, seconds: float) -> None:
    for _ in range(int(round(seconds * TICKS_PER_S))):
        rec.tick()


def test_invalid_transitions_are_refused_and_write_nothing(rec: DemoRecorder, out: Path) -> None:
    assert (rec.logger.state, rec.robot.mode) == ("idle", "hold")
    for event, message in [
        ("start", "logger: 'start' is not accepted in state 'idle' (accepted: prepare)"),
        ("save", "logger: 'save' is not accepted in state 'idle' (accepted: prepare)"),
        ("resume", "logger: 'resume' is not accepted in state 'idle'"),
        ("fly", "unknown event 'fly'; expected one of prepare, start,"),
    ]:
        ok, text = send(rec, event)
        assert not ok and text.startswith(message)
        assert (rec.logger.state, rec.robot.mode) == ("idle", "hold")
        assert rec.display.recent(1)[0]["text"].startswith("refused: ")
    assert sorted(p.name for p in out.iterdir()) == []


def test_hold_drifts_less_than_1mm_in_5s(rec: DemoRecorder) -> None:
    p0 = rec.world.tcp_pose()[:3, 3]
    run(rec, 5.0)
    assert np.linalg.norm(rec.world.tcp_pose()[:3, 3] - p0) < 1e-3


def test_teach_without_input_drifts_less_than_1mm_in_5s(rec: DemoRecorder) -> None:
    assert send(rec, "teach") == (True, "teach mode: compliant, guide the hand")
    p0 = rec.world.tcp_pose()[:3, 3]
    run(rec, 5.0)
    assert np.linalg.norm(rec.world.tcp_pose()[:3, 3] - p0) < 1e-3


def test_a_hand_force_moves_the_tcp_by_force_over_damping(rec: DemoRecorder) -> None:
    # 5 N up for 1 s against 100 N s/m: 0.05 m up; then let go and the arm stays
    T0 = rec.world.tcp_pose()
    rec.submit(Command("test", hand=Hand(wrench=np.array([0, 0, 5.0, 0, 0, 0]))))
    run(rec, 1.0)
    rec.submit(Command("test", hand=Hand()))
    run(rec, 0.5)
    d = rec.world.tcp_pose()[:3, 3] - T0[:3, 3]
    np.testing.assert_allclose(d, [0.0, 0.0, 0.05], atol=2e-3)
    p1 = rec.world.tcp_pose()[:3, 3]
    run(rec, 1.0)
    assert np.linalg.norm(rec.world.tcp_pose()[:3, 3] - p1) < 1e-3
    assert send(rec, "hold")[0]


SCRIPT = {"skill": "probe", "entries": [
    {"t": 0.0, "event": "prepare"},
    {"t": 1.5, "event": "teach"},
    {"t": 1.5, "event": "start"},
    {"t": 1.6, "event": "save"},  # refused: still recording
    {"t": 1.6, "hand": {"force": [5, 0, 0]}},
    {"t": 2.6, "hand": {"force": [0, -4, -3]}},
    {"t": 3.6, "hand": None},
    {"t": 4.1, "event": "stop"},
    {"t": 4.1, "event": "save"},
]}  # fmt: skip


def test_scripted_recording_follows_the_hand(rec: DemoRecorder, out: Path) -> None:
    from dataclasses import replace

    rec.logger.cfg = replace(rec.logger.cfg, skill="probe")
    rec.run_script(parse_script(SCRIPT))
    assert rec.logger.state == "saved"
    demo, _ = read_demonstration(out / "probe_000.csv")
    assert demo.rate_hz == 60.0 and 2.5 < demo.duration < 2.65
    # the hand: +5 N x for 1 s (+0.05 m), then (-4, -3) N in y, z for 1 s (-0.04 m, -0.03 m); tolerance 3 mm
    np.testing.assert_allclose(demo.positions[-1] - demo.positions[0], [0.05, -0.04, -0.03], atol=3e-3)
    # no drift of the orientation while the hand pushes only
    q0, q1 = demo.quaternions[0], demo.quaternions[-1]
    assert 2 * np.degrees(np.arccos(min(1.0, abs(float(q0 @ q1))))) < 1.0
    assert sorted(demo.frames) == ["approach", "bin", "carry", "clamp"]
    texts = [line["text"] for line in rec.display.recent(40)]
    assert any(t.startswith("refused: logger: 'save' is not accepted in state 'recording'") for t in texts)


def test_vision_frames_within_the_pose_benchmarks_accuracy(rec: DemoRecorder) -> None:
    # bench/pose.py: median <= 2 mm, p95 <= 5 mm; the bin's rim fit likewise
    s = rec.frames.summary()
    errors = [c["error"]["translation_mm"] for c in s["clamps"]]
    assert len(errors) >= 5
    assert np.median(errors) <= 2.0 and max(errors) <= 5.0
    assert s["bin_error"]["translation_mm"] <= 5.0 and s["bin_error"]["rotation_deg"] <= 2.0


def test_pick_script_grasps_and_lifts_a_clamp(rec: DemoRecorder, out: Path) -> None:
    from dataclasses import replace

    from recorder.inputs import load_script

    rec.logger.cfg = replace(rec.logger.cfg, skill="pick")
    before = rec.world.clamp_poses()
    rec.run_script(load_script(Path(__file__).resolve().parents[2] / "recorder" / "scripts" / "pick.json"))
    demo, _ = read_demonstration(out / "pick_000.csv")
    lifted = [n for n, T in rec.world.clamp_poses().items() if T[2, 3] - before[n][2, 3] > 0.05]
    assert len(lifted) == 1  # ground truth, for the test only: the clamp rose with the hand
    clamp = demo.frames["clamp"]
    closest = np.min(np.linalg.norm(demo.positions[:, :2] - clamp[:2, 3], axis=1))
    assert closest < 0.01
    assert (out / "pick_000.png").exists() and (out / "pick_000.rrd").exists()
