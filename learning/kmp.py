"""Kernelized movement primitives (Huang, Rozo, Silverio, Caldwell, IJRR 2019).

Given a reference database ``{t_n, mu_n, Sigma_n}_{n=1..N}`` and the kernel
``k(t, t') = exp(-(t - t')^2 / (2 l^2))`` (``l`` a length scale, in the units of
``t``), KMP predicts at ``t*``::

    E[xi(t*)] = k* (K + lambda_mean Sigma)^-1 mu
    D[xi(t*)] = (N / lambda_cov) (k(t*, t*) - k* (K + lambda_cov Sigma)^-1 k*^T)

with ``K`` the (N d x N d) kernel matrix ``[k(t_i, t_j) I_d]``, ``k*`` the
(d x N d) row ``[k(t*, t_n) I_d]``, ``Sigma = blockdiag(Sigma_n)`` and ``mu`` the
stacked means.  The thesis (Eq. 3.2) prints ``Sigma^-1``: a typo; the paper uses
``Sigma``.  The thesis' Eq. 3.3 also writes the kernel as ``exp(-l (t - t')^2)``
(``l`` a precision) while its Fig. 4.3 behaves as if ``l`` were a length scale;
here ``l`` is a length scale.  Far from the data ``k* -> 0``, so the mean tends to
0 and the covariance to ``(N / lambda_cov) k(t, t)``.

Derivative mode: the output is ``xi = [x, dx/dt]`` (d = 2 o) and every kernel
block is the analytic covariance of a function and its derivative::

    [[k,          dk/dt'       ],        dk/dt'       =  k r / l^2
     [dk/dt,      d2k/dt dt'   ]] (x) I_o  with  dk/dt =  -k r / l^2,   r = t - t'
                                              d2k/dt dt' = k (1 / l^2 - r^2 / l^4)

so ``k(t*, t*) = diag(1, 1 / l^2) (x) I_o``.

Linear algebra: ``K + lambda Sigma`` is factorised once per lambda by Cholesky
(``L L^T``), ``(K + lambda Sigma)^-1 mu`` is a Cholesky solve done at fit time (a
mean prediction is then one (M x N) product), and the covariance is
``(N / lambda_cov) (k(t*, t*) - W^T W)`` with ``W = L^-1 k*^T``, a forward
substitution at prediction time.  There is no explicit inverse: ``k* G k*^T`` with
``G = (K + lambda Sigma)^-1`` formed explicitly loses several 1e-9 on a 400-entry
database (d = 3) and up to 1e-4 in derivative mode to the cancellation against
``k(t*, t*)``.

Unknowns are ordered dimension-major (output ``o``, then entry ``n``, then derivative
order ``p``; ``B = N P`` rows per output): the kernel part is ``I_o (x) K_t``, the
off-diagonal blocks ``A_o'o = lambda Sigma_o'o`` (``o' != o``) are block diagonal
(``Sigma_o'o`` holds the cross covariances ``Sigma_n[(p, o'), (p', o)]``), and the
right-hand sides of output ``o`` are zero above block ``o``, so their substitution
starts at block ``o``.  The substitution runs over the row blocks: off-diagonal blocks
of ``L`` enter as matrix products, and each triangular diagonal block is halved
recursively down to leaves of at most ``LEAF`` rows, solved by substitution in place,
so nearly all the work is matrix-matrix products (a BLAS triangular solve with many
right-hand sides is two to three times slower per multiply-add; multiplying by
explicit inverses of the leaves instead is barely faster and loses accuracy on
ill-conditioned databases, 1e-6 in a derivative-mode example).  The first block column
needs no product: ``L_o'0 = lambda Sigma_o'0 L_00^-T``, so
``L_o'0 W_0 = lambda Sigma_o'0 (L_00^-T W_0)`` for every ``o'`` after one back
substitution.  About ``5.5 N^2 M`` multiply-adds for d = 3.  ``W^T W`` is summed per
query over the rows that both factors have, once per pair of columns, so the
predicted covariances are exactly symmetric.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import LinAlgError, blas, cho_solve, cholesky

from common.types import FloatArray
from learning.database import DEFAULT_VIA_VARIANCE, VIA_DT_TOL, ReferenceDatabase, insert_via_points
from learning.errors import LearningError


def kernel(ta: ArrayLike, tb: ArrayLike, length_scale: float) -> FloatArray:
    """Squared-exponential kernel matrix ``exp(-(ta_i - tb_j)^2 / (2 l^2))``, shape (Na, Nb)."""
    r = np.asarray(ta, dtype=np.float64)[:, None] - np.asarray(tb, dtype=np.float64)[None, :]
    return np.exp(-0.5 * (r / length_scale) ** 2)


def kernel_blocks(ta: ArrayLike, tb: ArrayLike, length_scale: float, derivatives: bool) -> FloatArray:
    """Kernel blocks ``cov([f(ta_i), f'(ta_i)], [f(tb_j), f'(tb_j)])``, shape (Na, P, Nb, P).

    ``P = 2`` in derivative mode (see the module docstring), else ``P = 1``.
    """
    a = np.asarray(ta, dtype=np.float64)
    b = np.asarray(tb, dtype=np.float64)
    r = a[:, None] - b[None, :]
    inv_l2 = 1.0 / length_scale**2
    k = np.exp(-0.5 * r * r * inv_l2)
    if not derivatives:
        return k[:, None, :, None]
    out = np.empty((len(a), 2, len(b), 2))
    out[:, 0, :, 0] = k
    out[:, 0, :, 1] = k * r * inv_l2  # d k / d tb
    out[:, 1, :, 0] = -k * r * inv_l2  # d k / d ta
    out[:, 1, :, 1] = k * (inv_l2 - r * r * inv_l2 * inv_l2)  # d2 k / d ta d tb
    return out


def prior_covariance(length_scale: float, derivatives: bool) -> FloatArray:
    """``k(t, t)`` blocks (P, P): ``[[1]]`` or ``diag(1, 1 / l^2)``."""
    return np.diag([1.0, 1.0 / length_scale**2]) if derivatives else np.ones((1, 1))


def check_hyperparameters(length_scale: float, lambda_mean: float, lambda_cov: float) -> None:
    for name, v in (("length_scale", length_scale), ("lambda_mean", lambda_mean), ("lambda_cov", lambda_cov)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"KMP: {name} must be finite and > 0, got {v}")


def system_matrix(db: ReferenceDatabase, length_scale: float, lam: float, derivatives: bool) -> FloatArray:
    """``K + lam Sigma`` in dimension-major order, shape (N d, N d); see the module docstring."""
    N, d = db.mean.shape
    P = 2 if derivatives else 1
    O = d // P
    B = N * P
    Kt = kernel_blocks(db.t, db.t, length_scale, derivatives).reshape(B, B)
    A = np.empty((O, B, O, B))
    for o in range(O):
        for o2 in range(O):
            A[o, :, o2, :] = Kt if o == o2 else 0.0
    # Sigma_n[(p, o), (p', o')] is added at row (o, n, p), column (o', n, p')
    i_n, i_p, i_o, i_p2, i_o2 = np.meshgrid(
        np.arange(N), np.arange(P), np.arange(O), np.arange(P), np.arange(O), indexing="ij", sparse=True
    )
    flat = ((i_o * B + i_n * P + i_p) * (O * B) + i_o2 * B + i_n * P + i_p2).ravel()
    A.reshape(-1)[flat] += lam * db.cov.reshape(N, P, O, P, O).ravel()
    return A.reshape(N * d, N * d)


def factorize(A: FloatArray, lam: float) -> FloatArray:
    """Lower Cholesky factor of ``K + lam Sigma``; LearningError (a ValueError) if it is not positive definite."""
    try:
        return cholesky(A, lower=True, check_finite=False)
    except LinAlgError:
        raise LearningError(
            f"KMP: K + {lam:g} * Sigma is not positive definite: the database covariances are singular where "
            "kernel rows coincide (repeated times?); regularise the covariances or raise lambda"
        ) from None


LEAF = 64
"""Most rows of a leaf of the covariance substitution (see the module docstring); 32 to 64 rows are
the fastest with one BLAS thread (N = 400, d = 3), larger leaves make fewer but slower BLAS calls."""


def leaf_edges(B: int, leaf: int = LEAF) -> tuple[int, ...]:
    """Boundaries ``0 .. B`` of ``ceil(B / leaf)`` near-equal leaves."""
    k = max(1, -(-B // leaf))
    return tuple(B * i // k for i in range(k + 1))


@dataclass(frozen=True, eq=False)
class KMPState:
    """Everything a prediction needs: database, factors and weights.

    ``alpha`` (O, N P) is ``(K + lambda_mean Sigma)^-1 mu`` in dimension-major order;
    ``L_mean`` and ``L_cov`` are lower Cholesky factors (N d, N d).
    """

    db: ReferenceDatabase
    length_scale: float
    lambda_mean: float
    lambda_cov: float
    derivatives: bool
    L_mean: FloatArray
    L_cov: FloatArray
    alpha: FloatArray


def kmp_fit(
    db: ReferenceDatabase, length_scale: float, lambda_mean: float, lambda_cov: float, derivatives: bool
) -> KMPState:
    """Factorise ``K + lambda Sigma`` and solve for the mean weights (see :class:`KMPState`)."""
    check_hyperparameters(length_scale, lambda_mean, lambda_cov)
    N, d = db.mean.shape
    P = 2 if derivatives else 1
    if d % P:
        raise ValueError(f"KMP derivative mode needs outputs [x, dx/dt] of even dimension, got d = {d}")
    O = d // P
    L_mean = factorize(system_matrix(db, length_scale, lambda_mean, derivatives), lambda_mean)
    L_cov = (
        L_mean
        if lambda_cov == lambda_mean
        else factorize(system_matrix(db, length_scale, lambda_cov, derivatives), lambda_cov)
    )
    mu = db.mean.reshape(N, P, O).transpose(2, 0, 1).reshape(-1)
    alpha = cho_solve((L_mean, True), mu, check_finite=False).reshape(O, N * P)
    return KMPState(db, length_scale, lambda_mean, lambda_cov, derivatives, L_mean, L_cov, alpha)


def check_query(t_star: ArrayLike) -> FloatArray:
    t = np.asarray(t_star, dtype=np.float64)
    if t.ndim == 0:
        t = t[None]
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError(f"KMP: query times must be finite with shape (M,), got shape {t.shape}")
    return t


def query_kernel(state: KMPState, t: FloatArray) -> FloatArray:
    """Kernel blocks (M, P, N, P) between query times ``t`` (M,) and the database."""
    return kernel_blocks(t, state.db.t, state.length_scale, state.derivatives)


def mean_from_kernel(state: KMPState, Kq: FloatArray) -> FloatArray:
    """Means (M, d) from the query kernel blocks ``Kq`` (M, P, N, P)."""
    M, P, N, _ = Kq.shape
    return (Kq.reshape(M * P, N * P) @ state.alpha.T).reshape(M, P * len(state.alpha))


def leaf_solve(L: FloatArray, R: FloatArray, transpose: bool) -> None:
    """``R <- L^-1 R`` (or ``L^-T R``) in place by substitution, ``L`` (s, s) lower triangular, ``R`` (s, c).

    ``R^T`` is Fortran-ordered when ``R`` is C-ordered, so BLAS solves ``X^T L^T = R^T``
    (``X^T L = R^T``) from the right on ``R``'s own memory.
    """
    out = blas.dtrsm(1.0, L, R.T, side=1, lower=1, trans_a=0 if transpose else 1, overwrite_b=1)
    if not np.may_share_memory(out, R):
        R[...] = out.T


def lower_solve(L: FloatArray, edges: tuple[int, ...], R: FloatArray, i: int, j: int) -> None:
    """``R[e_i:e_j] <- L[e_i:e_j, e_i:e_j]^-1 R[e_i:e_j]`` in place (``e = edges``, ``L`` lower triangular).

    A range is halved into two solves joined by one matrix product; leaves are
    solved by substitution.
    """
    a, b = edges[i], edges[j]
    if j - i == 1:
        leaf_solve(L[a:b, a:b], R[a:b], transpose=False)
        return
    m = (i + j) // 2
    c = edges[m]
    lower_solve(L, edges, R, i, m)
    R[c:b] -= L[c:b, a:c] @ R[a:c]
    lower_solve(L, edges, R, m, j)


def upper_solve(L: FloatArray, edges: tuple[int, ...], R: FloatArray, i: int, j: int) -> None:
    """``R[e_i:e_j] <- L[e_i:e_j, e_i:e_j]^-T R[e_i:e_j]`` in place, as :func:`lower_solve` for ``L^T``."""
    a, b = edges[i], edges[j]
    if j - i == 1:
        leaf_solve(L[a:b, a:b], R[a:b], transpose=True)
        return
    m = (i + j) // 2
    c = edges[m]
    upper_solve(L, edges, R, m, j)
    R[a:c] -= L[c:b, a:c].T @ R[c:b]
    upper_solve(L, edges, R, i, m)


def covariance_from_kernel(state: KMPState, Kq: FloatArray, leaf: int = LEAF) -> FloatArray:
    """Covariances (M, d, d) from the query kernel blocks ``Kq`` (M, P, N, P); see the module docstring.

    Block ``r`` of ``W`` (rows ``r B .. (r + 1) B``) is held as ``X_r`` (B, (r + 1) P M)
    with columns ordered (output ``o <= r``, query derivative order ``p``, query ``m``):
    the right-hand side of output ``r`` is ``k*^T``, those of outputs ``o < r`` are
    ``-sum_j L_rj X_j``, and ``X_r = L_rr^-1`` of that.  ``leaf`` bounds the rows of the
    substitution's leaves (the results agree to rounding for any ``leaf``).
    """
    M, P, N, _ = Kq.shape
    O = state.db.dim // P
    B, PM, V = N * P, P * M, O * P
    L, lam = state.L_cov, state.lambda_cov
    edges = leaf_edges(B, leaf)
    n_leaves = len(edges) - 1
    cross_cov = state.db.cov.reshape(N, P, O, P, O)
    kT = np.ascontiguousarray(Kq.transpose(2, 3, 1, 0)).reshape(B, PM)  # rows (n, p'), columns (p, m)
    gram = np.zeros((M, V, V))  # upper triangle of W^T W per query, index (o, p)
    X: list[FloatArray] = []
    Z0 = np.empty((B, 0))
    for r in range(O):
        rows = slice(r * B, (r + 1) * B)
        Xr = np.empty((B, (r + 1) * PM))
        Xr[:, r * PM :] = kT
        if r:
            # output 0: L_r0 X_0 = lambda Sigma_r0 Z0 (block diagonal), outputs 0 < o < r: products with X_j
            S = -lam * cross_cov[:, :, r, :, 0]
            if P == 1:
                np.multiply(S.reshape(N, 1), Z0, out=Xr[:, :PM])
            else:
                Xr[:, :PM] = np.einsum("npq,nqc->npc", S, Z0.reshape(N, P, PM)).reshape(B, PM)
            Xr[:, PM : r * PM] = 0.0
            for j in range(1, r):
                Xr[:, : (j + 1) * PM] -= L[rows, j * B : (j + 1) * B] @ X[j]
        lower_solve(L[rows, rows], edges, Xr, 0, n_leaves)
        if r == 0 and O > 1:
            Z0 = Xr.copy()
            upper_solve(L[rows, rows], edges, Z0, 0, n_leaves)
        if r < O - 1:
            X.append(Xr)
        Xv = Xr.reshape(B, (r + 1) * P, M)
        for a in range((r + 1) * P):
            gram[:, a, a : (r + 1) * P] += np.einsum("rm,rhm->mh", Xv[:, a], Xv[:, a:])
    cross = (gram + np.swapaxes(np.triu(gram, 1), 1, 2)).reshape(M, O, P, O, P).transpose(0, 2, 1, 4, 3)
    prior = np.einsum("ab,ij->aibj", prior_covariance(state.length_scale, state.derivatives), np.eye(O))
    cov = (N / lam) * (prior[None] - cross)
    return cov.reshape(M, P * O, P * O)


def kmp_mean(state: KMPState, t_star: ArrayLike) -> FloatArray:
    """Predicted means (M, d) at ``t_star`` (M,)."""
    return mean_from_kernel(state, query_kernel(state, check_query(t_star)))


def kmp_covariance(state: KMPState, t_star: ArrayLike) -> FloatArray:
    """Predicted covariances (M, d, d) at ``t_star`` (M,)."""
    return covariance_from_kernel(state, query_kernel(state, check_query(t_star)))


def kmp_predict(state: KMPState, t_star: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Predicted means (M, d) and covariances (M, d, d) at ``t_star`` (M,), one kernel evaluation for both."""
    Kq = query_kernel(state, check_query(t_star))
    return mean_from_kernel(state, Kq), covariance_from_kernel(state, Kq)


