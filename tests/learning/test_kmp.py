"""KMP: closed forms, limits, derivative blocks, GMR agreement, via points, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from learning import GMM, KMP, ReferenceDatabase
from learning.kmp import covariance_from_kernel, kernel_blocks, leaf_edges, prior_covariance, query_kernel
from tests.learning.test_gmm import trajectory_data


def random_db(N: int, d: int, seed: int) -> ReferenceDatabase:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.random(N))
    A = rng.normal(size=(N, d, d)) * 0.3
    return ReferenceDatabase(t, rng.normal(size=(N, d)), A @ np.swapaxes(A, 1, 2) + 0.01 * np.eye(d))


def dense_kmp(
    db: ReferenceDatabase, t_star: np.ndarray, l: float, lam: float, lam_c: float, derivatives: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's formulas with explicit (N d x N d) matrices and dense solves, as written."""
    N, d = db.mean.shape
    P = 2 if derivatives else 1
    O = d // P
    # outputs ordered [x (O), dx (O)] per entry: index n d + p O + o
    K = np.einsum("npmq,ij->npimqj", kernel_blocks(db.t, db.t, l, derivatives), np.eye(O)).reshape(N * d, N * d)
    Sigma = np.zeros((N * d, N * d))
    for n in range(N):
        Sigma[n * d : (n + 1) * d, n * d : (n + 1) * d] = db.cov[n]
    Ks = np.einsum("npmq,ij->npimqj", kernel_blocks(t_star, db.t, l, derivatives), np.eye(O))
    Ks = Ks.reshape(len(t_star) * d, N * d)
    mean = (Ks @ np.linalg.solve(K + lam * Sigma, db.mean.reshape(-1))).reshape(-1, d)
    kss = np.einsum("pq,ij->piqj", prior_covariance(l, derivatives), np.eye(O)).reshape(d, d)
    cov = np.stack(
        [
            N / lam_c * (kss - Ks[q * d : (q + 1) * d] @ np.linalg.solve(K + lam_c * Sigma, Ks[q * d : (q + 1) * d].T))
            for q in range(len(t_star))
        ]
    )
    return mean, cov


@pytest.mark.parametrize("derivatives", [False, True])
def test_matches_dense_formulas(derivatives: bool) -> None:
    db = random_db(25, 4, seed=1)
    t_star = np.array([-0.2, 0.1, 0.33, 0.5, 0.9, 1.4])
    kmp = KMP(length_scale=0.15, lambda_mean=0.7, lambda_cov=2.0, derivatives=derivatives).fit(db)
    mean, cov = kmp.predict(t_star)
    ref_mean, ref_cov = dense_kmp(db, t_star, 0.15, 0.7, 2.0, derivatives)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-10)
    np.testing.assert_allclose(cov, ref_cov, atol=1e-10)
    np.testing.assert_allclose(kmp.predict_mean(t_star), mean, atol=0)


