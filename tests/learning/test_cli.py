"""CLI: fit, predict, plot end to end; exit status 2 and one line on bad input; nothing overwritten."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from geometry.transforms import pose_from_transform
from learning.cli import PLAN_COLUMNS, main
from learning.demonstrations import CSV_HEADER, write_demonstrations
from tests.learning.helpers import object_pose, synthetic_demos

REPO = Path(__file__).resolve().parents[2]
SMALL = ["--components", "5", "--samples", "80", "--database-size", "40"]


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("demos")
    write_demonstrations(d, synthetic_demos(3, 120))
    return d


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_fit_predict_round_trip(demo_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "skill.npz"
    assert main(["fit", "--demos", str(demo_dir), "--out", str(model), *SMALL]) == 0
    assert "3 demonstrations -> skill in frame 'object'" in capsys.readouterr().out
    T = object_pose(21)
    pose = [str(v) for v in np.concatenate(pose_from_transform(T))]
    end = T[:3, :3] @ np.array([0.02, 0.0, 0.05]) + T[:3, 3]
    end_pose = [*map(str, end), *pose[3:]]
    out = tmp_path / "traj.csv"
    argv = [
        "predict",
        "--model",
        str(model),
        "--object-pose",
        *pose,
        "--end",
        *end_pose,
        "--n",
        "30",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header == PLAN_COLUMNS and len(header) == 29
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape == (30, 29)
    assert np.linalg.norm(rows[-1, 1:4] - end) < 5e-4
    np.testing.assert_allclose(np.linalg.norm(rows[:, 4:8], axis=1), 1.0, atol=1e-12)
    # refuses to overwrite, keeps the file, says so in one line with exit status 2
    before = out.read_bytes()
    capsys.readouterr()
    assert main(argv) == 2
    assert "traj.csv already exists; pass --overwrite" in error_line(capsys)
    assert out.read_bytes() == before
    assert main([*argv, "--overwrite"]) == 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fit", "--demos", "/nonexistent", "--out", "{tmp}/s.npz"], "not a folder of demonstrations"),
        (
            ["predict", "--model", "{tmp}/none.npz", "--object-pose", *"0 0 0 1 0 0 0".split(), "--out", "{tmp}/t.csv"],
            "no such skill file",
        ),
        (
            ["predict", "--model", "{tmp}/s.npz", "--object-pose", "0", "0", "--out", "{tmp}/t.csv"],
            "expected 7 arguments",
        ),
        (
            ["predict", "--model", "{tmp}/s.npz", "--object-pose", *"0 0 0 1 1 0 0".split(), "--out", "{tmp}/t.csv"],
            "--object-pose: quaternion: not unit length",
        ),
        (["predict", "--model", "{tmp}/s.npz", "--out", "{tmp}/t.csv"], "--object-pose is required"),
        (["fit", "--demos", "{demos}", "--out", "{tmp}/x.npz", "--frame", "bin"], "no frame 'bin'"),
        (["fit", "--demos", "{demos}", "--out", "{tmp}/x.npz", "--components", "200"], "too few for 200"),
        (["fit", "--demos", "{demos}", "--out", "{demos}/demo_001.csv/x.npz"], "demo_001.csv is a file, not a folder"),
        (["plot", "--demos", "{demos}"], "the following arguments are required: --out"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    argv: list[str], message: str, demo_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    if any("s.npz" in a for a in argv) and "fit" not in argv:
        assert main(["fit", "--demos", str(demo_dir), "--out", str(tmp_path / "s.npz"), *SMALL]) == 0
        capsys.readouterr()
    assert run([a.format(tmp=tmp_path, demos=demo_dir) for a in argv]) == 2
    assert message in error_line(capsys)
    assert not (tmp_path / "t.csv").exists() and not (tmp_path / "x.npz").exists()


def run(argv: list[str]) -> int:
    """Exit status of the CLI, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["fit", "--components", "0"], "fit: error: argument --components: expected an integer >= 1, got '0'"),
        (["fit", "--samples", "1"], "fit: error: argument --samples: expected an integer >= 2, got '1'"),
        (["plot", "--length-scale", "0"], "plot: error: argument --length-scale: expected a number > 0, got '0'"),
        (["fit", "--tol", "-0.5"], "fit: error: argument --tol: expected a number >= 0, got '-0.5'"),
        (["fit", "--via-variance", "inf"], "fit: error: argument --via-variance: expected a number >= 0, got 'inf'"),
        (["predict", "--n", "1"], "predict: error: argument --n: expected an integer >= 2, got '1'"),
        (
            ["predict", "--object-pose", *"0 0 nan 1 0 0 0".split()],
            "predict: error: argument --object-pose: expected a finite number, got 'nan'",
        ),
    ],
)
def test_a_bad_number_is_refused_while_parsing(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    paths = ["--model", str(tmp_path / "s.npz")] if argv[0] == "predict" else ["--demos", str(tmp_path)]
    assert run([*argv, *paths, "--out", str(tmp_path / "o")]) == 2
    assert error_line(capsys) == f"python -m learning {message} (see --help)"
    assert list(tmp_path.iterdir()) == []


def test_bad_demonstration_file_is_reported(demo_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in demo_dir.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    rows = np.loadtxt(bad / "demo_001.csv", delimiter=",", skiprows=1)
    rows[10:, 0] -= 1.0  # the clock jumps back
    np.savetxt(bad / "demo_001.csv", rows, delimiter=",", header=CSV_HEADER, comments="")
    assert main(["fit", "--demos", str(bad), "--out", str(tmp_path / "s.npz"), *SMALL]) == 2
    assert "demo_001: timestamps decrease at sample 10" in error_line(capsys)
    assert not (tmp_path / "s.npz").exists()


def test_plot_writes_png_and_rerun_recording(demo_dir: Path, tmp_path: Path) -> None:
    png, rrd = tmp_path / "fig.png", tmp_path / "traj.rrd"
    assert main(["plot", "--demos", str(demo_dir), "--out", str(png), "--rrd", str(rrd), *SMALL]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
    assert rrd.stat().st_size > 1000
    assert main(["plot", "--demos", str(demo_dir), "--out", str(png), *SMALL]) == 2


def test_python_dash_m_entry_point(tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "learning", "predict", "--model", str(tmp_path / "x.npz"), "--out", "y.csv"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2
    assert res.stderr.strip() == f"python -m learning predict: error: {tmp_path / 'x.npz'}: no such skill file"
