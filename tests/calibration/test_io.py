"""Calibration files: validation on read, atomic writes that refuse to overwrite."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from calibration import CalibrationError, load_handeye
from calibration.io import load_camera, load_robot_poses, load_samples, write_json
from tests.calibration.synthetic import T_BASE_CAMERA


def test_load_handeye_round_trip(tmp_path: Path) -> None:
    p = write_json(tmp_path / "handeye.json", {"T_base_camera": T_BASE_CAMERA, "method": "PARK"})
    np.testing.assert_allclose(load_handeye(p), T_BASE_CAMERA, atol=1e-12)


@pytest.mark.parametrize(
    "content, message",
    [
        ("{", "not valid JSON"),
        ('{"method": "PARK"}', "no 'T_base_camera'"),
        ('{"T_base_camera": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}', "4x4"),
        ('{"T_base_camera": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}', "not orthonormal"),
        ('{"T_base_camera": [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}', "determinant"),
        ('{"T_base_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]}', "last row"),
    ],
)
def test_load_handeye_rejects_bad_files(tmp_path: Path, content: str, message: str) -> None:
    p = tmp_path / "handeye.json"
    p.write_text(content)
    with pytest.raises(CalibrationError, match=message):
        load_handeye(p)


def test_load_handeye_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):  # CalibrationError is a ValueError
        load_handeye(tmp_path / "nope.json")


def test_write_json_refuses_to_overwrite_and_leaves_no_temporary(tmp_path: Path) -> None:
    p = write_json(tmp_path / "a.json", {"x": np.arange(3)})
    assert json.loads(p.read_text()) == {"x": [0, 1, 2]}
    with pytest.raises(FileExistsError, match="--overwrite"):
        write_json(p, {"x": 1})
    write_json(p, {"x": 2}, overwrite=True)
    assert json.loads(p.read_text()) == {"x": 2}
    assert sorted(f.name for f in tmp_path.iterdir()) == ["a.json"]


def test_robot_poses_by_name_or_by_order(tmp_path: Path) -> None:
    T = T_BASE_CAMERA.tolist()
    p = write_json(tmp_path / "named.json", {"poses": [{"image": "a/000.png", "T_base_gripper": T}]})
    names, g = load_robot_poses(p)
    assert names == ["000.png"] and g.shape == (1, 4, 4)
    q = write_json(tmp_path / "plain.json", [T, T])
    names, g = load_robot_poses(q)
    assert names is None and g.shape == (2, 4, 4)


def test_robot_poses_reject_non_rigid_matrices(tmp_path: Path) -> None:
    T = T_BASE_CAMERA.copy()
    T[:3, :3] *= 1.01  # a scaled rotation
    p = write_json(tmp_path / "poses.json", [T_BASE_CAMERA, T])
    with pytest.raises(CalibrationError, match=r"robot pose 1 .*not orthonormal"):
        load_robot_poses(p)


def test_samples_in_both_layouts(tmp_path: Path) -> None:
    T = T_BASE_CAMERA.tolist()
    a = write_json(tmp_path / "a.json", [{"T_base_gripper": T, "T_camera_board": T}] * 3)
    b = write_json(tmp_path / "b.json", [[T, T]] * 3)
    for p in (a, b):
        g, c = load_samples(p)
        assert g.shape == c.shape == (3, 4, 4)
    bad = write_json(tmp_path / "bad.json", [{"T_base_gripper": T}])
    with pytest.raises(CalibrationError, match="needs 'T_base_gripper' and 'T_camera_board'"):
        load_samples(bad)


def test_camera_json_validation(tmp_path: Path) -> None:
    good = write_json(
        tmp_path / "c.json", {"K": [[500, 0, 320], [0, 500, 240], [0, 0, 1]], "dist": [0] * 5, "image_size": [640, 480]}
    )
    assert load_camera(good)["image_size"] == (640, 480)
    bad = write_json(tmp_path / "d.json", {"K": [[500, 0, 320], [0, 500, 240], [0, 0, 1]], "dist": [0] * 3})
    with pytest.raises(CalibrationError, match="'dist'"):
        load_camera(bad)