@pytest.mark.parametrize(("N", "d", "derivatives"), [(150, 3, False), (70, 6, False), (70, 4, True)])
@pytest.mark.parametrize("vias", [False, True])
def test_blocked_covariance_matches_dense_solves(N: int, d: int, derivatives: bool, vias: bool) -> None:
    # >= 2 outputs (first block column shortcut, products between output blocks), leaves of the
    # default size and small leaves (several levels of recursive halving) against dense solves
    db = random_db(N, d, seed=N + d)
    kmp = KMP(length_scale=0.1, lambda_mean=0.8, lambda_cov=1.7, derivatives=derivatives).fit(db)
    if vias:
        rng = np.random.default_rng(11)
        kmp = kmp.with_via_points(
            [
                (0.0, rng.normal(size=d)),  # inserted (or replaces an entry near 0) with the default 1e-8 I
                (float(db.t[N // 3]), rng.normal(size=d), None),  # replaces an entry
                (0.5 * float(db.t[N // 2] + db.t[N // 2 + 1]), rng.normal(size=d), 1e-4 * np.eye(d)),  # inserted
            ]
        )
    t_star = np.concatenate([np.linspace(-0.1, 1.1, 37), [3.0]])
    mean, cov = kmp.predict(t_star)
    ref_mean, ref_cov = dense_kmp(kmp.database_, t_star, 0.1, 0.8, 1.7, derivatives)
    assert kmp.state_.L_cov is not kmp.state_.L_mean
    assert np.max(np.abs(mean - ref_mean)) < 1e-9
    assert np.max(np.abs(cov - ref_cov)) < 1e-9
    np.testing.assert_array_equal(cov, np.swapaxes(cov, 1, 2))
    np.testing.assert_array_equal(kmp.predict_mean(t_star), mean)
    B = len(kmp.database_) * (2 if derivatives else 1)
    assert len(leaf_edges(B, 7)) - 1 >= 10
    small_leaves = covariance_from_kernel(kmp.state_, query_kernel(kmp.state_, t_star), leaf=7)
    assert np.max(np.abs(small_leaves - ref_cov)) < 1e-9


def test_one_entry_closed_form() -> None:
    # N = 1, d = 1: mean = k(t, t1) mu / (1 + lam sigma), var = (1 / lam_c) (1 - k^2 / (1 + lam_c sigma))
    db = ReferenceDatabase(np.array([0.5]), np.array([[2.0]]), np.array([[[0.25]]]))
    kmp = KMP(length_scale=0.2, lambda_mean=2.0, lambda_cov=4.0).fit(db)
    mean, cov = kmp.predict([0.5, 0.7])
    k = np.exp(-0.5 * (0.2 / 0.2) ** 2)
    np.testing.assert_allclose(mean[:, 0], [2.0 / 1.5, k * 2.0 / 1.5], rtol=1e-14)
    np.testing.assert_allclose(cov[:, 0, 0], [(1 - 1 / 2.0) / 4.0, (1 - k**2 / 2.0) / 4.0], rtol=1e-14)


@pytest.mark.parametrize("derivatives", [False, True])
def test_far_from_the_data_mean_is_zero_and_variance_is_the_prior(derivatives: bool) -> None:
    db = random_db(30, 4, seed=2)
    kmp = KMP(length_scale=0.1, lambda_cov=3.0, derivatives=derivatives).fit(db)
    mean, cov = kmp.predict([-50.0, 80.0])
    np.testing.assert_array_equal(mean, np.zeros((2, 4)))
    # (N / lambda_c) k(t, t): 1 for positions, 1 / l^2 for velocities in derivative mode
    diag = [10.0] * 4 if not derivatives else [10.0, 10.0, 1000.0, 1000.0]
    np.testing.assert_allclose(cov, np.tile(np.diag(diag), (2, 1, 1)), rtol=1e-12)


def test_kernel_derivative_blocks_are_the_derivatives() -> None:
    ta, tb, l, h = np.array([0.3, 0.41]), np.array([0.2, 0.5, 0.45]), 0.12, 1e-6
    K = kernel_blocks(ta, tb, l, True)

    def k(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return kernel_blocks(a, b, l, False)[:, 0, :, 0]

    np.testing.assert_allclose(K[:, 0, :, 0], k(ta, tb), atol=0)
    np.testing.assert_allclose(K[:, 1, :, 0], (k(ta + h, tb) - k(ta - h, tb)) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(K[:, 0, :, 1], (k(ta, tb + h) - k(ta, tb - h)) / (2 * h), atol=1e-8)
    d2 = (k(ta + h, tb + h) - k(ta + h, tb - h) - k(ta - h, tb + h) + k(ta - h, tb - h)) / (4 * h * h)
    np.testing.assert_allclose(K[:, 1, :, 1], d2, rtol=1e-4, atol=1e-3)


def test_derivative_mode_velocity_is_the_time_derivative_of_the_position() -> None:
    db = random_db(40, 4, seed=3)
    kmp = KMP(length_scale=0.2, derivatives=True).fit(db)
    t, h = np.linspace(0.1, 0.9, 9), 1e-6
    dx = (kmp.predict_mean(t + h)[:, :2] - kmp.predict_mean(t - h)[:, :2]) / (2 * h)
    np.testing.assert_allclose(dx, kmp.predict_mean(t)[:, 2:], rtol=1e-6, atol=1e-6)


def test_mean_stays_close_to_gmr_without_via_points() -> None:
    X = trajectory_data(n_demos=6, n=200, seed=4)
    db = GMM(n_components=8, random_state=0).fit(X).regress(np.linspace(0.0, 1.0, 100))
    mean, cov = KMP(length_scale=0.05).fit(db).predict(db.t)
    std = np.sqrt(np.diagonal(db.cov, axis1=1, axis2=2))
    assert np.max(np.abs(mean - db.mean) / std) < 0.5
    assert np.sqrt(np.mean((mean - db.mean) ** 2)) < 0.02
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_via_points_are_reached_and_the_original_is_unchanged() -> None:
    X = trajectory_data(n_demos=6, n=200, seed=5)
    db = GMM(n_components=8, random_state=0).fit(X).regress(np.linspace(0.0, 1.0, 100))
    kmp = KMP(length_scale=0.1).fit(db)
    before = kmp.predict_mean(db.t)
    vias = [(0.0, np.array([0.3, -0.2])), (0.62, np.array([-0.5, 0.6])), (1.0, np.array([0.1, 1.3]))]
    adapted = kmp.with_via_points(vias)
    got = adapted.predict_mean([0.0, 0.62, 1.0])
    np.testing.assert_allclose(got, np.array([v[1] for v in vias]), atol=5e-4)
    np.testing.assert_array_equal(kmp.predict_mean(db.t), before)
    assert len(adapted.database_) == 101 and len(kmp.database_) == 100  # 0 and 1 replaced, 0.62 inserted
    # the thesis' via covariance diag(1e-3) does not pull the mean onto the via point
    loose = kmp.with_via_points([(t, m, 1e-3 * np.eye(2)) for t, m in vias]).predict_mean([0.0, 0.62, 1.0])
    assert np.max(np.linalg.norm(loose - np.array([v[1] for v in vias]), axis=1)) > 5e-3


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="length_scale must be finite and > 0, got 0"):
        KMP(length_scale=0.0)
    with pytest.raises(ValueError, match="lambda_cov must be finite and > 0"):
        KMP(lambda_cov=-1.0)
    with pytest.raises(ValueError, match="not fitted"):
        KMP().predict([0.1])
    with pytest.raises(ValueError, match="even dimension, got d = 3"):
        KMP(derivatives=True).fit(random_db(5, 3, seed=0))
    db = random_db(5, 2, seed=0)
    with pytest.raises(ValueError, match=r"finite with shape \(M,\)"):
        KMP().fit(db).predict([[0.1, np.nan]])
    # singular: two entries at the same time with zero covariance make K + lambda Sigma singular
    sing = ReferenceDatabase(np.array([0.2, 0.2, 0.5]), np.ones((3, 2)), np.zeros((3, 2, 2)))
    with pytest.raises(ValueError, match="not positive definite.*repeated times"):
        KMP().fit(sing)
    with pytest.raises(ValueError, match="expects a ReferenceDatabase"):
        KMP().fit((np.zeros(3), np.zeros((3, 2))))  # type: ignore[arg-type]
