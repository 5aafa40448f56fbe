"""Gaussian mixture model over ``[t, xi]`` and Gaussian mixture regression on ``t``.

Model (thesis Eq. 3.1): ``p(x) = sum_c pi_c N(x; mu_c, Sigma_c)`` with ``x = [t, xi]``
(column 0 is time).  Fitting is expectation-maximisation:

- E-step: ``log r_nc = log pi_c + log N(x_n; mu_c, Sigma_c) - logsumexp_c(...)``
  (log-sum-exp, no underflow far from a component);
- M-step: ``N_c = sum_n r_nc``, ``pi_c = N_c / n``, ``mu_c = sum_n r_nc x_n / N_c``,
  ``Sigma_c = sum_n r_nc (x_n - mu_c)(x_n - mu_c)^T / N_c + reg_covar I``;
- stop when the mean log-likelihood gains less than ``tol`` or after ``max_iter``.

Initialisation is k-means (k-means++ seeding, seeded RNG) or equal-count time bins.

GMR (conditioning on ``t``): with ``h_c(t) ∝ pi_c N(t; mu_c^t, Sigma_c^tt)``,
``mu_c(t) = mu_c^x + Sigma_c^xt (t - mu_c^t) / Sigma_c^tt`` and
``S_c = Sigma_c^xx - Sigma_c^xt Sigma_c^tx / Sigma_c^tt``::

    mu(t)    = sum_c h_c mu_c(t)
    Sigma(t) = sum_c h_c (S_c + (mu_c(t) - mu(t)) (mu_c(t) - mu(t))^T)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_triangular

from common.types import FloatArray, IntArray
from learning.database import ReferenceDatabase
from learning.errors import LearningError

LOG_2PI = math.log(2.0 * math.pi)


def check_data(X: ArrayLike, n_components: int, name: str = "X") -> FloatArray:
    """Validate GMM training data (n, 1 + d): finite, 2-D, enough samples for the components.

    At least ``n_components * (n_features + 1)`` samples are required so that every
    component can have a full covariance.
    """
    arr = np.asarray(X, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise ValueError(f"{name}: expected shape (n, 1 + d) with column 0 = time and d >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        row = int(np.argwhere(~np.isfinite(arr))[0][0])
        raise ValueError(f"{name}: contains NaN or inf (first at row {row})")
    need = n_components * (arr.shape[1] + 1)
    if len(arr) < need:
        raise ValueError(
            f"{name}: {len(arr)} samples are too few for {n_components} components of dimension {arr.shape[1]} "
            f"(need at least {need}); record longer demonstrations or use fewer components"
        )
    return arr


def kmeans(X: FloatArray, k: int, rng: np.random.Generator, n_iter: int = 100) -> tuple[IntArray, FloatArray]:
    """Lloyd's k-means with k-means++ seeding.

    Parameters
    ----------
    X : ndarray, shape (n, D)
    k : int
    rng : numpy Generator
        Source of the seeding randomness.
    n_iter : int
        Most Lloyd iterations; stops earlier when labels no longer change.

    Returns
    -------
    labels : ndarray of int, shape (n,)
    centres : ndarray, shape (k, D)
    """
    n = len(X)
    centres = np.empty((k, X.shape[1]))
    centres[0] = X[rng.integers(n)]
    d2 = np.sum((X - centres[0]) ** 2, axis=1)
    for c in range(1, k):
        # k-means++: next centre drawn with probability proportional to d^2
        total = float(d2.sum())
        idx = int(rng.choice(n, p=d2 / total)) if total > 0 else int(rng.integers(n))
        centres[c] = X[idx]
        d2 = np.minimum(d2, np.sum((X - centres[c]) ** 2, axis=1))
    labels = np.full(n, -1, dtype=np.intp)
    for _ in range(n_iter):
        dist = np.sum(X**2, axis=1)[:, None] - 2.0 * X @ centres.T + np.sum(centres**2, axis=1)[None, :]
        new = np.argmin(dist, axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        for c in range(k):
            members = X[labels == c]
            # an empty cluster takes the point farthest from its centre
            centres[c] = members.mean(axis=0) if len(members) else X[int(np.argmax(np.min(dist, axis=1)))]
    return labels, centres


def time_bin_labels(t: ArrayLike, k: int) -> IntArray:
    """Labels (n,) splitting samples into ``k`` equal-count bins of increasing time."""
    order = np.argsort(np.asarray(t, dtype=np.float64), kind="stable")
    labels = np.empty(len(order), dtype=np.intp)
    labels[order] = (np.arange(len(order)) * k) // len(order)
    return labels


def check_reg_covar(reg_covar: float) -> float:
    if not (reg_covar >= 0 and math.isfinite(reg_covar)):
        raise ValueError(f"reg_covar must be finite and >= 0, got {reg_covar}")
    return float(reg_covar)


def m_step(X: FloatArray, resp: FloatArray, reg_covar: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Weights (C,), means (C, D), covariances (C, D, D) from responsibilities (n, C)."""
    nk = resp.sum(axis=0) + 10.0 * np.finfo(np.float64).eps
    means = resp.T @ X / nk[:, None]
    diff = X[None, :, :] - means[:, None, :]  # (C, n, D)
    # Sigma_c = sum_n r_nc (x_n - mu_c)(x_n - mu_c)^T / N_c + reg I
    covs = np.matmul(np.swapaxes(diff * resp.T[:, :, None], 1, 2), diff) / nk[:, None, None]
    covs += reg_covar * np.eye(X.shape[1])[None]
    return nk / len(X), means, covs


