from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from common.images import read_rgb
from detector.__main__ import main
from detector.inference import Detector

REPO = Path(__file__).resolve().parents[2]


def one_line_error(capsys, code: int) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    return err[0]


def test_usage_errors_are_one_line_with_status_2(toy_data: Path, tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--out", str(tmp_path)])
    assert "--data" in one_line_error(capsys, exc.value.code)
    assert "does not exist" in one_line_error(
        capsys, main(["train", "--data", str(tmp_path / "no"), "--out", str(tmp_path / "r")])
    )
    msg = one_line_error(
        capsys, main(["train", "--data", str(toy_data), "--out", str(tmp_path / "r"), "--set", "model.depth=3"])
    )
    assert "unknown setting 'depth'" in msg
    msg = one_line_error(
        capsys, main(["train", "--data", str(toy_data), "--out", str(tmp_path / "r"), "--set", "train.lr=fast"])
    )
    assert "expected a float" in msg
    assert "either --data" in one_line_error(capsys, main(["predict", "--weights", "w.pt"]))
    assert "does not exist" in one_line_error(
        capsys, main(["export", "--weights", str(tmp_path / "w.pt"), "--out", str(tmp_path / "m.onnx")])
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["train", "--epochs", "0"], "train: error: argument --epochs: expected an integer >= 1, got '0'"),
        (["train", "--batch", "-4"], "train: error: argument --batch: expected an integer >= 1, got '-4'"),
        (["train", "--workers", "-1"], "train: error: argument --workers: expected an integer >= 0, got '-1'"),
        (["train", "--imgsz", "64x4x"], "train: error: argument --imgsz: expected WIDTHxHEIGHT or SIZE in pixels"),
        (["train", "--imgsz", "16"], "train: error: argument --imgsz: expected WIDTHxHEIGHT or SIZE in pixels"),
        (["eval", "--batch", "0"], "eval: error: argument --batch: expected an integer >= 1, got '0'"),
        (["predict", "--conf", "1.5"], "predict: error: argument --conf: expected a number in [0, 1], got '1.5'"),
        (["predict", "--iou", "nan"], "predict: error: argument --iou: expected a number in [0, 1], got 'nan'"),
        (["export", "--opset", "99"], "export: error: argument --opset: expected an integer in 7..23, got '99'"),
    ],
)
def test_a_bad_number_is_refused_while_parsing(argv: list[str], message: str, tmp_path: Path, capsys) -> None:
    paths = ["--data", str(tmp_path), "--out", str(tmp_path / "r")] if argv[0] == "train" else []
    paths += ["--weights", str(tmp_path / "w.pt"), "--out", str(tmp_path / "m.onnx")] if argv[0] == "export" else []
    paths += ["--weights", str(tmp_path / "w.pt"), "--data", str(tmp_path)] if argv[0] == "eval" else []
    with pytest.raises(SystemExit) as exc:
        main([*argv, *paths])
    line = one_line_error(capsys, exc.value.code)
    assert line.startswith("python -m detector ") and message in line and line.endswith(" (see --help)")
    assert list(tmp_path.iterdir()) == []


def test_train_cli_runs_and_refuses_to_clobber(toy_data: Path, tmp_path: Path, capsys) -> None:
    args = ["train", "--data", str(toy_data), "--out", str(tmp_path / "run"), "--epochs", "1", "--batch", "4"]
    args += [
        "--imgsz",
        "128x96",
        "--workers",
        "0",
        "--threads",
        "1",
        "--no-progress",
        "--set",
        "train.bn_calib_images=4",
    ]
    assert main(args) == 0
    saved = json.loads((tmp_path / "run" / "args.json").read_text())
    assert saved["configs"]["train"]["imgsz"] == [128, 96] and saved["configs"]["train"]["epochs"] == 1
    assert saved["categories"][1] == {"id": 7, "name": "clamp_off_rail"}
    capsys.readouterr()
    assert "already holds a training run" in one_line_error(capsys, main(args))
    resume = ["train", "--data", str(toy_data), "--out", str(tmp_path / "run"), "--resume"]
    assert "differs from the saved 1" in one_line_error(capsys, main([*resume, "--epochs", "2"]))
    assert "exclude each other" in one_line_error(capsys, main([*resume, "--overwrite"]))


