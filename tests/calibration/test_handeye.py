"""Eye-to-hand solvers on synthetic pose pairs, and every known trap."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calibration.errors import CalibrationError
from calibration.handeye import (
    ALL_METHODS,
    HAND_EYE_METHODS,
    calibrate_hand_eye,
    consistency,
    fit_gripper_board,
    is_identity,
    motion_summary,
    run_method,
    solve_opencv,
    solve_robot_world,
    virtual_points,
)
from geometry.transforms import invert_transform, rotation_about_axis, rotation_error_deg, transform_from
from tests.calibration.synthetic import T_BASE_CAMERA, T_GRIPPER_BOARD, pose_pairs, rotation_angle_deg


def errors(T: np.ndarray) -> tuple[float, float]:
    """Rotation (deg) and translation (mm) error against the synthetic truth."""
    return rotation_angle_deg(T[:3, :3], T_BASE_CAMERA[:3, :3]), 1000.0 * float(
        np.linalg.norm(T[:3, 3] - T_BASE_CAMERA[:3, 3])
    )


@pytest.mark.parametrize("method", list(HAND_EYE_METHODS))
def test_every_opencv_method_is_exact_on_noise_free_pairs(method: str) -> None:
    g, c = pose_pairs(np.random.default_rng(0), 12)
    rot, trans = errors(solve_opencv(g, c, method=method))
    assert rot < 1e-8 and trans < 1e-6  # measured at most 4e-12 deg and 3e-11 mm over 80 seeded pair sets


@pytest.mark.parametrize("method", ["RWHE_SHAH", "RWHE_LI"])
def test_robot_world_methods_return_both_transforms(method: str) -> None:
    g, c = pose_pairs(np.random.default_rng(1), 12)
    X, Y = solve_robot_world(g, c, method=method)
    rot, trans = errors(X)
    assert rot < 1e-8 and trans < 1e-6
    np.testing.assert_allclose(Y, T_GRIPPER_BOARD, atol=1e-8)


def test_noisy_pairs_are_recovered_and_the_lowest_residual_wins() -> None:
    g, c = pose_pairs(np.random.default_rng(2), 20, noise_deg=0.05, noise_mm=0.3)
    sol = calibrate_hand_eye(g, c)
    assert sol.best == min((r for r in sol.methods.values() if r.ok), key=lambda r: r.residual_mm).name
    rot, trans = errors(sol.T_base_camera)
    assert rot < 0.1 and trans < 2.0
    assert set(sol.methods) == set(ALL_METHODS)


def test_consistency_is_zero_for_the_truth_and_grows_with_an_error() -> None:
    g, c = pose_pairs(np.random.default_rng(3), 10)
    pts = virtual_points(0.1)
    Y = fit_gripper_board(g, c, T_BASE_CAMERA)
    np.testing.assert_allclose(Y, T_GRIPPER_BOARD, atol=1e-10)
    assert consistency(g, c, T_BASE_CAMERA, Y, pts)[0] < 1e-9
    shifted = T_BASE_CAMERA.copy()
    shifted[0, 3] += 0.01
    point_mm, _, _ = consistency(g, c, shifted, fit_gripper_board(g, c, shifted), pts)
    assert point_mm > 1.0


# ------------------------------------------------------------------ traps
def test_trap_opencv_needs_inverted_robot_poses_for_eye_to_hand() -> None:
    g, c = pose_pairs(np.random.default_rng(4), 12)
    # as-is, OpenCV raises nothing and returns a wrong answer
    R, t = cv2.calibrateHandEye(
        list(g[:, :3, :3]), list(g[:, :3, 3:4]), list(c[:, :3, :3]), list(c[:, :3, 3:4]), method=cv2.CALIB_HAND_EYE_PARK
    )
    wrong = transform_from(np.asarray(R), np.asarray(t).ravel())
    assert 1000.0 * np.linalg.norm(wrong[:3, 3] - T_BASE_CAMERA[:3, 3]) > 100.0  # its R need not be a rotation
    # the wrapper inverts them and is exact
    rot, trans = errors(solve_opencv(g, c, method="PARK"))
    assert rot < 1e-8 and trans < 1e-6


def test_trap_inverted_robot_poses_are_detected() -> None:
    g, c = pose_pairs(np.random.default_rng(5), 12, noise_deg=0.02, noise_mm=0.1)
    with pytest.raises(CalibrationError, match="look inverted.*T_base_gripper"):
        calibrate_hand_eye(invert_transform(g), c)


def test_trap_method_must_be_passed_by_keyword() -> None:
    g, c = pose_pairs(np.random.default_rng(6), 12, noise_deg=0.1, noise_mm=1.0)
    A = invert_transform(g)
    args = (list(A[:, :3, :3]), list(A[:, :3, 3:4]), list(c[:, :3, :3]), list(c[:, :3, 3:4]))
    tsai = cv2.calibrateHandEye(*args, method=cv2.CALIB_HAND_EYE_TSAI)[0]
    park = cv2.calibrateHandEye(*args, method=cv2.CALIB_HAND_EYE_PARK)[0]
    positional = cv2.calibrateHandEye(*args, cv2.CALIB_HAND_EYE_PARK)[0]  # lands in the R_cam2gripper slot
    assert np.abs(tsai - park).max() > 1e-6  # the methods really differ on noisy data ...
    np.testing.assert_array_equal(positional, tsai)  # ... and a positional PARK silently ran TSAI
    np.testing.assert_allclose(solve_opencv(g, c, method="PARK")[:3, :3], park, atol=1e-12)
    with pytest.raises(TypeError):
        solve_opencv(g, c, "PARK")  # type: ignore[misc]  # the wrapper's method is keyword-only too


def test_trap_tsai_returns_identity_for_small_rotations() -> None:
    g, c = pose_pairs(np.random.default_rng(7), 10, max_deg=6.0, noise_deg=0.01, noise_mm=0.05)
    assert motion_summary(g)["tsai_pairs"] < 2
    assert is_identity(solve_opencv(g, c, method="TSAI"))  # OpenCV >= 4.10 logs one line, raises nothing
    r = run_method("TSAI", g, c, virtual_points(0.1))
    assert not r.ok and "identity" in r.message
    sol = calibrate_hand_eye(g, c)
    assert sol.best != "TSAI" and not sol.methods["TSAI"].ok
    assert any("TSAI" in w and "larger rotations" in w for w in sol.warnings)


def test_trap_single_axis_motion_is_degenerate() -> None:
    g, c = pose_pairs(np.random.default_rng(8), 12, max_deg=60.0, axis=np.array([0.2, 0.1, 1.0]))
    assert motion_summary(g)["axis_spread"] < 1e-6
    with pytest.raises(CalibrationError, match="single axis"):
        calibrate_hand_eye(g, c)


def test_nearly_single_axis_motion_gives_a_warning() -> None:
    rng = np.random.default_rng(9)
    g, c = pose_pairs(rng, 12, max_deg=60.0, axis=np.array([0.0, 0.0, 1.0]))
    wobble = np.stack(
        [transform_from(rotation_about_axis([1.0, 0.0, 0.0], np.radians(rng.uniform(-6, 6))), [0, 0, 0]) for _ in g]
    )
    g2 = g @ wobble
    c2 = invert_transform(T_BASE_CAMERA) @ g2 @ T_GRIPPER_BOARD
    spread = motion_summary(g2)["axis_spread"]
    assert 0.05 < spread < 0.2
    assert any("nearly about one axis" in w for w in calibrate_hand_eye(g2, c2).warnings)


def test_tiny_rotations_are_an_error() -> None:
    g, c = pose_pairs(np.random.default_rng(10), 8, max_deg=1.5)
    with pytest.raises(CalibrationError, match="rotates at most"):
        calibrate_hand_eye(g, c)


def test_too_few_or_unpaired_poses_are_errors() -> None:
    g, c = pose_pairs(np.random.default_rng(11), 5)
    with pytest.raises(CalibrationError, match="at least 3"):
        calibrate_hand_eye(g[:2], c[:2])
    with pytest.raises(CalibrationError, match="pair up"):
        calibrate_hand_eye(g, c[:4])


def test_motion_summary_of_known_rotations() -> None:
    # three poses: identity, 90 deg about x, 90 deg about y (all in the gripper frame)
    Rs = [np.eye(3), rotation_about_axis([1, 0, 0], np.pi / 2), rotation_about_axis([0, 1, 0], np.pi / 2)]
    g = np.stack([transform_from(R, [0.0, 0.0, 0.0]) for R in Rs])
    s = motion_summary(g)
    assert s["max_rotation_deg"] == pytest.approx(120.0)  # Rx(90)^T Ry(90) turns by 120 deg
    assert s["median_rotation_deg"] == pytest.approx(90.0)
    assert s["tsai_pairs"] == 2  # 90 deg pairs qualify (2 sin 45 = 1.41), the 120 deg one not (1.73 > 1.7)
    assert s["axis_spread"] > 0.5


def test_trap_tsai_is_singular_for_a_camera_turned_by_180_degrees() -> None:
    from sim.workcell import workstation_camera_pose

    X = workstation_camera_pose()  # looks back at the robot: turned by exactly 180 degrees
    assert rotation_error_deg(np.eye(3), X[:3, :3]) == pytest.approx(180.0)
    g, c = pose_pairs(np.random.default_rng(12), 12, T_base_camera=X)
    tsai, park = solve_opencv(g, c, method="TSAI"), solve_opencv(g, c, method="PARK")
    assert rotation_error_deg(tsai[:3, :3], X[:3, :3]) > 90.0  # wrong even on exact data
    assert rotation_angle_deg(park[:3, :3], X[:3, :3]) < 1e-8
    sol = calibrate_hand_eye(g, c)
    assert sol.best != "TSAI" and any("tan(theta/2)" in w for w in sol.warnings)
