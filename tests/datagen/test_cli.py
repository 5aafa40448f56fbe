"""Bad input to ``python -m datagen``: one-line errors, exit status 2, nothing lost."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from datagen.__main__ import main


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(list(args))
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenes", "0"], "argument --scenes: expected an integer >= 1, got '0'"),
        (["--views", "-2"], "argument --views: expected an integer >= 1, got '-2'"),
        (["--width", "8"], "argument --width: expected an integer in 16..4096, got '8'"),
        (["--height", "5000"], "argument --height: expected an integer in 16..4096, got '5000'"),
        (["--workers", "0"], "argument --workers: expected an integer >= 1, got '0'"),
        (["--seed", "-1"], "argument --seed: expected an integer >= 0, got '-1'"),
        (["--splits", "0.5,-0.1,0.6"], "argument --splits: expected 3 comma-separated fractions in [0, 1]"),
        (["--splits", "0.5,0.5"], "argument --splits: expected 3 comma-separated fractions in [0, 1]"),
        (["--splits", "0.8,0.1,0.2"], "that sum to 1 (like 0.8,0.1,0.1), got '0.8,0.1,0.2' (sum 1.1)"),
        (["--renderer", "blender"], "argument --renderer: invalid choice: 'blender'"),
    ],
)
def test_impossible_numbers_are_refused_before_any_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str], message: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2
    assert err.startswith("python -m datagen: error: ") and err.endswith(" (see --help)")
    assert message in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_show_refuses_a_bad_count(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["show", str(tmp_path), "--n", "0"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == "python -m datagen show: error: argument --n: expected an integer >= 1, got '0' (see --help)"


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_folder_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    code, err = run(capsys, "--out", str(ro / "x"), "--scenes", "1")
    assert code == 2
    assert "not writable" in err


def test_a_file_in_place_of_the_folder_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("keep me")
    code, err = run(capsys, "--out", str(f), "--scenes", "1")
    assert code == 2
    assert "not a folder" in err
    assert f.read_text() == "keep me"


def test_a_dataset_made_with_other_arguments_is_not_touched(
    capsys: pytest.CaptureFixture[str], small_dataset: Path
) -> None:
    before = (small_dataset / "dataset.json").read_text()
    code, err = run(capsys, "--out", str(small_dataset), "--scenes", "2", "--views", "1")
    assert code == 2
    assert "other arguments" in err and "--overwrite" in err
    assert (small_dataset / "dataset.json").read_text() == before


def test_an_unrelated_non_empty_folder_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    code, err = run(capsys, "--out", str(tmp_path), "--scenes", "1")
    assert code == 2
    assert "not empty" in err
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_overwrite_replaces_only_the_dataset_files(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "ds"
    assert main(["--out", str(out), "--scenes", "1", "--views", "1", "--width", "64", "--height", "48"]) == 0
    (out / "my_notes.txt").write_text("mine")
    code, _ = run(capsys, "--out", str(out), "--scenes", "1", "--views", "2", "--width", "64", "--height", "48")
    assert code == 2
    assert (
        main(["--out", str(out), "--scenes", "1", "--views", "2", "--width", "64", "--height", "48", "--overwrite"])
        == 0
    )
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["config"]["views"] == 2
    assert (out / "my_notes.txt").read_text() == "mine"
    # a second identical run has nothing to do
    code, _ = run(capsys, "--out", str(out), "--scenes", "1", "--views", "2", "--width", "64", "--height", "48")
    assert code == 0


def test_show_on_a_missing_split_is_a_clear_error(capsys: pytest.CaptureFixture[str], small_dataset: Path) -> None:
    code, err = run(capsys, "show", str(small_dataset), "--split", "nope")
    assert code == 2
    assert "no split 'nope'" in err


def test_show_writes_a_contact_sheet(capsys: pytest.CaptureFixture[str], small_dataset: Path, tmp_path: Path) -> None:
    import cv2

    out = tmp_path / "sheet.png"
    assert main(["show", str(small_dataset), "--n", "4", "--out", str(out)]) == 0
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 0


def test_a_folder_that_cannot_be_created_is_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("keep me")
    code, err = run(capsys, "--out", str(f / "sub"), "--scenes", "1")
    assert code == 2
    assert "not writable" in err
    assert f.read_text() == "keep me"


def test_show_writes_a_recording_that_rerun_reads(small_dataset: Path, tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    assert main(["show", str(small_dataset), "--n", "3", "--out", str(tmp_path / "s.png")]) == 0
    summary = RrdReader(tmp_path / "s.rrd").stream().collect().summary()
    for entity in ("/world/camera ", "/world/camera/image ", "/world/camera/image/labels ", "/world/points "):
        assert entity in summary
    assert "/world/objects/clamp_" in summary
    assert "Pinhole:image_from_camera" in summary and "Points3D:positions" in summary
