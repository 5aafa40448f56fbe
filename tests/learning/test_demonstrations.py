"""Demonstration records and files: validation, repair, CSV + JSON round trips readable without this package."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from learning.demonstrations import (
    CSV_HEADER,
    Demonstration,
    check_samples,
    demonstration_from_array,
    drop_repeated_timestamps,
    read_demonstration,
    read_demonstrations,
    transform_from_pose_like,
    transform_from_vector,
    write_demonstration,
    write_demonstrations,
)
from tests.learning.helpers import synthetic_demos


def test_drop_repeated_timestamps_keeps_first_of_each_run() -> None:
    t = np.array([0.0, 0.1, 0.1, 0.1, 0.2, 0.3, 0.3])
    p = np.arange(21, dtype=float).reshape(7, 3)
    q = np.tile([1.0, 0, 0, 0], (7, 1))
    t2, p2, q2, dropped = drop_repeated_timestamps(t, p, q)
    np.testing.assert_array_equal(t2, [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(p2[:, 0], [0.0, 3.0, 12.0, 15.0])
    assert dropped == 3 and q2.shape == (4, 4)


def test_check_samples_rejects_bad_input_with_clear_messages() -> None:
    t = np.linspace(0, 1, 5)
    p = np.zeros((5, 3))
    q = np.tile([1.0, 0, 0, 0], (5, 1))
    with pytest.raises(ValueError, match=r"positions must have shape \(5, 3\).*got \(5, 2\)"):
        check_samples(t, p[:, :2], q)
    with pytest.raises(ValueError, match=r"quaternions must have shape \(5, 4\).*got \(4, 4\)"):
        check_samples(t, p, q[:4])
    bad = p.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="positions contains NaN or inf .first at sample 3"):
        check_samples(t, bad, q)
    tb = t.copy()
    tb[2] = np.inf
    with pytest.raises(ValueError, match="t contains NaN or inf"):
        check_samples(tb, p, q)
    qb = q.copy()
    qb[1] = [0.9, 0, 0, 0]
    with pytest.raises(ValueError, match="not unit length"):
        check_samples(t, p, qb)
    with pytest.raises(ValueError, match=r"timestamps decrease at sample 3 \(0.5 s -> 0.25 s\)"):
        check_samples([0, 0.25, 0.5, 0.25, 1.0], p, q)
    with pytest.raises(ValueError, match="repeated timestamp 0.25 s at sample 2"):
        check_samples([0, 0.25, 0.25, 0.5, 1.0], p, q)
    with pytest.raises(ValueError, match="at least 2 samples"):
        check_samples([0.0], p[:1], q[:1])


def test_demonstration_from_array_repairs_repeats_but_not_decreasing_time() -> None:
    arr = np.zeros((4, 8))
    arr[:, 0] = [0.0, 0.5, 0.5, 1.0]
    arr[:, 4] = 1.0
    demo, dropped = demonstration_from_array(arr, name="rec")
    assert dropped == 1 and len(demo) == 3 and demo.duration == 1.0
    arr[:, 0] = [0.0, 0.5, 0.4, 1.0]
    with pytest.raises(ValueError, match="rec: timestamps decrease"):
        demonstration_from_array(arr, name="rec")
    with pytest.raises(ValueError, match=r"shape \(n, 8\).*got \(4, 7\)"):
        demonstration_from_array(arr[:, :7])


def test_frames_are_validated() -> None:
    t = np.linspace(0, 1, 3)
    with pytest.raises(ValueError, match="frame 'object'.*4x4"):
        Demonstration(t, np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 1)), {"object": np.eye(3)})
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ValueError, match="determinant"):
        Demonstration(t, np.zeros((3, 3)), np.tile([1.0, 0, 0, 0], (3, 1)), {"object": reflection})


def test_pose_vectors() -> None:
    T = transform_from_vector([0.1, 0.2, 0.3, 0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(T, [[1, 0, 0, 0.1], [0, -1, 0, 0.2], [0, 0, -1, 0.3], [0, 0, 0, 1]], atol=1e-15)
    np.testing.assert_array_equal(transform_from_pose_like(T), T)
    with pytest.raises(ValueError, match=r"7 numbers.*got shape \(6,\)"):
        transform_from_vector(np.zeros(6))
    with pytest.raises(ValueError, match=r"4x4 transform or 7 numbers.*\(3, 3\)"):
        transform_from_pose_like(np.eye(3))


def test_file_round_trip_is_exact_and_readable_with_numpy_and_json(tmp_path: Path) -> None:
    demo = synthetic_demos(1, 40, seed=3)[0]
    path = write_demonstration(tmp_path / "pick_01.csv", demo)
    assert path == tmp_path / "pick_01.csv"
    back, dropped = read_demonstration(path)
    assert dropped == 0 and back.name == "pick_01" and back.rate_hz == 100.0
    np.testing.assert_array_equal(back.t, demo.t)
    np.testing.assert_array_equal(back.positions, demo.positions)
    np.testing.assert_allclose(back.quaternions, demo.quaternions, atol=1e-15)
    np.testing.assert_allclose(back.frames["object"], demo.frames["object"], atol=1e-15)
    # readable without this package
    raw = np.loadtxt(path, delimiter=",", skiprows=1)
    assert raw.shape == (40, 8)
    assert path.read_text().splitlines()[0] == CSV_HEADER
    meta = json.loads((tmp_path / "pick_01.json").read_text())
    assert meta["format"] == "tidybot-demonstration" and meta["version"] == 1
    assert set(meta["frames"]["object"]) == {"position", "quaternion"}
    assert not list(tmp_path.glob(".tmp-*"))  # no temporary file left behind


def test_writing_refuses_to_overwrite(tmp_path: Path) -> None:
    demo = synthetic_demos(1, 20)[0]
    write_demonstration(tmp_path / "a.csv", demo)
    before = (tmp_path / "a.csv").read_bytes()
    with pytest.raises(FileExistsError, match="a.csv already exists; pass --overwrite"):
        write_demonstration(tmp_path / "a.csv", synthetic_demos(1, 30, seed=1)[0])
    assert (tmp_path / "a.csv").read_bytes() == before
    write_demonstration(tmp_path / "a.csv", synthetic_demos(1, 30, seed=1)[0], overwrite=True)
    assert len(read_demonstration(tmp_path / "a.csv")[0]) == 30


def test_reading_a_folder_and_bad_files(tmp_path: Path) -> None:
    demos = synthetic_demos(3, 25)
    write_demonstrations(tmp_path, demos)
    back, dropped = read_demonstrations(tmp_path)
    assert [d.name for d in back] == ["demo_000", "demo_001", "demo_002"] and dropped == [0, 0, 0]
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no demonstration files"):
        read_demonstrations(tmp_path / "empty")
    # a recorder's file with repeated timestamps and a NaN
    rows = demos[0].as_array()
    rows[5, 0] = rows[4, 0]
    np.savetxt(tmp_path / "demo_000.csv", rows, delimiter=",", header=CSV_HEADER, comments="")
    assert read_demonstration(tmp_path / "demo_000.csv")[1] == 1
    rows[7, 2] = np.nan
    np.savetxt(tmp_path / "demo_000.csv", rows, delimiter=",", header=CSV_HEADER, comments="")
    with pytest.raises(ValueError, match="demo_000: positions contains NaN or inf"):
        read_demonstration(tmp_path / "demo_000.csv")
    (tmp_path / "demo_001.json").unlink()
    with pytest.raises(ValueError, match="demo_001.json: metadata file missing"):
        read_demonstration(tmp_path / "demo_001.csv")
    (tmp_path / "demo_002.json").write_text('{"format": "tidybot-demonstration", "version": 7}')
    with pytest.raises(ValueError, match="version 7, this toolkit reads version 1"):
        read_demonstration(tmp_path / "demo_002.csv")
    (tmp_path / "x.csv").write_text("time,a,b\n1,2,3\n")
    (tmp_path / "x.json").write_text(json.dumps({"format": "tidybot-demonstration", "version": 1}))
    with pytest.raises(ValueError, match="header must be"):
        read_demonstration(tmp_path / "x.csv")
