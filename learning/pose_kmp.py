"""KMP for full poses: positions in R^3 and orientations on SO(3) via a tangent space.

Orientations are learned as rotation vectors ``u = log(conj(q_aux) * q)`` in the
tangent space at a fixed auxiliary quaternion ``q_aux`` and mapped back with
``q = q_aux * exp(u)`` (Huang et al., "Toward orientation learning and adaptation
in Cartesian space", T-RO 2021).  One KMP runs on ``xi = [p (m), u (rad)]``
(6 outputs, full 6 x 6 covariances, so position-orientation correlations from
GMR are kept); quaternion via points go through the same map.  Valid while the
orientations stay within pi of ``q_aux``, which holds when ``q_aux`` is taken
from the data (:func:`learning.signs.sign_reference`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray
from geometry.quaternions import check_quaternions, exp_at, log_at
from learning.database import DEFAULT_VIA_VARIANCE, VIA_DT_TOL, ReferenceDatabase
from learning.kmp import KMP

PoseVia = tuple[float, ArrayLike, ArrayLike] | tuple[float, ArrayLike, ArrayLike, ArrayLike | None]


def pose_features(positions: ArrayLike, quaternions: ArrayLike, q_aux: ArrayLike) -> FloatArray:
    """``[p, log(conj(q_aux) q)]`` (n, 6) from positions (n, 3) in m and quaternions (n, 4)."""
    p = np.asarray(positions, dtype=np.float64)
    q = check_quaternions(quaternions, "quaternions")
    if p.ndim != 2 or p.shape[1] != 3 or q.shape != (len(p), 4):
        raise ValueError(f"pose_features: expected positions (n, 3) and quaternions (n, 4), got {p.shape}, {q.shape}")
    return np.concatenate([p, log_at(check_quaternions(q_aux, "q_aux"), q)], axis=1)


def poses_from_features(xi: ArrayLike, q_aux: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`pose_features`: positions (n, 3) and unit quaternions (n, 4) from (n, 6)."""
    arr = np.asarray(xi, dtype=np.float64)
    return arr[:, :3].copy(), exp_at(check_quaternions(q_aux, "q_aux"), arr[:, 3:6])


class PoseKMP:
    """KMP over poses ``[position, orientation]``; see the module docstring.

    Parameters
    ----------
    length_scale, lambda_mean, lambda_cov, via_variance : float
        As for :class:`~learning.kmp.KMP`; ``via_variance`` in m^2 and rad^2.

    Attributes (after :meth:`fit`)
    ------------------------------
    q_aux_ : ndarray, shape (4,)
        The auxiliary quaternion of the tangent space.
    kmp_ : KMP
        The underlying 6-output KMP.
    """

    def __init__(
        self,
        length_scale: float = 0.1,
        lambda_mean: float = 1.0,
        lambda_cov: float = 1.0,
        via_variance: float = DEFAULT_VIA_VARIANCE,
    ) -> None:
        self.length_scale = float(length_scale)
        self.lambda_mean = float(lambda_mean)
        self.lambda_cov = float(lambda_cov)
        self.via_variance = float(via_variance)
        self._kmp = KMP(length_scale, lambda_mean, lambda_cov, False, via_variance)

    def fit(self, db: ReferenceDatabase, q_aux: ArrayLike) -> PoseKMP:
        """Fit on a database whose means (N, 6) are ``[p (m), u (rad)]`` with ``u = log(conj(q_aux) q)``.

        Parameters
        ----------
        db : ReferenceDatabase
            Means (N, 6), covariances (N, 6, 6) (e.g. GMR of ``[t, p, u]``).
        q_aux : array-like, shape (4,)
            The base point of the tangent space, unit, scalar-first.
        """
        if not isinstance(db, ReferenceDatabase) or db.dim != 6:
            got = db.dim if isinstance(db, ReferenceDatabase) else type(db).__name__
            raise ValueError(f"PoseKMP.fit expects a ReferenceDatabase with 6 outputs [p, u], got {got}")
        self.q_aux_ = check_quaternions(q_aux, "q_aux").reshape(4)
        self.kmp_ = KMP(self.length_scale, self.lambda_mean, self.lambda_cov, False, self.via_variance).fit(db)
        return self

    def _fitted(self) -> KMP:
        if not hasattr(self, "kmp_"):
            raise ValueError("PoseKMP is not fitted: call fit(db, q_aux) first")
        return self.kmp_

    def with_via_points(self, vias: Sequence[PoseVia], dt_tol: float = VIA_DT_TOL) -> PoseKMP:
        """A new PoseKMP with pose via points; ``self`` is unchanged.

        Parameters
        ----------
        vias : sequence of tuples
            ``(t, position (3,), quaternion (4,))`` or ``(t, position, quaternion, cov (6, 6) or None)``,
            in the frame of the database; the covariance is over ``[p, u]``.
        """
        kmp = self._fitted()
        converted = []
        for k, via in enumerate(vias):
            if not isinstance(via, tuple | list) or len(via) not in (3, 4):
                raise ValueError(f"pose via point {k}: expected (t, position, quaternion[, cov]), got {via!r:.80}")
            p = np.asarray(via[1], dtype=np.float64)
            if p.shape != (3,):
                raise ValueError(f"pose via point {k}: position must have shape (3,), got {p.shape}")
            q = check_quaternions(via[2], f"pose via point {k}: quaternion")
            if q.shape != (4,):
                raise ValueError(f"pose via point {k}: quaternion must have shape (4,), got {q.shape}")
            xi = pose_features(p[None], q[None], self.q_aux_)[0]
            converted.append((float(via[0]), xi, via[3] if len(via) == 4 else None))
        out = PoseKMP(self.length_scale, self.lambda_mean, self.lambda_cov, self.via_variance)
        out.q_aux_ = self.q_aux_.copy()
        out.kmp_ = kmp.with_via_points(converted, dt_tol)
        return out

    @property
    def database_(self) -> ReferenceDatabase:
        return self._fitted().database_

    def predict(self, t_star: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Poses at ``t_star`` (M,).

        Returns
        -------
        positions : ndarray, shape (M, 3)
            m, in the database frame.
        quaternions : ndarray, shape (M, 4)
            Unit, scalar-first, ``q_aux * exp(u)`` (sign-continuous in t).
        covariances : ndarray, shape (M, 6, 6)
            Over ``[p (m), u (rad)]``, ``u`` in the tangent space at ``q_aux``.
        """
        mean, cov = self._fitted().predict(t_star)
        p, q = poses_from_features(mean, self.q_aux_)
        return p, q, cov
