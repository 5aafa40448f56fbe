"""Skills: the whole pipeline on synthetic pick demonstrations, planning in the base frame."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from geometry.quaternions import angle_between, multiply
from geometry.transforms import pose_from_transform, transform_from_pose
from learning.signs import count_sign_jumps
from learning.skill import SkillConfig, fit_skill, learn
from tests.learning.helpers import local_pick, object_pose, synthetic_demos

CONFIG = SkillConfig(n_components=6, n_samples=100, n_database=60)


def test_learn_stages() -> None:
    demos = synthetic_demos(4, 150)
    learned = learn(demos, CONFIG)
    assert len(learned.local) == 4 and all(d.frame == "object" for d in learned.local)
    assert all(count_sign_jumps(d.quaternions) == 0 for d in learned.local)  # recorded with w >= 0 jumps
    assert learned.data.shape == (400, 7)
    np.testing.assert_allclose(learned.data[:100, 0], np.linspace(0, 1, 100))
    skill = learned.skill
    assert skill.frame == "object" and skill.duration == pytest.approx(2.0)
    assert len(skill.database) == 60 and skill.gmm_means.shape == (6, 7)
    # every demo ends on the object at (0, 0, 0.02) in its frame: so does the skill
    p_end = skill.database.mean[-1, :3]
    np.testing.assert_allclose(p_end, [0.0, 0.0, 0.02], atol=2e-3)


def test_plan_in_the_base_frame_is_equivariant_to_the_object_pose() -> None:
    skill = fit_skill(synthetic_demos(4, 150), CONFIG)
    T1, T2 = object_pose(11), object_pose(12)
    a = skill.plan(T1, n=50)
    b = skill.plan(T2, n=50)
    assert a.t.shape == (50,) and a.t[-1] == pytest.approx(skill.duration)
    # mapping plan a from object pose 1 to object pose 2 gives plan b
    T21 = T2 @ np.linalg.inv(T1)
    np.testing.assert_allclose(a.positions @ T21[:3, :3].T + T21[:3, 3], b.positions, atol=1e-12)
    q21 = pose_from_transform(T21)[1]
    assert np.max(angle_between(multiply(q21, a.quaternions), b.quaternions)) < 1e-9
    R = T21[:3, :3]
    np.testing.assert_allclose(R @ a.covariances[10, :3, :3] @ R.T, b.covariances[10, :3, :3], atol=1e-12)
    np.testing.assert_allclose(R @ a.covariances[10, 3:, 3:] @ R.T, b.covariances[10, 3:, 3:], atol=1e-12)
    # the end is on the object: 0.02 m above its origin
    np.testing.assert_allclose(b.positions[-1], T2[:3, :3] @ [0, 0, 0.02] + T2[:3, 3], atol=3e-3)


def test_plan_reaches_start_and_end_poses_within_half_a_millimetre() -> None:
    skill = fit_skill(synthetic_demos(4, 150), CONFIG)
    T = object_pose(13)
    _, p_loc, q_loc = local_pick(50, 999)
    start = T @ transform_from_pose(p_loc[0] + [0.05, -0.04, 0.03], q_loc[0])
    end = T @ transform_from_pose([0.01, 0.0, 0.03], q_loc[-1])
    plan = skill.plan(T, start, end, n=80)
    assert np.linalg.norm(plan.positions[0] - start[:3, 3]) < 5e-4
    assert np.linalg.norm(plan.positions[-1] - end[:3, 3]) < 5e-4
    assert angle_between(plan.quaternions[0], pose_from_transform(start)[1]) < 1e-3
    assert angle_between(plan.quaternions[-1], pose_from_transform(end)[1]) < 1e-3
    np.testing.assert_allclose(np.linalg.norm(plan.quaternions, axis=1), 1.0, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(plan.covariances) > 0)
    # a 7-vector pose is accepted as well as a transform
    vec = np.concatenate(pose_from_transform(T))
    np.testing.assert_allclose(skill.plan(vec, n=10).positions, skill.plan(T, n=10).positions, atol=1e-12)


def test_plan_passes_a_via_pose_and_skips_covariances_on_request() -> None:
    skill = fit_skill(synthetic_demos(4, 150), CONFIG)
    T = object_pose(13)
    _, p_loc, q_loc = local_pick(50, 999)
    via = T @ transform_from_pose(p_loc[25] + [0.03, 0.02, 0.02], q_loc[25])
    plan = skill.plan(T, n=81, via_poses=[(0.5, via)])
    assert np.linalg.norm(plan.positions[40] - via[:3, 3]) < 5e-4  # sample 40 of 81 is phase 0.5
    assert np.linalg.norm(skill.plan(T, n=81).positions[40] - via[:3, 3]) > 0.02  # without it, elsewhere
    fast = skill.plan(T, n=81, via_poses=[(0.5, via)], covariances=False)
    np.testing.assert_allclose(fast.positions, plan.positions, atol=1e-12)
    np.testing.assert_allclose(fast.quaternions, plan.quaternions, atol=1e-12)
    assert fast.covariances.shape == (0, 6, 6)
    with pytest.raises(ValueError, match=r"via_poses\[0\] has phase 1.5"):
        skill.plan(T, via_poses=[(1.5, via)])


def test_base_frame_skill_ignores_the_object_pose() -> None:
    skill = fit_skill(synthetic_demos(3, 120), dataclasses.replace(CONFIG, frame="base"))
    np.testing.assert_array_equal(skill.plan(np.eye(4), n=5).positions, skill.plan(object_pose(3), n=5).positions)


def test_bad_input() -> None:
    demos = synthetic_demos(2, 120)
    with pytest.raises(ValueError, match="no frame 'bin'"):
        learn(demos, dataclasses.replace(CONFIG, frame="bin"))
    with pytest.raises(ValueError, match="needs at least one demonstration"):
        learn([], CONFIG)
    short = synthetic_demos(2, 5)
    with pytest.raises(ValueError, match="demo_0: 5 samples are too few for 6 GMM components"):
        learn(short, CONFIG)
    skill = fit_skill(demos, CONFIG)
    with pytest.raises(ValueError, match="T_base_object: expected a 4x4 transform or 7 numbers"):
        skill.plan(np.eye(3))
    with pytest.raises(ValueError, match="end_pose: quaternion: not unit length"):
        skill.plan(np.eye(4), end_pose=[0, 0, 0, 1.5, 0, 0, 0])
    with pytest.raises(ValueError, match="n must be at least 2"):
        skill.plan(np.eye(4), n=1)
