"""Which detections the cleanup acts on: fit thresholds, the see-through refusal and memory across looks."""

from __future__ import annotations

import numpy as np
import pytest

from demo.cleanup import LookConfig, fits, near, plausible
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
        (estimate(0.3, 0.0020, 0.75), True, False, False),  # kept_here relaxes strong detections only
        (estimate(0.3, 0.0026, 0.75), False, True, False),  # persistence never goes below the strong fit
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
