"""Manifold DTW: against a brute-force dynamic programme, against dtaidistance, and as an aligner."""

from __future__ import annotations

import numpy as np
import pytest

from geometry.quaternions import angle_between, exp, exp_at
from learning import dtw_align
from learning.demonstrations import Demonstration
from learning.dtw import (
    backtrack,
    band_limits,
    cost_matrix,
    dtw_path,
    pose_dtw,
    resample,
    warp_to_reference,
    work_size,
)
from tests.learning.helpers import random_quaternions


def brute_force(cost: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]], float]:
    """Textbook DTW, one cell at a time, with an explicit band mask and the same tie order."""
    n_a, n_b = cost.shape
    D = np.full((n_a, n_b), np.inf)
    for i in range(n_a):
        for j in range(n_b):
            if not lo[i] <= j < hi[i]:
                continue
            prev = [D[i - 1, j - 1] if i and j else np.inf, D[i - 1, j] if i else np.inf, D[i, j - 1] if j else np.inf]
            D[i, j] = cost[i, j] + (0.0 if i == 0 and j == 0 else min(prev))
    i, j = n_a - 1, n_b - 1
    path = [(i, j)]
    while (i, j) != (0, 0):
        steps = [(i - 1, j - 1), (i - 1, j), (i, j - 1)]
        steps = [(a, b) for a, b in steps if a >= 0 and b >= 0]
        i, j = min(steps, key=lambda s: (D[s], steps.index(s)))
        path.append((i, j))
    return D, path[::-1], float(D[-1, -1])


@pytest.mark.parametrize(
    ("n_a", "n_b", "window"),
    [(7, 9, None), (9, 7, None), (12, 12, 2), (10, 25, 1), (25, 10, 3), (1, 5, None), (5, 1, None), (30, 31, 0)],
)
def test_against_brute_force(n_a: int, n_b: int, window: float | None) -> None:
    rng = np.random.default_rng(n_a * 100 + n_b)
    pa, pb = rng.normal(size=(n_a, 3)), rng.normal(size=(n_b, 3))
    qa, qb = random_quaternions(n_a, n_a), random_quaternions(n_b, n_b + 50)
    cost = cost_matrix(pa, pb, qa, qb, w_rot=0.7)
    lo, hi = band_limits(n_a, n_b, window)
    D, path, total = brute_force(cost, lo, hi)
    got_path, got_total = dtw_path(cost, window)
    assert [tuple(x) for x in got_path] == path
    assert got_total == pytest.approx(total, rel=1e-12)


def test_cost_matrix_is_the_manifold_cost_and_sign_invariant() -> None:
    rng = np.random.default_rng(1)
    pa, pb = rng.normal(size=(6, 3)), rng.normal(size=(5, 3))
    qa, qb = random_quaternions(6, 2), random_quaternions(5, 3)
    c = cost_matrix(pa, pb, qa, qb, w_rot=0.5)
    expected = np.sum((pa[:, None] - pb[None]) ** 2, axis=2) + 0.5 * angle_between(qa[:, None], qb[None]) ** 2
    np.testing.assert_allclose(c, expected, atol=1e-7)
    np.testing.assert_allclose(cost_matrix(pa, pb, -qa, qb, w_rot=0.5), c, atol=0)
    np.testing.assert_allclose(cost_matrix(pa, pb), np.sum((pa[:, None] - pb[None]) ** 2, axis=2), atol=1e-12)
    with pytest.raises(ValueError, match=r"\(6, 3\) and \(5, 2\)"):
        cost_matrix(pa, pb[:, :2])
    with pytest.raises(ValueError, match="both series or for neither"):
        cost_matrix(pa, pb, qa, None)


def test_against_dtaidistance_on_euclidean_data() -> None:
    dtw_ndim = pytest.importorskip("dtaidistance.dtw_ndim", reason="dtaidistance is a test-only reference")
    rng = np.random.default_rng(7)
    for n_a, n_b in [(300, 280), (120, 200)]:
        a = np.cumsum(rng.normal(size=(n_a, 3)), axis=0)
        b = np.cumsum(rng.normal(size=(n_b, 3)), axis=0)
        path, total = dtw_path(cost_matrix(a, b))
        ref_path = np.array(dtw_ndim.warping_path(a, b))
        np.testing.assert_array_equal(path, ref_path)
        # dtaidistance reports sqrt of the summed squared distances
        assert np.sqrt(total) == pytest.approx(dtw_ndim.distance(a, b), rel=1e-9)


def test_band_limits() -> None:
    lo, hi = band_limits(5, 5, 1)
    np.testing.assert_array_equal(lo, [0, 0, 1, 2, 3])
    np.testing.assert_array_equal(hi, [2, 3, 4, 5, 5])
    lo, hi = band_limits(3, 9, 0)  # raised to (slope + 1) / 2 = 2.5 so that a path exists
    np.testing.assert_array_equal(lo, [0, 2, 6])
    np.testing.assert_array_equal(hi, [3, 7, 9])
    with pytest.raises(ValueError, match="window must be a non-negative"):
        band_limits(5, 5, -1)
    with pytest.raises(ValueError, match="finite and non-negative"):
        dtw_path(np.array([[1.0, np.nan]]))


