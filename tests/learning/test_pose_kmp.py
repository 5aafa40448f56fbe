"""PoseKMP: tangent-space orientation KMP, pose via points, unit quaternions, 6x6 covariances."""

from __future__ import annotations

import numpy as np
import pytest

from geometry.quaternions import angle_between, exp, exp_at, log_at
from learning import GMM, PoseKMP, ReferenceDatabase
from learning.pose_kmp import pose_features, poses_from_features


def pose_db(q_aux: np.ndarray) -> ReferenceDatabase:
    """GMR database of noisy pose demonstrations that rotate 1 rad about z around q_aux."""
    rng = np.random.default_rng(0)
    s = np.linspace(0, 1, 120)
    rows = []
    for _ in range(5):
        p = np.stack([s, np.sin(np.pi * s) * 0.2, 0.1 + 0 * s], axis=1) + rng.normal(scale=0.005, size=(120, 3))
        q = exp_at(q_aux, np.stack([0 * s, 0 * s, s - 0.5], axis=1) + rng.normal(scale=0.01, size=(120, 3)))
        rows.append(np.column_stack([s, pose_features(p, q, q_aux)]))
    return GMM(n_components=6, random_state=0).fit(np.concatenate(rows)).regress(np.linspace(0, 1, 60))


def test_features_round_trip() -> None:
    q_aux = exp([0.1, 3.0, 0.2])  # near 180 degrees: w close to 0
    q = exp_at(q_aux, np.random.default_rng(1).normal(scale=0.3, size=(10, 3)))
    p = np.arange(30.0).reshape(10, 3)
    p2, q2 = poses_from_features(pose_features(p, -q, q_aux), q_aux)
    np.testing.assert_array_equal(p2, p)
    assert np.max(angle_between(q2, q)) < 1e-12


def test_predicts_unit_quaternions_and_psd_covariances() -> None:
    q_aux = exp([0.0, np.pi * 0.98, 0.0])
    kmp = PoseKMP(length_scale=0.1).fit(pose_db(q_aux), q_aux)
    t = np.linspace(0, 1, 50)
    p, q, cov = kmp.predict(t)
    assert p.shape == (50, 3) and q.shape == (50, 4) and cov.shape == (50, 6, 6)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)  # sign-continuous
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    # the learned rotation: 1 rad about the aux z axis, from -0.5 to 0.5
    u = log_at(q_aux, q)
    np.testing.assert_allclose(u[[0, -1], 2], [-0.5, 0.5], atol=0.05)


def test_pose_via_points_are_reached() -> None:
    q_aux = exp([0.0, np.pi * 0.98, 0.0])
    kmp = PoseKMP(length_scale=0.1).fit(pose_db(q_aux), q_aux)
    end_q = exp_at(q_aux, [0.3, -0.2, 0.4])
    start_q = exp_at(q_aux, [0.0, 0.0, -0.9])
    adapted = kmp.with_via_points([(0.0, [0.0, -0.1, 0.2], -start_q), (1.0, [1.1, 0.05, 0.0], end_q)])
    p, q, _ = adapted.predict([0.0, 1.0])
    np.testing.assert_allclose(p, [[0.0, -0.1, 0.2], [1.1, 0.05, 0.0]], atol=5e-4)
    assert angle_between(q[0], start_q) < 1e-3 and angle_between(q[1], end_q) < 1e-3
    assert not np.allclose(kmp.predict([1.0])[0], p[1:])  # the original is unchanged


def test_bad_input() -> None:
    q_aux = exp([0.0, 0.0, 0.0])
    db3 = ReferenceDatabase(np.zeros(2), np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)))
    with pytest.raises(ValueError, match="6 outputs .p, u., got 3"):
        PoseKMP().fit(db3, q_aux)
    kmp = PoseKMP().fit(pose_db(q_aux), q_aux)
    with pytest.raises(ValueError, match="not unit length"):
        kmp.with_via_points([(1.0, [0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0])])
    with pytest.raises(ValueError, match=r"position must have shape \(3,\), got \(2,\)"):
        kmp.with_via_points([(1.0, [0.0, 0.0], [1.0, 0.0, 0.0, 0.0])])
    with pytest.raises(ValueError, match="not fitted"):
        PoseKMP().predict([0.0])