class KMP:
    """Kernelized movement primitive over a :class:`~learning.database.ReferenceDatabase`.

    Parameters
    ----------
    length_scale : float
        Kernel length scale ``l`` in the units of the database times.
    lambda_mean : float
        Regularisation of the mean, ``lambda`` in ``(K + lambda Sigma)^-1 mu``.
    lambda_cov : float
        Regularisation of the covariance, ``lambda_c``.
    derivatives : bool
        Outputs are ``[x, dx/dt]`` and the kernel carries its time-derivative blocks.
    via_variance : float
        Covariance ``via_variance * I`` of via points given without one.

    Examples
    --------
    >>> kmp = KMP(length_scale=0.1).fit(db)                            # doctest: +SKIP
    >>> mean, cov = kmp.with_via_points([(1.0, end, None)]).predict(t)  # doctest: +SKIP
    """

    def __init__(
        self,
        length_scale: float = 0.1,
        lambda_mean: float = 1.0,
        lambda_cov: float = 1.0,
        derivatives: bool = False,
        via_variance: float = DEFAULT_VIA_VARIANCE,
    ) -> None:
        check_hyperparameters(length_scale, lambda_mean, lambda_cov)
        if not (math.isfinite(via_variance) and via_variance >= 0):
            raise ValueError(f"KMP: via_variance must be finite and >= 0, got {via_variance}")
        self.length_scale = float(length_scale)
        self.lambda_mean = float(lambda_mean)
        self.lambda_cov = float(lambda_cov)
        self.derivatives = bool(derivatives)
        self.via_variance = float(via_variance)

    def fit(self, db: ReferenceDatabase) -> KMP:
        """Factorise for ``db``; returns ``self``."""
        if not isinstance(db, ReferenceDatabase):
            raise ValueError(f"KMP.fit expects a ReferenceDatabase, got {type(db).__name__}")
        self.state_ = kmp_fit(db, self.length_scale, self.lambda_mean, self.lambda_cov, self.derivatives)
        return self

    @property
    def database_(self) -> ReferenceDatabase:
        """The (possibly via-point modulated) database of the fitted KMP."""
        return self._state().db

    def _state(self) -> KMPState:
        if not hasattr(self, "state_"):
            raise ValueError("KMP is not fitted: call fit(db) first")
        return self.state_

    def with_via_points(self, vias: Sequence[tuple], dt_tol: float = VIA_DT_TOL) -> KMP:
        """A new KMP fitted on the database modulated by via points; ``self`` is unchanged.

        Parameters
        ----------
        vias : sequence of tuples
            ``(t, mean (d,))`` or ``(t, mean (d,), cov (d, d) or None)``; a database
            entry within ``dt_tol`` of ``t`` is replaced, otherwise the via point is inserted.
        """
        db = insert_via_points(self._state().db, vias, dt_tol, self.via_variance)
        return KMP(self.length_scale, self.lambda_mean, self.lambda_cov, self.derivatives, self.via_variance).fit(db)

    def predict_mean(self, t_star: ArrayLike) -> FloatArray:
        """Means (M, d) at ``t_star`` (M,), without the covariance (cheaper)."""
        return kmp_mean(self._state(), t_star)

    def predict(self, t_star: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Means (M, d) and covariances (M, d, d) at ``t_star`` (M,)."""
        return kmp_predict(self._state(), t_star)
