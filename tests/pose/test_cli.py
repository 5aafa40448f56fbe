"""``python -m pose estimate`` / ``eval`` on a real rendered split: files, refusals, exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dataset import read_split
from pose.cli import main
from pose.errors import PoseError
from pose.pipeline import load_detector


def test_estimate_writes_poses_and_pictures(rendered: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "poses.json"
    pics = tmp_path / "pics"
    args = ["estimate", "--data", str(rendered), "--gt-boxes", "--gt-camera", "--out", str(out), "--limit", "2"]
    assert main([*args, "--pictures", str(pics), "--pictures-n", "1", "--no-progress"]) == 0
    data = json.loads(out.read_text())
    split = read_split(rendered, "test")
    n_labels = sum(len(f.annotations) for f in split.images[:2])
    assert len(data["poses"]) + len(data["skipped"]) == n_labels and data["method"] == "robust"
    p = data["poses"][0]
    assert {"image_id", "category_id", "score", "bbox", "T_base_object", "T_base_tcp_grasp"} <= set(p)
    assert np.all(np.isfinite(np.asarray(p["T_base_object"])))
    assert sorted(f.name for f in pics.iterdir()) == [f"{split.images[0].image_id:06d}_robust.png", "poses.rrd"]
    assert (pics / "poses.rrd").stat().st_size > 1000
    # no overwrite without --overwrite, and nothing lost
    before = out.read_bytes()
    assert main(args) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert main([*args, "--overwrite", "--method", "center", "--no-progress"]) == 0
    assert json.loads(out.read_text())["method"] == "center"


def test_eval_prints_the_table_and_writes_json(rendered: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "eval.json"
    argv = ["eval", "--data", str(rendered), "--gt-camera", "--json", str(out), "--limit", "2", "--no-progress"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "center_table" in text and "robust_noicp" in text and "pos mean" in text
    rows = json.loads(out.read_text())["rows"]
    assert [r["method"] for r in rows] == ["center", "center_table", "robust_noicp", "robust"]
    assert all(r["boxes"] == "truth" and r["noise"] == "none" for r in rows)
    assert rows[3]["position_mm"]["median"] < rows[0]["position_mm"]["median"]
    assert rows[0]["yaw_deg"]["median"] is None and rows[3]["n_yaw"] > 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["estimate", "--data", "{data}", "--gt-camera", "--out", "{tmp}/p.json"], "give --weights W"),
        (["estimate", "--data", "{data}", "--gt-boxes", "--gt-camera", "--split", "val", "--out", "{tmp}/p.json"],
         "split 'val' of"),
        (["estimate", "--data", "{data}", "--weights", "{tmp}/none.pt", "--gt-camera", "--out", "{tmp}/p.json"],
         "detector weights"),
        (["estimate", "--data", "{data}", "--gt-boxes", "--handeye", "{tmp}/none.json", "--out", "{tmp}/p.json"],
         "handeye"),
        (["eval", "--data", "{tmp}/missing", "--gt-camera", "--json", "{tmp}/e.json"], "missing does not exist"),
    ],
)  # fmt: skip
def test_bad_input_exits_2_with_one_line(
    rendered: Path, tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str], message: str
) -> None:
    args = [a.format(data=rendered, tmp=tmp_path) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"python -m pose {args[0]}: error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "p.json").exists() and not (tmp_path / "e.json").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["estimate", "--out", "{tmp}/p.json", "--gt-boxes", "--limit", "0"],
         "python -m pose estimate: error: argument --limit: expected an integer >= 1, got '0' (see --help)"),
        (["estimate", "--out", "{tmp}/p.json", "--gt-boxes", "--pictures-n", "x"],
         "python -m pose estimate: error: argument --pictures-n: expected an integer >= 1, got 'x' (see --help)"),
        (["eval", "--json", "{tmp}/e.json", "--limit", "-2"],
         "python -m pose eval: error: argument --limit: expected an integer >= 1, got '-2' (see --help)"),
    ],
)  # fmt: skip
def test_a_bad_number_is_refused_while_parsing(
    tmp_path: Path, capsys: pytest.CaptureFixture, argv: list[str], message: str
) -> None:
    args = [a.format(tmp=tmp_path) for a in argv]
    with pytest.raises(SystemExit) as exc:
        main([*args, "--data", str(tmp_path / "none"), "--gt-camera"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [message]
    assert list(tmp_path.iterdir()) == []


def test_handeye_uses_the_workstation_images(rendered: Path, tmp_path: Path) -> None:
    split = read_split(rendered, "test")
    ws = [f for f in split.images if f.view == "workstation"]
    (tmp_path / "handeye.json").write_text(json.dumps({"T_base_camera": ws[0].require_camera().T_base_camera.tolist()}))
    out = tmp_path / "p.json"
    argv = ["estimate", "--data", str(rendered), "--gt-boxes", "--handeye", str(tmp_path / "handeye.json")]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    data = json.loads(out.read_text())
    assert data["images"] == len(ws) and {p["image_id"] for p in data["poses"]} <= {f.image_id for f in ws}


def test_load_detector_refuses_missing_weights(tmp_path: Path) -> None:
    with pytest.raises(PoseError, match="not found"):
        load_detector(tmp_path / "best.pt")
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(PoseError, match="cannot load detector weights"):
        load_detector(tmp_path / "bad.pt")
