"""The reference database ``D = {t_n, mu_n, Sigma_n}`` and its via points.

A database is what GMR hands to KMP: ``N`` time stamps with a Gaussian each
(mean ``mu_n`` (d,), covariance ``Sigma_n`` (d, d)).  Via points modulate it
(Huang et al. 2019, thesis Eq. 3.5): an entry within ``|t_n - t_via| < dt_tol``
(default 5e-4) is replaced by the via point, otherwise the via point is inserted
in time order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray

VIA_DT_TOL = 5e-4
"""Via points closer than this in time to a database entry replace it (database time units)."""

DEFAULT_VIA_VARIANCE = 1e-8
"""Default via-point covariance ``DEFAULT_VIA_VARIANCE * I`` (m^2 or rad^2): 0.1 mm, 0.1 mrad standard deviation.

Small enough that KMP passes within 0.5 mm of a via point on the real pick-and-place
data; the thesis' ``diag(1e-3)`` (3 cm standard deviation) is not (see the tests).
"""

SYMMETRY_TOL = 1e-9
"""Largest accepted ``|Sigma - Sigma^T|``, relative to ``max |Sigma|``, in :func:`check_covariances`."""


def check_covariances(cov: ArrayLike, n: int, d: int, name: str = "covariances") -> FloatArray:
    """Validate covariances (n, d, d): finite, symmetric, positive semi-definite; return them symmetrised.

    Raises
    ------
    ValueError
        Naming the shape or the first offending entry.
    """
    C = np.asarray(cov, dtype=np.float64)
    if C.shape != (n, d, d):
        raise ValueError(f"{name}: expected shape ({n}, {d}, {d}), got {C.shape}")
    if not np.all(np.isfinite(C)):
        raise ValueError(f"{name}: contains NaN or inf")
    scale = max(float(np.max(np.abs(C))), 1e-300) if C.size else 1.0
    asym = np.max(np.abs(C - np.swapaxes(C, 1, 2)), axis=(1, 2)) if C.size else np.zeros(0)
    if np.any(asym > SYMMETRY_TOL * scale):
        k = int(np.argmax(asym))
        raise ValueError(f"{name}[{k}] is not symmetric (max |S - S^T| = {asym[k]:.3g})")
    C = 0.5 * (C + np.swapaxes(C, 1, 2))
    if C.size:
        low = np.linalg.eigvalsh(C)[:, 0]
        bad = low < -1e-10 * scale
        if np.any(bad):
            k = int(np.argmax(bad))
            raise ValueError(f"{name}[{k}] is not positive semi-definite (smallest eigenvalue {low[k]:.3g})")
    return C


@dataclass(frozen=True, eq=False)
class ReferenceDatabase:
    """Time-indexed Gaussians ``{t_n, mu_n, Sigma_n}``, validated on construction.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Inputs (time or phase), finite.
    mean : ndarray, shape (N, d)
        Means ``mu_n``.
    cov : ndarray, shape (N, d, d)
        Covariances ``Sigma_n``, symmetric positive semi-definite.
    """

    t: FloatArray
    mean: FloatArray
    cov: FloatArray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        mu = np.asarray(self.mean, dtype=np.float64)
        if t.ndim != 1 or len(t) == 0:
            raise ValueError(f"ReferenceDatabase: t must have shape (N,) with N >= 1, got {t.shape}")
        if mu.ndim != 2 or mu.shape[0] != len(t) or mu.shape[1] == 0:
            raise ValueError(f"ReferenceDatabase: mean must have shape ({len(t)}, d), got {mu.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(mu))):
            raise ValueError("ReferenceDatabase: t or mean contains NaN or inf")
        cov = check_covariances(self.cov, len(t), mu.shape[1], "ReferenceDatabase: cov")
        object.__setattr__(self, "t", t.copy())
        object.__setattr__(self, "mean", mu.copy())
        object.__setattr__(self, "cov", cov)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def dim(self) -> int:
        """Output dimension ``d``."""
        return int(self.mean.shape[1])

    def with_via_points(
        self, vias: Sequence[tuple], dt_tol: float = VIA_DT_TOL, default_variance: float = DEFAULT_VIA_VARIANCE
    ) -> ReferenceDatabase:
        """A new database with via points; see :func:`insert_via_points`."""
        return insert_via_points(self, vias, dt_tol, default_variance)


ViaPoint = tuple[float, FloatArray, FloatArray]


def check_via_points(vias: Sequence[tuple], d: int, default_variance: float = DEFAULT_VIA_VARIANCE) -> list[ViaPoint]:
    """Validate via points ``(t, mean (d,))`` or ``(t, mean (d,), cov (d, d) or None)``.

    A missing covariance becomes ``default_variance * I``.  Returns ``(t, mean, cov)`` tuples.
    """
    out: list[ViaPoint] = []
    for k, via in enumerate(vias):
        if not isinstance(via, tuple | list) or len(via) not in (2, 3):
            raise ValueError(f"via point {k}: expected (t, mean) or (t, mean, cov), got {type(via).__name__}")
        t = float(via[0])
        if not math.isfinite(t):
            raise ValueError(f"via point {k}: time is {t}")
        mu = np.asarray(via[1], dtype=np.float64)
        if mu.shape != (d,):
            raise ValueError(f"via point {k}: mean must have shape ({d},), got {mu.shape}")
        if not np.all(np.isfinite(mu)):
            raise ValueError(f"via point {k}: mean contains NaN or inf")
        cov_in = via[2] if len(via) == 3 else None
        cov = default_variance * np.eye(d) if cov_in is None else np.asarray(cov_in, dtype=np.float64)
        cov = check_covariances(cov[None], 1, d, f"via point {k} cov")[0]
        out.append((t, mu, cov))
    times = sorted(v[0] for v in out)
    if any(b - a < VIA_DT_TOL for a, b in zip(times[:-1], times[1:])):
        raise ValueError(f"via points must be at least {VIA_DT_TOL:g} apart in time, got times {times}")
    return out


def insert_via_points(
    db: ReferenceDatabase,
    vias: Sequence[tuple],
    dt_tol: float = VIA_DT_TOL,
    default_variance: float = DEFAULT_VIA_VARIANCE,
) -> ReferenceDatabase:
    """Modulate a database with via points (replace within ``dt_tol``, else insert).

    Parameters
    ----------
    db : ReferenceDatabase
    vias : sequence of tuples
        ``(t, mean (d,))`` or ``(t, mean (d,), cov (d, d))``; a missing or None
        covariance is ``default_variance * I``.
    dt_tol : float
        The nearest entry with ``|t_n - t| < dt_tol`` is replaced.

    Returns
    -------
    ReferenceDatabase
        A new database sorted by time; ``db`` is unchanged.
    """
    checked = check_via_points(vias, db.dim, default_variance)
    t, mean, cov = list(db.t), list(db.mean), list(db.cov)
    for tv, mv, cv in checked:
        arr = np.asarray(t)
        k = int(np.argmin(np.abs(arr - tv)))
        if abs(arr[k] - tv) < dt_tol:
            t[k], mean[k], cov[k] = tv, mv, cv
        else:
            t.append(tv)
            mean.append(mv)
            cov.append(cv)
    order = np.argsort(np.asarray(t), kind="stable")
    return ReferenceDatabase(np.asarray(t)[order], np.asarray(mean)[order], np.asarray(cov)[order])