@pytest.mark.slow
def test_predict_images_prints_draws_and_matches_the_api(overfit_run: dict, tmp_path: Path, capsys) -> None:
    weights = str(overfit_run["run"] / "best.pt")
    images = sorted((overfit_run["data"] / "images" / "train").glob("*.png"))[:2]
    grey = tmp_path / "grey.png"
    cv2.imwrite(str(grey), cv2.cvtColor(cv2.imread(str(images[0])), cv2.COLOR_BGR2GRAY))
    code = main(
        [
            "predict",
            "--weights",
            weights,
            *map(str, images),
            str(grey),
            str(tmp_path / "missing.png"),
            "--draw",
            str(tmp_path / "drawn"),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0 and "1 of 4 images skipped" in err
    lines = [ln.split("\t") for ln in out.strip().splitlines()]
    det = Detector.load(weights)
    expected = det.detect(read_rgb(images[0]))
    mine = [ln for ln in lines if ln[0] == str(images[0])]
    assert len(mine) == len(expected) > 0
    for ln, (box, score, cid) in zip(mine, expected):
        np.testing.assert_allclose([float(v) for v in ln[1].split()], box, atol=0.06)
        assert float(ln[2]) == pytest.approx(score, abs=6e-4) and int(ln[3]) == cid
    assert any(ln[0] == str(grey) for ln in lines)  # greyscale files are handled
    drawn = cv2.imread(str(tmp_path / "drawn" / f"{images[0].stem}.png"))
    assert drawn.shape == (256, 320, 3) and not (drawn == cv2.imread(str(images[0]))).all()
    code = main(["predict", "--weights", weights, str(images[0]), "--out", str(tmp_path / "d.json")])
    saved = json.loads((tmp_path / "d.json").read_text())
    assert code == 0 and len(saved[0]["detections"]) == len(expected)
    assert {"bbox_xyxy", "score", "category_id", "category"} == set(saved[0]["detections"][0])
    capsys.readouterr()
    code = main(["predict", "--weights", weights, str(images[0]), "--out", str(tmp_path / "d.json")])
    assert "--overwrite" in one_line_error(capsys, code)


def test_python_dash_m_reports_bad_weights_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "w.pt").write_text("not a checkpoint")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "detector",
            "export",
            "--weights",
            str(tmp_path / "w.pt"),
            "--out",
            str(tmp_path / "m.onnx"),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    what = f"{tmp_path / 'w.pt'} is not a readable tidybot-detector/1 checkpoint (UnpicklingError)"
    assert proc.stderr.strip().splitlines() == [f"python -m detector export: error: {what}"]
    assert not (tmp_path / "m.onnx").exists()


@pytest.mark.slow
def test_sigterm_stops_training_cleanly_with_a_resumable_checkpoint(toy_data: Path, tmp_path: Path) -> None:
    import os
    import signal
    import time

    from detector.checkpoint import load_checkpoint

    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "detector", "train", "--data", str(toy_data), "--out", str(out), "--epochs", "200"]
    cmd += ["--batch", "4", "--imgsz", "128x96", "--workers", "1", "--threads", "1", "--no-progress"]
    cmd += ["--set", "train.val_every=1000", "--set", "train.bn_calib_images=4"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()  # "detector: training ..." once set up
    assert "training" in line, line
    time.sleep(4)
    proc.send_signal(signal.SIGTERM)
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == 0, rest
    assert "--resume continues" in rest
    state = load_checkpoint(out / "last.pt")["state"]
    assert (state["epoch"], state["iter"]) > (0, 0) and len(state["history"]) == state["epoch"]
