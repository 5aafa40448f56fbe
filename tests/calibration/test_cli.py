"""The CLI end to end on a rendered capture, and every kind of bad input: one line, exit status 2."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from calibration import load_handeye
from calibration.board import Chessboard
from calibration.board_pose import solve_pnp
from calibration.bundle import DISTORTION_TERMS
from calibration.cli import main
from calibration.corners import list_images
from calibration.handeye import ALL_METHODS, consistency
from calibration.io import load_robot_poses, write_json
from calibration.pipeline import detect_all
from geometry.transforms import invert_transform, transform_error
from tests.calibration.conftest import N_POSES, SimCapture


def errors(T: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    return transform_error(T, truth)


def bad_input(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run the CLI, expect exit status 2 (returned, or argparse's exit) and return its single error line."""
    try:
        code = main([*args, "--quiet"])
    except SystemExit as exc:
        code = exc.code  # type: ignore[assignment]
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"python -m calibration {args[0]}: error: ") and "\n" not in err, err
    return err


@pytest.fixture(scope="module")
def calibrated(sim_capture: SimCapture, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """camera.json (calibrated from the renders), camera_gt.json (the true K) and handeye.json from both."""
    d = tmp_path_factory.mktemp("cli")
    images = str(sim_capture.out / "images")
    poses = str(sim_capture.out / "robot_poses.json")
    cam = d / "camera.json"
    assert (
        main(["intrinsics", "--images", images, "--board", "9x6", "--square", "0.03", "--out", str(cam), "--quiet"])
        == 0
    )
    gt = sim_capture.ground_truth
    cam_gt = write_json(d / "camera_gt.json", {"K": gt["K"], "dist": gt["dist"], "image_size": gt["image_size"]})
    out = {"camera": cam, "camera_gt": cam_gt, "dir": d}
    for key, c in (("handeye", cam), ("handeye_gt", cam_gt)):
        he = d / f"{key}.json"
        args = ["handeye", "--images", images, "--robot-poses", poses, "--camera", str(c), "--out", str(he), "--quiet"]
        assert main(args) == 0
        out[key] = he
    return out


def test_intrinsics_json_layout(calibrated: dict[str, Path]) -> None:
    cam = json.loads(calibrated["camera"].read_text())
    assert set(cam) >= {"K", "dist", "image_size", "rms", "per_view_rms", "used", "rejected"}
    assert np.asarray(cam["K"]).shape == (3, 3) and len(cam["dist"]) == 5 and cam["image_size"] == [640, 480]
    assert len(cam["used"]) == N_POSES and cam["rejected"] == [] and set(cam["per_view_rms"]) == set(cam["used"])
    overlays = sorted((calibrated["dir"] / "camera_viz").glob("*_overlay.png"))
    assert len(overlays) == N_POSES


def test_handeye_from_renders_with_the_true_intrinsics(sim_capture: SimCapture, calibrated: dict[str, Path]) -> None:
    rot, trans = errors(load_handeye(calibrated["handeye_gt"]), sim_capture.T_base_camera)
    assert rot < 0.05 and trans < 0.5
    report = json.loads(calibrated["handeye_gt"].read_text())
    assert report["refined"] and report["residuals"]["reprojection_rms_px"] < 0.2
    Y = np.asarray(report["T_gripper_board"])
    assert errors(Y, np.asarray(sim_capture.ground_truth["T_gripper_board"]))[1] < 1.0


def test_handeye_from_renders_with_calibrated_intrinsics(sim_capture: SimCapture, calibrated: dict[str, Path]) -> None:
    report = json.loads(calibrated["handeye"].read_text())
    assert set(report) >= {
        "T_base_camera",
        "T_gripper_board",
        "method",
        "methods",
        "residuals",
        "pairs_used",
        "warnings",
    }
    assert set(report["methods"]) == set(ALL_METHODS) and report["method"] in ALL_METHODS
    assert report["pairs_used"] == N_POSES
    assert set(report["residuals"]) >= {"rotation_deg", "translation_mm", "point_mm", "reprojection_rms_px"}
    # 8 views: the intrinsics, not the hand-eye solver, limit the accuracy here (see bench/calibration.py)
    rot, trans = errors(np.asarray(report["T_base_camera"]), sim_capture.T_base_camera)
    assert rot < 0.5 and trans < 5.0
    viz = calibrated["dir"] / "handeye_viz"
    assert len(list(viz.glob("*_reprojection.png"))) == N_POSES and (viz / "handeye.rrd").stat().st_size > 10_000


def test_refine_intrinsics_writes_camera_refined(
    sim_capture: SimCapture, calibrated: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "he.json"
    args = [
        "handeye",
        "--images",
        str(sim_capture.out / "images"),
        "--robot-poses",
        str(sim_capture.out / "robot_poses.json"),
    ]
    args += ["--camera", str(calibrated["camera"]), "--out", str(out), "--refine-intrinsics", "--no-viz", "--quiet"]
    assert main(args) == 0
    report = json.loads(out.read_text())
    K = np.asarray(report["camera_refined"]["K"])
    assert abs(K[0, 0] - sim_capture.config.camera.K()[0, 0]) < 3.0
    assert any("camera_refined" in w for w in report["warnings"])
    assert not (tmp_path / "he_viz").exists()
    # the bundle adjustment's bookkeeping, added beside the refinement's fields
    ba = report["refinement"]
    assert report["camera_refined"]["distortion_model"] == ba["distortion"] and ba["distortion"] in DISTORTION_TERMS
    assert set(ba["bic"]) == {"none", "k1k2", "k1k2p1p2"} and ba["dropped_views"] == []
    total = N_POSES * 54
    assert ba["corners_total"] == total and total - 5 <= ba["corners_used"] <= total  # 431 kept on this capture
    assert sum(v["corners_rejected"] for v in report["views"].values()) == total - ba["corners_used"]
    assert 0.03 < ba["noise_px"] < 0.1 and report["residuals"]["reprojection_rms_px"] < 0.2
    # the consistency residuals are those of the board poses under the refined intrinsics, not camera.json's
    det = detect_all(list_images(sim_capture.out / "images"), Chessboard(9, 6, 0.03), progress=False)
    obj = Chessboard(9, 6, 0.03).object_points()
    dist = np.asarray(report["camera_refined"]["dist"])
    c = np.stack([solve_pnp(det.corners[f.name], obj, K, dist)[0] for f in det.files])  # type: ignore[arg-type]
    g = load_robot_poses(sim_capture.out / "robot_poses.json")[1]
    X, Y = np.asarray(report["T_base_camera"]), np.asarray(report["T_gripper_board"])
    point, rot, trans = consistency(g, c, X, Y, obj)
    res = report["residuals"]
    assert abs(point - res["point_mm"]) < 1e-6 and abs(rot - res["rotation_deg"]) < 1e-6
    assert abs(trans - res["translation_mm"]) < 1e-6


def test_refine_intrinsics_with_a_named_distortion_model_and_every_corner(
    sim_capture: SimCapture, calibrated: dict[str, Path], tmp_path: Path
) -> None:
    out = tmp_path / "he.json"
    args = ["handeye", "--images", str(sim_capture.out / "images"), "--camera", str(calibrated["camera"])]
    args += ["--robot-poses", str(sim_capture.out / "robot_poses.json"), "--out", str(out), "--no-viz", "--quiet"]
    assert main([*args, "--refine-intrinsics", "--refine-distortion", "k1k2p1p2", "--reject-sigma", "0"]) == 0
    report = json.loads(out.read_text())
    ba = report["refinement"]
    assert ba["distortion"] == "k1k2p1p2" and ba["bic"] == {} and ba["corners_used"] == ba["corners_total"]
    assert report["camera_refined"]["distortion_model"] == "k1k2p1p2"
    assert np.all(np.asarray(report["camera_refined"]["dist"])[:4] != 0.0)


def test_a_view_with_a_wrong_robot_pose_is_left_out(
    sim_capture: SimCapture, calibrated: dict[str, Path], tmp_path: Path
) -> None:
    poses = json.loads((sim_capture.out / "robot_poses.json").read_text())
    poses["poses"][3]["T_base_gripper"][0][3] += 0.02  # the robot reported 20 mm off for one image
    bad = write_json(tmp_path / "poses.json", poses)
    out = tmp_path / "he.json"
    args = ["handeye", "--images", str(sim_capture.out / "images"), "--camera", str(calibrated["camera"])]
    args += ["--robot-poses", str(bad), "--out", str(out), "--refine-intrinsics", "--no-viz", "--quiet"]
    assert main(args) == 0
    report = json.loads(out.read_text())
    view = report["views"]["003.png"]
    assert view["left_out_by_bundle_adjustment"] and not view["used"] and view["corners_rejected"] == 54
    assert report["refinement"]["dropped_views"] == [3] and report["pairs_used"] == N_POSES - 1
    assert any("left out whole views" in w and "003.png" in w for w in report["warnings"])
    # measured 0.008 deg, 0.17 mm (the closed-form methods, which used the view: 0.06 deg, 6 mm residual)
    rot, trans = errors(np.asarray(report["T_base_camera"]), sim_capture.T_base_camera)
    assert rot < 0.05 and trans < 0.5
    assert report["residuals"]["point_mm"] < 1.0  # over the kept views; with the bad one: 7 mm


# ---------------------------------------------------------------- bad input
def test_wrong_board_size_suggests_the_inner_corner_count(
    sim_capture: SimCapture, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for f in sorted((sim_capture.out / "images").glob("*.png"))[:3]:
        shutil.copy(f, tmp_path / f.name)
    err = bad_input(
        ["intrinsics", "--images", str(tmp_path), "--board", "8x6", "--out", str(tmp_path / "c.json")], capsys
    )
    assert "found in none" in err and "INNER corners, columns x rows" in err
    assert not (tmp_path / "c.json").exists()


def test_fewer_than_three_views(sim_capture: SimCapture, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for f in sorted((sim_capture.out / "images").glob("*.png"))[:2]:
        shutil.copy(f, tmp_path / f.name)
    err = bad_input(
        ["intrinsics", "--images", str(tmp_path), "--out", str(tmp_path / "c.json"), "--square", "0.03"], capsys
    )
    assert "at least 3" in err


def test_image_and_pose_counts_must_match(
    sim_capture: SimCapture, calibrated: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    poses = json.loads((sim_capture.out / "robot_poses.json").read_text())
    poses["poses"] = poses["poses"][:-1]
    p = write_json(tmp_path / "poses.json", poses)
    args = ["handeye", "--images", str(sim_capture.out / "images"), "--robot-poses", str(p)]
    err = bad_input([*args, "--camera", str(calibrated["camera"]), "--out", str(tmp_path / "h.json")], capsys)
    assert f"{N_POSES} images but {N_POSES - 1} robot poses" in err and "007.png" in err
    plain = write_json(tmp_path / "plain.json", [e["T_base_gripper"] for e in poses["poses"]])
    args = ["handeye", "--images", str(sim_capture.out / "images"), "--robot-poses", str(plain)]
    err = bad_input([*args, "--camera", str(calibrated["camera"]), "--out", str(tmp_path / "h.json")], capsys)
    assert "pair up" in err


def test_unreadable_image(sim_capture: SimCapture, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for f in sorted((sim_capture.out / "images").glob("*.png"))[:4]:
        shutil.copy(f, tmp_path / f.name)
    (tmp_path / "004.png").write_bytes(b"\x89PNG truncated")
    err = bad_input(["intrinsics", "--images", str(tmp_path), "--out", str(tmp_path / "c.json")], capsys)
    assert "cannot read image" in err and "004.png" in err


def test_non_rigid_and_inverted_robot_poses(
    sim_capture: SimCapture, calibrated: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    poses = json.loads((sim_capture.out / "robot_poses.json").read_text())
    base = ["handeye", "--images", str(sim_capture.out / "images"), "--camera", str(calibrated["camera"])]
    sheared = json.loads(json.dumps(poses))
    sheared["poses"][2]["T_base_gripper"][0][1] += 0.05
    p = write_json(tmp_path / "sheared.json", sheared)
    err = bad_input([*base, "--robot-poses", str(p), "--out", str(tmp_path / "h.json")], capsys)
    assert "robot pose 2" in err and "not orthonormal" in err
    inverted = json.loads(json.dumps(poses))
    for e in inverted["poses"]:
        e["T_base_gripper"] = invert_transform(np.asarray(e["T_base_gripper"])).tolist()
    p = write_json(tmp_path / "inverted.json", inverted)
    err = bad_input([*base, "--robot-poses", str(p), "--out", str(tmp_path / "h.json")], capsys)
    assert "look inverted" in err


def test_existing_outputs_are_not_overwritten(calibrated: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    before = calibrated["camera"].read_bytes()
    err = bad_input(["intrinsics", "--images", "/nonexistent", "--out", str(calibrated["camera"])], capsys)
    assert "already exists" in err and "--overwrite" in err
    assert calibrated["camera"].read_bytes() == before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["capture-sim", "--poses", "0"], "argument --poses: expected an integer >= 1, got '0'"),
        (["capture-sim", "--supersample", "0"], "argument --supersample: expected an integer >= 1, got '0'"),
        (["capture-sim", "--noise", "-1"], "argument --noise: expected a number >= 0, got '-1'"),
        (["capture-sim", "--seed", "-3"], "argument --seed: expected an integer >= 0, got '-3'"),
        (["intrinsics", "--images", "x", "--square", "0"], "argument --square: expected a number > 0, got '0'"),
        (
            ["intrinsics", "--images", "x", "--outlier-factor", "nan"],
            "argument --outlier-factor: expected a number > 0",
        ),
        (["handeye", "--samples", "x.json", "--reject-sigma", "-1"], "argument --reject-sigma: expected a number >= 0"),
    ],
)
def test_a_bad_number_is_refused_before_any_work(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = bad_input([*args, "--out", str(tmp_path / "o")], capsys)
    assert message in err and err.endswith(" (see --help)")
    assert list(tmp_path.iterdir()) == []


def test_handeye_argument_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = bad_input(["handeye", "--images", str(tmp_path), "--out", str(tmp_path / "h.json")], capsys)
    assert "--robot-poses" in err and "--camera" in err
    err = bad_input(["handeye", "--samples", str(tmp_path / "none.json"), "--out", str(tmp_path / "h.json")], capsys)
    assert "does not exist" in err
    err = bad_input(
        ["handeye", "--samples", "x.json", "--methods", "TSAI,FOO", "--out", str(tmp_path / "h.json")], capsys
    )
    assert "FOO" in err
    images = ["handeye", "--images", str(tmp_path), "--robot-poses", "p.json", "--camera", "c.json"]
    err = bad_input([*images, "--refine-distortion", "none", "--out", str(tmp_path / "h.json")], capsys)
    assert "--refine-distortion" in err and "--refine-intrinsics" in err
    err = bad_input([*images, "--reject-sigma", "-1", "--out", str(tmp_path / "h.json")], capsys)
    assert "--reject-sigma" in err
    err = bad_input(["handeye", "--samples", "x.json", "--refine-distortion", "none", "--out", "h.json"], capsys)
    assert "either --samples" in err