def test_backtrack_path_steps() -> None:
    rng = np.random.default_rng(3)
    cost = rng.random((40, 55))
    path, _ = dtw_path(cost)
    steps = np.diff(path, axis=0)
    assert {tuple(s) for s in steps} <= {(1, 1), (1, 0), (0, 1)}
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (39, 54)
    assert backtrack(np.zeros((1, 1))).tolist() == [[0, 0]]


def test_warp_and_resample() -> None:
    path = np.array([[0, 0], [1, 1], [1, 2], [2, 3]])
    p = np.array([[0.0, 0, 0], [1.0, 0, 0], [3.0, 0, 0], [4.0, 0, 0]])
    q = exp(np.array([[0.0, 0, 0], [0.1, 0, 0], [0.3, 0, 0], [0.4, 0, 0]]))
    p_w, q_w = warp_to_reference(path, 3, p, q)
    np.testing.assert_allclose(p_w[:, 0], [0.0, 2.0, 4.0])
    assert angle_between(q_w[1], exp([0.2, 0, 0])) < 1e-3
    t = np.array([0.0, 1.0, 3.0])
    p_r, q_r = resample(t, p_w, q_w, [0.0, 0.5, 2.0, 3.0])
    np.testing.assert_allclose(p_r[:, 0], [0.0, 1.0, 3.0, 4.0])
    assert angle_between(q_r[2], exp_at(q_w[1], 0.5 * np.array([0.2, 0.0, 0.0]))) < 1e-3


def warped(seed: int, n: int) -> Demonstration:
    """The same pose path traversed at a seeded, non-uniform pace."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    w = s + 0.12 * rng.uniform(-1, 1) * np.sin(np.pi * s)
    p = np.stack([np.sin(3 * w), np.cos(2 * w), w], axis=1) * 0.3
    q = exp_at([0.0, 0.0, 1.0, 0.0], np.stack([0.6 * w, 0.3 * np.sin(4 * w), 0 * w], axis=1))
    return Demonstration(s * 2.0, p, q)


def test_dtw_align_undoes_time_warps() -> None:
    demos = [warped(h, 150 + 10 * h) for h in range(4)]
    before = np.max(np.abs(demos[1].positions[:150] - demos[0].positions))
    aligned = dtw_align(demos, 0, w_rot=0.1, n_samples=120)
    assert len(aligned) == 4
    for d in aligned:
        np.testing.assert_array_equal(d.t, np.linspace(0.0, 2.0, 120))
        assert d.positions.shape == (120, 3) and d.quaternions.shape == (120, 4)
    after = max(np.max(np.abs(d.positions - aligned[0].positions)) for d in aligned)
    assert after < 0.01 < before
    worst_angle = max(np.max(angle_between(d.quaternions, aligned[0].quaternions)) for d in aligned)
    assert worst_angle < 0.02
    # a band gives the same answer when the warps are mild
    banded = dtw_align(demos, 0, w_rot=0.1, window=40, n_samples=120)
    np.testing.assert_allclose(banded[2].positions, aligned[2].positions, atol=1e-12)


def test_dtw_align_accepts_arrays_and_rejects_bad_input() -> None:
    demo = warped(0, 50)
    aligned = dtw_align([demo.as_array(), warped(1, 60).as_array()])
    assert aligned[1].positions.shape == (50, 3)
    with pytest.raises(ValueError, match="reference index 3 out of range for 2"):
        dtw_align([demo, demo], reference=3)
    with pytest.raises(ValueError, match="needs at least one"):
        dtw_align([])
    with pytest.raises(ValueError, match=r"\(n, 8\).*got \(50, 7\)"):
        dtw_align([demo.as_array()[:, :7]])


@pytest.mark.parametrize("window", [None, 3])
def test_pose_dtw_equals_dtw_path_of_the_cost_matrix(window: float | None) -> None:
    rng = np.random.default_rng(11)
    pa, pb = np.cumsum(rng.normal(size=(70, 3)), axis=0), np.cumsum(rng.normal(size=(90, 3)), axis=0)
    qa, qb = random_quaternions(70, 12), random_quaternions(90, 13)
    path, total = pose_dtw(pa, pb, qa, qb, w_rot=2.0, window=window, work=np.empty(work_size(70, 90)))
    ref_path, ref_total = dtw_path(cost_matrix(pa, pb, qa, qb, w_rot=2.0), window)
    np.testing.assert_array_equal(path, ref_path)
    assert total == pytest.approx(ref_total, rel=1e-12)