def log_sum_exp(a: FloatArray) -> FloatArray:
    """``log(sum_c exp(a[n, c]))`` per row of (n, C), shifted by the row maximum so nothing overflows."""
    top = np.max(a, axis=1, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)
    return np.log(np.sum(np.exp(a - top), axis=1)) + top[:, 0]


def log_gaussians(X: FloatArray, means: FloatArray, covs: FloatArray) -> FloatArray:
    """``log N(x_n; mu_c, Sigma_c)`` for all samples and components, shape (n, C).

    Raises
    ------
    LearningError
        (a ValueError) If a covariance is not positive definite (singular data; raise ``reg_covar``).
    """
    n, D = X.shape
    C = len(means)
    try:
        L = np.linalg.cholesky(covs)  # (C, D, D)
    except np.linalg.LinAlgError:
        low = np.linalg.eigvalsh(covs)[:, 0]
        c = int(np.argmin(low))
        raise LearningError(
            f"covariance of component {c} is singular or not positive definite (smallest eigenvalue "
            f"{low[c]:.3g}); the data is degenerate in some direction: raise reg_covar"
        ) from None
    # z = L^-1 (x - mu) through the (D x D) inverse factors, as scikit-learn's precisions_cholesky_:
    # one batched product instead of C triangular solves over all samples
    eye = np.eye(D)
    inv_L = np.stack([solve_triangular(L[c], eye, lower=True, check_finite=False) for c in range(C)])
    z = np.matmul(X[None, :, :] - means[:, None, :], np.swapaxes(inv_L, 1, 2))  # (C, n, D)
    log_det = 2.0 * np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1)  # (C,)
    # log N = -(D log 2 pi + log det Sigma + |z|^2) / 2
    return -0.5 * (D * LOG_2PI + log_det[None, :] + np.einsum("cnd,cnd->nc", z, z))


def e_step(X: FloatArray, weights: FloatArray, means: FloatArray, covs: FloatArray) -> tuple[float, FloatArray]:
    """Mean log-likelihood and log-responsibilities (n, C), by log-sum-exp."""
    with np.errstate(divide="ignore"):
        weighted = log_gaussians(X, means, covs) + np.log(weights)[None, :]
    norm = log_sum_exp(weighted)
    return float(np.mean(norm)), weighted - norm[:, None]


