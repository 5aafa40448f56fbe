"""GMM/GMR: EM against scikit-learn, initialisations, stopping rule, closed-form GMR, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from learning import GMM, ReferenceDatabase
from learning.gmm import gmr, kmeans, time_bin_labels


def trajectory_data(n_demos: int = 4, n: int = 100, seed: int = 0) -> np.ndarray:
    """[t, x, y] of noisy demonstrations of one 2-D curve."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)
    rows = []
    for _ in range(n_demos):
        x = np.sin(2 * np.pi * t) + rng.normal(scale=0.05, size=n)
        y = t**2 + rng.normal(scale=0.05, size=n)
        rows.append(np.column_stack([t, x, y]))
    return np.concatenate(rows)


@pytest.mark.parametrize("init", ["kmeans", "time"])
def test_log_likelihood_matches_scikit_learn(init: str) -> None:
    mixture = pytest.importorskip("sklearn.mixture", reason="scikit-learn is a test-only reference")
    X = trajectory_data()
    gmm = GMM(n_components=5, tol=1e-6, max_iter=500, reg_covar=1e-6, init=init, random_state=3)
    w, mu, cov = gmm.initial_parameters(X)
    gmm.fit(X)
    ref = mixture.GaussianMixture(
        5,
        tol=1e-6,
        max_iter=500,
        reg_covar=1e-6,
        weights_init=w,
        means_init=mu,
        precisions_init=np.linalg.inv(cov),
    ).fit(X)
    assert gmm.n_iter_ == ref.n_iter_ and gmm.converged_ == ref.converged_ is True
    assert gmm.score(X) == pytest.approx(ref.score(X), abs=1e-9)
    np.testing.assert_allclose(gmm.score_samples(X), ref.score_samples(X), atol=1e-8)
    np.testing.assert_allclose(gmm.means_, ref.means_, atol=1e-8)
    np.testing.assert_allclose(gmm.weights_, ref.weights_, atol=1e-10)


def test_em_trace_increases_and_stops_on_tol() -> None:
    X = trajectory_data(seed=1)
    gmm = GMM(n_components=4, tol=1e-4).fit(X)
    trace = gmm.log_likelihood_
    assert len(trace) == gmm.n_iter_ and gmm.converged_
    assert np.all(np.diff(trace) > -1e-10)  # EM never decreases the likelihood
    assert trace[-1] - trace[-2] < 1e-4 <= trace[-2] - trace[-3]
    capped = GMM(n_components=4, tol=0.0, max_iter=3).fit(X)
    assert capped.n_iter_ == 3 and not capped.converged_


def test_seeded_fits_are_repeatable() -> None:
    X = trajectory_data(seed=2)
    a = GMM(n_components=6, random_state=5).fit(X)
    b = GMM(n_components=6, random_state=5).fit(X)
    np.testing.assert_array_equal(a.means_, b.means_)


def test_kmeans_and_time_bins() -> None:
    X = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0], [5.1, 5.0], [10.0, 0.0], [10.1, 0.1]])
    labels, centres = kmeans(X, 3, np.random.default_rng(0))
    assert len(set(labels[[0, 1]])) == 1 and len(set(labels)) == 3
    np.testing.assert_allclose(np.sort(centres[:, 0]), [0.05, 5.05, 10.05])
    np.testing.assert_array_equal(time_bin_labels([0.5, 0.1, 0.3, 0.9, 0.7, 0.2], 3), [1, 0, 1, 2, 2, 0])


def test_gmr_of_one_gaussian_is_the_closed_form_conditional() -> None:
    mu = np.array([[0.5, 1.0, -2.0]])
    cov = np.array([[[0.04, 0.02, 0.0], [0.02, 0.5, 0.1], [0.0, 0.1, 0.3]]])
    mean, c = gmr([0.5, 0.7], np.array([1.0]), mu, cov)
    # mu_x + S_xt / S_tt (t - mu_t), S_xx - S_xt S_tx / S_tt
    np.testing.assert_allclose(mean, [[1.0, -2.0], [1.1, -2.0]], atol=1e-15)
    np.testing.assert_allclose(c[0], [[0.49, 0.1], [0.1, 0.3]], atol=1e-15)


def test_regress_returns_a_database_close_to_the_curve() -> None:
    X = trajectory_data(n_demos=6, n=200, seed=4)
    db = GMM(n_components=8, random_state=0).fit(X).regress(np.linspace(0.05, 0.95, 50))
    assert isinstance(db, ReferenceDatabase) and db.mean.shape == (50, 2) and db.cov.shape == (50, 2, 2)
    t = db.t
    assert np.max(np.abs(db.mean[:, 0] - np.sin(2 * np.pi * t))) < 0.08
    assert np.max(np.abs(db.mean[:, 1] - t**2)) < 0.03
    assert np.all(np.linalg.eigvalsh(db.cov) > 0)


def test_bad_input() -> None:
    X = trajectory_data()
    with pytest.raises(ValueError, match=r"39 samples are too few for 10 components of dimension 3 .need at least 40"):
        GMM(n_components=10).fit(X[:39])
    bad = X.copy()
    bad[17, 2] = np.nan
    with pytest.raises(ValueError, match="NaN or inf .first at row 17"):
        GMM(n_components=2).fit(bad)
    with pytest.raises(ValueError, match=r"got \(400,\)"):
        GMM().fit(X[:, 0])
    # a constant coordinate without regularisation: singular covariance, a clear error
    flat = X.copy()
    flat[:, 2] = 1.0
    with pytest.raises(ValueError, match="component .* singular .* raise reg_covar"):
        GMM(n_components=3, reg_covar=0.0).fit(flat)
    assert np.isfinite(GMM(n_components=3, reg_covar=1e-6).fit(flat).score(flat))
    with pytest.raises(ValueError, match="init must be 'kmeans' or 'time'"):
        GMM(init="random")
    with pytest.raises(ValueError, match="not fitted"):
        GMM().regress([0.5])
