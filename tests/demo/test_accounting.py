"""Every outcome of an attempt, classified from constructed ground-truth snapshots."""

from __future__ import annotations

import numpy as np
import pytest

from demo.accounting import Watch, classify, grasp_heading, left_cause, moved, pose_errors
from geometry.transforms import rotation_about_z, transform_from


def at(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    return transform_from(rotation_about_z(yaw), [x, y, z])


BEFORE = {"a": at(0.5, 0.0), "b": at(0.5, 0.2), "c": at(0.6, -0.2)}
TCP_OVER_BIN = np.array([0.45, -0.62, 0.14])


def watch(**snapshots: object) -> Watch:
    w = Watch(before=dict(BEFORE), on_table=set(BEFORE))
    for k, v in snapshots.items():
        setattr(w, k, v)
    return w


def with_(base: dict, **poses: np.ndarray) -> dict:
    return {**base, **poses}


LIFTED_A = with_(BEFORE, a=at(0.5, 0.0, 0.1))
A_IN_HAND = with_(BEFORE, a=at(*(TCP_OVER_BIN - [0, 0, 0.02])))


def test_an_estimate_far_from_every_clamp_is_a_false_detection() -> None:
    outcome, target, _ = classify(watch(after=dict(BEFORE)), at(0.3, 0.1), False, 60.0)
    assert (outcome, target) == ("false_detection", "none")


def test_a_plan_that_never_ran_is_path_unreachable() -> None:
    assert classify(watch(after=dict(BEFORE)), at(0.501, 0.0), True, 60.0)[:2] == ("path_unreachable", "a")


def test_a_clamp_that_ended_in_the_bin_is_placed() -> None:
    w = watch(lifted=LIFTED_A, at_release=A_IN_HAND, tcp_at_release=TCP_OVER_BIN, after=dict(BEFORE))
    w.in_bin_after = {"a"}
    assert classify(w, at(0.501, 0.0), False, 60.0)[:2] == ("placed", "a")


def test_a_failure_with_a_bad_estimate_is_blamed_on_the_pose() -> None:
    w = watch(closed=dict(BEFORE), after=dict(BEFORE))
    assert classify(w, at(0.508, 0.0), False, 60.0)[0] == "pose_error"  # 8 mm off
    assert classify(w, at(0.501, 0.0, yaw=np.radians(15)), False, 60.0)[0] == "pose_error"
    # a half turn of the estimate is no error for a symmetric hand
    assert classify(w, at(0.501, 0.0, yaw=np.pi), False, 60.0)[0] == "grasp_missed"


def test_nothing_rising_with_the_hand_is_a_missed_grasp() -> None:
    w = watch(closed=dict(BEFORE), lifted=dict(BEFORE), after=dict(BEFORE))
    assert classify(w, at(0.501, 0.0), False, 60.0)[0] == "grasp_missed"


def test_a_clamp_lost_in_transport_slipped() -> None:
    fell = with_(BEFORE, a=at(0.52, -0.3))
    w = watch(lifted=LIFTED_A, at_release=fell, tcp_at_release=TCP_OVER_BIN, after=fell)
    assert classify(w, at(0.501, 0.0), False, 60.0)[0] == "slipped"


def test_a_clamp_let_go_over_the_bin_that_missed_it_dropped_outside() -> None:
    beside = with_(BEFORE, a=at(0.45, -0.75))
    w = watch(lifted=LIFTED_A, at_release=A_IN_HAND, tcp_at_release=TCP_OVER_BIN, after=beside)
    assert classify(w, at(0.501, 0.0), False, 60.0)[0] == "dropped_outside_bin"


def test_an_attempt_past_its_budget_is_a_timeout() -> None:
    beside = with_(BEFORE, a=at(0.45, -0.75))
    w = watch(lifted=LIFTED_A, at_release=A_IN_HAND, tcp_at_release=TCP_OVER_BIN, after=beside, sim_seconds=61.0)
    assert classify(w, at(0.501, 0.0), False, 60.0)[0] == "timeout"


def test_other_clamps_moved_more_than_5_mm_were_disturbed() -> None:
    after = with_(BEFORE, b=at(0.5, 0.207), c=at(0.6, -0.203))  # b 7 mm, c 3 mm
    w = watch(lifted=LIFTED_A, at_release=A_IN_HAND, tcp_at_release=TCP_OVER_BIN, after=after)
    w.in_bin_after = {"a"}
    assert classify(w, at(0.501, 0.0), False, 60.0) == ("placed", "a", ["b"])
    assert moved(BEFORE, after, {"b", "c"}, tolerance_mm=2.0) == ["b", "c"]


def test_pose_errors_use_the_grasped_axis() -> None:
    assert pose_errors(at(0.5, 0.003, yaw=np.radians(184)), at(0.5, 0.0)) == pytest.approx((3.0, 4.0))
    standing = np.eye(4)
    standing[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]  # x up: the grasp aligns with y
    assert np.degrees(grasp_heading(standing)) == pytest.approx(90.0)


@pytest.mark.parametrize(
    ("placed", "reachable", "left", "visible", "cause"),
    [
        (True, True, None, 1.0, None),
        (False, False, "not_detected", 1.0, None),  # out of reach: not the robot's fault
        (False, True, "not_detected", 0.1, "hidden"),  # the camera saw a tenth of it at the start
        (False, True, "not_detected", 0.6, "not_detected"),
        (False, True, "not_detected", None, "hidden"),  # no visibility on record
        (False, True, "given_up", 0.9, "given_up"),
        (False, True, "refused", 0.9, "refused"),  # the hand's check took it for something else
        (False, True, "timeout", 0.9, "timeout"),
        (False, True, None, 0.9, "lost"),  # neither on the table nor in the bin
    ],
)
def test_left_cause(placed: bool, reachable: bool, left: str | None, visible: float | None, cause: str | None) -> None:
    clamp = {"name": "a", "placed": placed, "reachable": reachable, "left": left, "visible": visible}
    assert left_cause(clamp) == cause