def initial_responsibilities(X: FloatArray, n_components: int, init: str, random_state: int | None) -> FloatArray:
    """Hard responsibilities (n, C) from k-means or from time bins on column 0."""
    if init == "kmeans":
        labels, _ = kmeans(X, n_components, np.random.default_rng(random_state))
    elif init == "time":
        labels = time_bin_labels(X[:, 0], n_components)
    else:
        raise ValueError(f"init must be 'kmeans' or 'time', got {init!r}")
    resp = np.zeros((len(X), n_components))
    resp[np.arange(len(X)), labels] = 1.0
    return resp


@dataclass(frozen=True)
class EMResult:
    """Fitted mixture: weights (C,), means (C, D), covariances (C, D, D), iterations, flag, trace."""

    weights: FloatArray
    means: FloatArray
    covariances: FloatArray
    n_iter: int
    converged: bool
    log_likelihood: FloatArray  # (n_iter,) mean log-likelihood of the parameters before each M-step


def em(
    X: FloatArray,
    weights: FloatArray,
    means: FloatArray,
    covs: FloatArray,
    tol: float,
    max_iter: int,
    reg_covar: float,
) -> EMResult:
    """Expectation-maximisation from given parameters.

    Iteration ``k`` evaluates the mean log-likelihood of the current parameters
    (E-step), re-estimates the parameters (M-step), and stops if the likelihood
    gained less than ``tol`` over iteration ``k - 1`` (the order scikit-learn
    uses); ``n_iter`` counts M-steps.
    """
    trace: list[float] = []
    converged = False
    n_iter = 0
    for _ in range(max_iter):
        ll, log_resp = e_step(X, weights, means, covs)
        trace.append(ll)
        weights, means, covs = m_step(X, np.exp(log_resp), reg_covar)
        n_iter += 1
        if len(trace) > 1 and trace[-1] - trace[-2] < tol:
            converged = True
            break
    return EMResult(weights, means, covs, n_iter, converged, np.asarray(trace))


