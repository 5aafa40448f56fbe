"""Which detections the cleanup acts on: fit thresholds, the see-through refusal and memory across looks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from demo.cleanup import (
    Cleanup,
    LookConfig,
    Memory,
    checks_out,
    fits,
    near,
    needs_check,
    plausible,
    seen_whole,
    spans_a_clamp,
)
from pose.records import ObjectPose

CFG = LookConfig()


def estimate(score: float, residual: float, inliers: float, fit_score: float = 0.004, points: int = 120) -> ObjectPose:
    return ObjectPose(
        T_base_object=np.eye(4),
        category_id=2,
        score=score,
        n_points=points,
        position_std=np.full(3, 1e-3),
        yaw_std=0.01,
        has_yaw=True,
        method="robust",
        bbox_xyxy=np.zeros(4),
        detection_index=0,
        residual=residual,
        info={"inliers": inliers, "fit_score": fit_score},
    )


@pytest.mark.parametrize(
    ("pose", "kept_here", "fitted_here", "expected"),
    [
        (estimate(0.8, 0.0024, 0.70), False, False, True),  # strong, fits within the strong thresholds
        (estimate(0.8, 0.0026, 0.70), False, False, False),  # residual above 2.5 mm
        (estimate(0.8, 0.0020, 0.66), False, False, False),  # too few points on the surface
        (estimate(0.8, 0.0026, 0.66), True, False, True),  # ... but an earlier look kept a clamp here
        (estimate(0.8, 0.0031, 0.70), True, False, False),  # ... within the looser thresholds only
        (estimate(0.8, 0.0015, 0.95, fit_score=0.012), False, False, False),  # the clamp would hide what is seen
        (estimate(0.8, 0.0015, 0.95, fit_score=0.012), True, False, True),  # ... a little: tracked, it passes
        (estimate(0.8, 0.0015, 0.95, fit_score=0.015), True, False, False),  # ... more: it does not
        (estimate(0.8, 0.0015, 0.95, points=20), False, False, False),  # too few points
        (estimate(0.3, 0.0017, 0.85), False, False, True),  # weak, confirmed by a tight fit
        (estimate(0.3, 0.0020, 0.85), False, False, False),  # weak, the fit is not tight enough
        (estimate(0.3, 0.0020, 0.75), False, True, True),  # ... but it fitted as well at this place before
        (estimate(0.3, 0.0020, 0.75), True, False, True),  # ... or an earlier look kept a clamp here
        (estimate(0.3, 0.0026, 0.75), False, True, False),  # persistence never goes below the strong fit
        (estimate(0.3, 0.0026, 0.75), True, False, False),  # ... nor does a weak detection where one was kept
    ],
)
def test_plausible(pose: ObjectPose, kept_here: bool, fitted_here: bool, expected: bool) -> None:
    assert plausible(pose, CFG, kept_here, fitted_here) is expected


def test_fits_and_near() -> None:
    assert fits(estimate(0.9, 0.0025, 0.68), CFG, CFG.max_residual, CFG.min_inliers)
    assert not fits(estimate(0.9, 0.0025, 0.68, fit_score=CFG.max_fit_score + 1e-6), CFG, 1.0, 0.0)
    places = [np.array([0.5, 0.1, 0.0]), np.array([0.3, -0.2, 0.02])]
    assert near(np.array([0.5, 0.119, 0.0]), places) and not near(np.array([0.5, 0.121, 0.0]), places)
    assert not near(np.zeros(3), [])


class Refitter:
    """Stands in for demo.perception.Perception.refit_as: the estimate it gives for a resting pose."""

    def __init__(self, found: ObjectPose | None) -> None:
        self.found = found
        self.asked: list[tuple[str, ...]] = []
        self.excluded: list[set[str]] = []

    def refit_as(self, pose: ObjectPose, capture: object, resting: tuple[str, ...]) -> ObjectPose | None:
        self.asked.append(resting)
        return self.found

    def refit_without(self, pose: ObjectPose, capture: object, excluded: set[str]) -> ObjectPose | None:
        self.excluded.append(excluded)
        return self.found


def memory_of(places: list[np.ndarray], resting: list[str], refitter: Refitter) -> Cleanup:
    """A cleanup that remembers clamps kept at ``places`` in those resting poses (no world: nothing is over the bin)."""
    cleanup = Cleanup.__new__(Cleanup)
    cleanup.look_cfg, cleanup.perception, cleanup.memory = CFG, refitter, Memory()
    cleanup.kept_places, cleanup.kept_resting = places, resting
    cleanup.on_table = lambda p: True  # type: ignore[method-assign]
    return cleanup


def test_a_refused_estimate_is_fitted_again_in_the_resting_pose_kept_at_its_place() -> None:
    good, bad = estimate(0.8, 0.0015, 0.9), estimate(0.8, 0.0035, 0.5)
    places = [np.array([0.5, 0.1, 0.0]), np.array([0.3, -0.2, 0.0])]
    refitter = Refitter(good)
    cleanup = memory_of(places, ["on_side", "leaning"], refitter)
    assert cleanup.in_kept_pose(bad, np.array([0.3, -0.19, 0.0]), None) is good
    assert refitter.asked == [("leaning",)]  # the pose kept at the nearer place
    assert cleanup.in_kept_pose(bad, np.array([0.4, 0.0, 0.0]), None) is None  # nothing kept here
    assert refitter.asked == [("leaning",)]
    assert memory_of(places, ["on_side", "leaning"], Refitter(bad)).in_kept_pose(bad, places[0], None) is None
    assert memory_of([], [], refitter).in_kept_pose(bad, places[0], None) is None


def test_after_a_missed_grasp_the_other_resting_poses_get_their_turn() -> None:
    place = np.array([0.5, 0.1, 0.0])
    kept = replace(estimate(0.8, 0.0015, 0.9), info={"inliers": 0.9, "fit_score": 0.004, "resting_pose": "on_side"})
    other = replace(kept, info={**kept.info, "resting_pose": "leaning"})
    refitter = Refitter(other)
    cleanup = memory_of([], [], refitter)
    assert cleanup.in_other_pose(kept, place, None) is None  # no grasp missed here yet
    cleanup.memory.note_miss(place, "on_side")
    assert (
        cleanup.memory.missed_poses(place + 0.01) == {"on_side"} and cleanup.memory.missed_poses(place + 0.1) == set()
    )
    assert cleanup.in_other_pose(kept, place + 0.005, None) is other
    assert refitter.excluded == [{"on_side"}]
    assert cleanup.in_other_pose(other, place, None) is None  # its pose has not missed
    worse = replace(other, residual=0.0035)
    assert memory_of([], [], Refitter(worse)).in_other_pose(kept, place, None) is None  # no miss noted there
    stays = memory_of([], [], Refitter(worse))
    stays.memory.note_miss(place, "on_side")
    assert stays.in_other_pose(kept, place, None) is None  # the other poses do not fit: the estimate stays


@pytest.mark.parametrize(
    ("residual", "inliers", "extent", "expected"),
    [
        (0.0011, 0.99, [41.2, 22.4, 19.9], True),  # a clamp behind the bin, seen from the hand (seed 2039)
        (0.0010, 0.99, [34.0, 21.1, 27.6], True),  # ... its points spanning a little less
        (0.0016, 0.99, [41.0, 22.0, 20.0], False),  # the residual of a clamp seen from afar
        (0.0012, 0.90, [41.0, 22.0, 20.0], False),  # too few points on the surface
        (0.0014, 0.93, [27.7, 23.5, 24.6], False),  # a sphere fitted as a clamp (seed 2038 episode 54)
        (0.00157, 0.82, [40.2, 13.6, 12.3], False),  # a capsule: its fit (seed 2039 episode 152)
        (0.0010, 1.00, [38.8, 14.1, 28.0], True),  # a clamp seen narrow (seed 2040 episode 85)
        (0.0010, 0.99, [31.0, 22.0, 20.0], False),  # points spanning less than a clamp's length
    ],
)
def test_seen_whole(residual: float, inliers: float, extent: list[float], expected: bool) -> None:
    pose = replace(estimate(0.0, residual, inliers), info={"inliers": inliers, "extent_mm": extent})
    assert seen_whole(pose, CFG) is expected


@pytest.mark.parametrize(
    ("residual", "inliers", "expected"),
    [
        (0.00101, 0.993, True),  # a clamp seen whole from the hand (seed 2039 episode 46)
        (0.00102, 0.991, True),  # a clamp on its end: its end only, no length asked for (seed 2040 episode 3)
        (0.00138, 0.887, True),  # the loosest clamp of 54 checks (seed 2038 episode 2)
        (0.00164, 0.833, False),  # the tightest distractor of 20: a cylinder (seed 2040 episode 30)
        (0.00184, 0.842, False),  # a distractor with the most points on the surface (seed 2040 episode 44)
        (0.00227, 0.692, False),  # a capsule (seed 2039 episode 38)
        (0.00140, 0.930, True),  # a sphere the hand saw fit (seed 2038 episode 54): the check lets it pass
    ],
)
def test_checks_out(residual: float, inliers: float, expected: bool) -> None:
    assert checks_out(estimate(0.0, residual, inliers), CFG) is expected


@pytest.mark.parametrize(
    ("score", "residual", "expected"),
    [
        (0.9, 0.0012, False),  # strong and tight: acted on at once
        (0.9, 0.0016, True),  # strong, but fitted as loosely as false detections are (>= 1.74 mm)
        (0.3, 0.0012, True),  # weak
    ],
)
def test_needs_check(score: float, residual: float, expected: bool) -> None:
    assert needs_check(estimate(score, residual, 0.9), CFG) is expected


@pytest.mark.parametrize(
    ("fit_score", "expected"),
    [(0.0108, True), (0.0112, True), (0.0104, False)],  # seed 2044 episodes 0, 93: not clamps; a clamp's
)
def test_a_strong_detection_the_camera_sees_through_is_checked(fit_score: float, expected: bool) -> None:
    assert needs_check(estimate(0.9, 0.0012, 0.9, fit_score=fit_score), CFG) is expected


def test_a_clamp_without_a_plan_is_tried_once_more_then_given_up() -> None:
    memory, p = Memory(), np.array([0.5, 0.1, 0.01])
    memory.note_unplanned(p)
    assert not memory.abandoned(p) and memory.tries(p) == 1
    memory.note_unplanned(p + [0.005, 0.0, 0.0])  # the next look's estimate of the same clamp
    assert memory.abandoned(p)


@pytest.mark.parametrize(
    ("extent", "expected"),
    [
        ([42.0, 26.2, 21.4], True),  # a clamp propped against something, fitted at 2.8 mm (seed 2038 episode 73)
        ([41.5, 23.2, 25.0], True),  # ... at 3.8 mm (seed 2042 episode 39)
        ([44.0, 30.0, 33.9], False),  # a cone: too thick (seed 2039 episode 58)
        ([46.5, 30.1, 26.7], False),  # a distractor longer than a clamp
        ([33.7, 21.5, 22.9], False),  # a box: shorter (seed 2039 episode 66)
        ([60.5, 15.2, 21.1], False),  # a capsule (seed 2039 episode 38)
        ([8.0, 19.4, 18.5], False),  # a clamp on its end spans no length: checks_out decides
    ],
)
def test_spans_a_clamp(extent: list[float], expected: bool) -> None:
    pose = replace(estimate(0.0, 0.003, 0.5), info={"inliers": 0.5, "extent_mm": extent})
    assert spans_a_clamp(pose, CFG) is expected
