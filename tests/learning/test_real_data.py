"""Real data through the whole pipeline: the 2-D handwriting letters and the DLR pick-and-place demos."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from geometry.quaternions import angle_between
from geometry.transforms import transform_from_pose
from learning import GMM, KMP, dtw_align
from learning.demonstrations import Demonstration
from learning.skill import Learned, SkillConfig, learn


def test_letter_g_classic_kmp_demo(letter_g: np.ndarray) -> None:
    # README: demos 0..4, velocities by np.gradient, 8 components on [t, x, y, vx, vy],
    # database t = 0.005 .. 2.0 every 0.005 s, lambda = 1, kernel exp(-6 dt^2) (l = sqrt(1/12) s)
    t = np.arange(1, 201) * 0.01
    ident = np.tile([1.0, 0.0, 0.0, 0.0], (200, 1))
    demos = [Demonstration(t, np.column_stack([letter_g[h].T, np.zeros(200)]), ident, name=f"G{h}") for h in range(5)]
    aligned = dtw_align(demos, 0, w_rot=0.0)
    X = []
    for d in aligned:
        pos = d.positions[:, :2]
        X.append(np.column_stack([d.t, pos, np.gradient(pos, 0.01, axis=0)]))
    gmm = GMM(n_components=8, random_state=0).fit(np.concatenate(X))
    assert gmm.converged_
    db = gmm.regress(np.arange(1, 401) * 0.005)
    kmp = KMP(length_scale=np.sqrt(1 / 12), lambda_mean=1.0, lambda_cov=1.0, derivatives=True).fit(db)
    mean, cov = kmp.predict(db.t)
    # positions follow GMR within a fraction of its spread; velocities are the positions' derivative
    std = np.sqrt(np.diagonal(db.cov, axis1=1, axis2=2))
    ratio = np.abs(mean[:, :2] - db.mean[:, :2]) / std[:, :2]
    # measured: median 0.40, max 1.40 (at t = 0, where the zero prior pulls), RMS 0.98 cm on a 17 cm letter
    assert np.median(ratio) < 0.5 and np.max(ratio) < 1.5
    assert np.sqrt(np.mean((mean[:, :2] - db.mean[:, :2]) ** 2)) < 1.2
    dx = np.gradient(mean[:, :2], 0.005, axis=0)
    assert np.sqrt(np.mean((dx[5:-5] - mean[5:-5, 2:]) ** 2)) < 0.05 * np.sqrt(np.mean(mean[:, 2:] ** 2))
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    # via points, in cm: start, a middle point and the end, with zero velocity at the ends
    vias = [
        (0.005, np.array([8.0, 10.0, 0.0, 0.0])),
        (1.0, np.array([-5.0, -5.0, -10.0, 5.0])),
        (2.0, np.array([-3.0, 2.0, 0.0, 0.0])),
    ]
    got = kmp.with_via_points(vias).predict_mean([v[0] for v in vias])
    np.testing.assert_allclose(got[:, :2], np.array([v[1][:2] for v in vias]), atol=0.05)  # 0.5 mm


@pytest.fixture(scope="module")
def learned_place(dlr_demos: list[Demonstration]) -> Learned:
    return learn(dlr_demos, SkillConfig(frame="place"))


def test_dlr_pipeline_in_the_place_frame(learned_place: Learned, dlr_demos: list[Demonstration]) -> None:
    learned = learned_place
    assert learned.gmm.converged_
    skill = learned.skill
    # every demonstration ends within 2.5 cm of the place location: so does the skill, in the place frame
    ends = np.array([d.positions[-1] for d in learned.aligned])
    assert np.max(np.linalg.norm(ends, axis=1)) < 0.025
    assert np.linalg.norm(skill.database.mean[-1, :3] - ends.mean(axis=0)) < 0.02
    for h, d in enumerate(dlr_demos):
        plan = skill.plan(d.frames["place"], n=100)
        T = d.frames["place"]
        assert np.linalg.norm(plan.positions[-1] - (T[:3, :3] @ ends.mean(axis=0) + T[:3, 3])) < 0.02, h
        assert angle_between(plan.quaternions[-1], d.quaternions[-1]) < 0.1, h
        np.testing.assert_allclose(np.linalg.norm(plan.quaternions, axis=1), 1.0, atol=1e-12)


def test_dlr_via_points_within_half_a_millimetre(learned_place: Learned, dlr_demos: list[Demonstration]) -> None:
    skill = learned_place.skill
    d = dlr_demos[3]
    T_place = d.frames["place"]
    start = transform_from_pose(d.positions[0] + [0.05, 0.05, 0.02], d.quaternions[0])
    end = transform_from_pose(d.positions[-1] + [0.0, 0.10, 0.0], d.quaternions[-1])
    plan = skill.plan(T_place, start, end, n=100)
    assert np.linalg.norm(plan.positions[0] - start[:3, 3]) < 5e-4
    assert np.linalg.norm(plan.positions[-1] - end[:3, 3]) < 5e-4
    assert angle_between(plan.quaternions[-1], d.quaternions[-1]) < 1e-3
    # the thesis' via covariance diag(1e-3) misses the same via points by centimetres
    loose = dataclasses.replace(skill, via_variance=1e-3).plan(T_place, start, end, n=100)
    assert np.linalg.norm(loose.positions[-1] - end[:3, 3]) > 5e-3
    assert np.linalg.norm(loose.positions[0] - start[:3, 3]) > 5e-3