def gmr(t: ArrayLike, weights: FloatArray, means: FloatArray, covs: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Gaussian mixture regression on column 0 (see the module docstring).

    Parameters
    ----------
    t : array-like, shape (N,)
        Query inputs.
    weights, means, covs : ndarray, shapes (C,), (C, 1 + d), (C, 1 + d, 1 + d)

    Returns
    -------
    mean : ndarray, shape (N, d)
    cov : ndarray, shape (N, d, d)
    """
    tq = np.asarray(t, dtype=np.float64)
    if tq.ndim != 1 or not np.all(np.isfinite(tq)):
        raise ValueError(f"gmr: query times must be a finite array of shape (N,), got shape {tq.shape}")
    mu_t, mu_x = means[:, 0], means[:, 1:]
    s_tt, s_xt, s_xx = covs[:, 0, 0], covs[:, 1:, 0], covs[:, 1:, 1:]
    # log h_c(t) = log pi_c + log N(t; mu_t, s_tt), normalised over c
    with np.errstate(divide="ignore"):
        log_h = np.log(weights)[None, :] - 0.5 * (
            LOG_2PI + np.log(s_tt)[None, :] + (tq[:, None] - mu_t[None, :]) ** 2 / s_tt[None, :]
        )
    h = np.exp(log_h - log_sum_exp(log_h)[:, None])
    gain = s_xt / s_tt[:, None]  # (C, d)
    mu_c = mu_x[None, :, :] + (tq[:, None] - mu_t[None, :])[:, :, None] * gain[None, :, :]  # (N, C, d)
    s_c = s_xx - np.einsum("ci,cj->cij", s_xt, gain)  # (C, d, d)
    mean = np.einsum("nc,ncd->nd", h, mu_c)
    dev = mu_c - mean[:, None, :]
    cov = np.einsum("nc,cij->nij", h, s_c) + np.einsum("nc,nci,ncj->nij", h, dev, dev)
    return mean, 0.5 * (cov + np.swapaxes(cov, 1, 2))


class GMM:
    """Gaussian mixture over ``X = [t, xi]`` with GMR on column 0.

    Parameters
    ----------
    n_components : int
        Number of Gaussians ``C`` (thesis: 10).
    tol : float
        Stop when the mean log-likelihood gains less than this per iteration.
    max_iter : int
        Most EM iterations.
    reg_covar : float
        Added to every covariance diagonal after each M-step (units of ``X``
        squared); keeps covariances of degenerate data invertible.
    init : {"kmeans", "time"}
        k-means (k-means++ seeding) or equal-count time bins.
    random_state : int or None
        Seed of the k-means seeding.

    Attributes (after :meth:`fit`)
    ------------------------------
    weights_ : ndarray, shape (C,)
    means_ : ndarray, shape (C, 1 + d)
    covariances_ : ndarray, shape (C, 1 + d, 1 + d)
    n_iter_ : int
        EM iterations (M-steps) run.
    converged_ : bool
        True if stopped by ``tol``.
    log_likelihood_ : ndarray, shape (n_iter_,)
        Mean log-likelihood at each E-step (before each M-step).
    """

    def __init__(
        self,
        n_components: int = 10,
        tol: float = 1e-4,
        max_iter: int = 3000,
        reg_covar: float = 1e-6,
        init: str = "kmeans",
        random_state: int | None = 0,
    ) -> None:
        if int(n_components) < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        if not (tol >= 0 and math.isfinite(tol)):
            raise ValueError(f"tol must be finite and >= 0, got {tol}")
        if int(max_iter) < 1:
            raise ValueError(f"max_iter must be >= 1, got {max_iter}")
        if init not in ("kmeans", "time"):
            raise ValueError(f"init must be 'kmeans' or 'time', got {init!r}")
        self.n_components = int(n_components)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.reg_covar = check_reg_covar(reg_covar)
        self.init = init
        self.random_state = random_state

    def initial_parameters(self, X: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Weights, means and covariances the EM starts from (k-means or time bins)."""
        arr = check_data(X, self.n_components)
        resp = initial_responsibilities(arr, self.n_components, self.init, self.random_state)
        return m_step(arr, resp, self.reg_covar)

    def fit(self, X: ArrayLike) -> GMM:
        """Fit to data ``X`` (n, 1 + d), column 0 = time; returns ``self``."""
        arr = check_data(X, self.n_components)
        w, mu, cov = self.initial_parameters(arr)
        res = em(arr, w, mu, cov, self.tol, self.max_iter, self.reg_covar)
        self.weights_, self.means_, self.covariances_ = res.weights, res.means, res.covariances
        self.n_iter_, self.converged_, self.log_likelihood_ = res.n_iter, res.converged, res.log_likelihood
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise ValueError("GMM is not fitted: call fit(X) first")

    def score_samples(self, X: ArrayLike) -> FloatArray:
        """Log-likelihood of each sample, shape (n,)."""
        self._check_fitted()
        arr = np.asarray(X, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != self.means_.shape[1]:
            raise ValueError(f"X: expected shape (n, {self.means_.shape[1]}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("X: contains NaN or inf")
        with np.errstate(divide="ignore"):
            weighted = log_gaussians(arr, self.means_, self.covariances_) + np.log(self.weights_)[None, :]
        return log_sum_exp(weighted)

    def score(self, X: ArrayLike) -> float:
        """Mean log-likelihood of ``X`` (n, 1 + d) under the fitted mixture."""
        return float(np.mean(self.score_samples(X)))

    def regress(self, t_query: ArrayLike) -> ReferenceDatabase:
        """GMR on column 0: the reference database ``{t_n, mu_n, Sigma_n}`` at ``t_query`` (N,)."""
        self._check_fitted()
        tq = np.asarray(t_query, dtype=np.float64)
        mean, cov = gmr(tq, self.weights_, self.means_, self.covariances_)
        return ReferenceDatabase(tq, mean, cov)
