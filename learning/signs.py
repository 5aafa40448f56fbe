"""Quaternion signs across a set of demonstrations.

``q`` and ``-q`` are the same rotation, but means, covariances and interpolation
in R^4 or in a tangent space need one consistent sign.  The rule used here:

1. each demonstration is made sign-continuous (``<q_i, q_{i+1}> >= 0``), and
2. each whole demonstration is flipped, if needed, so that it agrees on average
   with one reference quaternion ``q_ref`` taken from the data (the sign-invariant
   mean of all samples), never with the identity.

Forcing ``w >= 0`` instead breaks on real data that sits near ``w = 0``
(rotations near 180 degrees): every crossing of ``w = 0`` becomes a jump.
The maths (product, continuity, mean) lives in :mod:`geometry.quaternions`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray
from geometry.quaternions import check_quaternions, make_continuous, mean


def sign_reference(series: Sequence[ArrayLike]) -> FloatArray:
    """Reference quaternion (4,) of a set of series: the sign-invariant mean of all samples.

    Parameters
    ----------
    series : sequence of array-like, shapes (n_h, 4)
        Unit quaternions, any signs.

    Returns
    -------
    q_ref : ndarray, shape (4,)
        Unit quaternion (Markley mean), returned with ``w >= 0``.
    """
    if len(series) == 0:
        raise ValueError("sign_reference: needs at least one quaternion series, got none")
    stacked = np.concatenate([check_quaternions(s, f"series {h}").reshape(-1, 4) for h, s in enumerate(series)])
    return mean(stacked)


def align_signs(series: Sequence[ArrayLike], q_ref: ArrayLike) -> list[FloatArray]:
    """Make each series sign-continuous, then flip whole series to agree with ``q_ref``.

    Parameters
    ----------
    series : sequence of array-like, shapes (n_h, 4)
        Unit quaternions per demonstration.
    q_ref : array-like, shape (4,)
        Reference quaternion, e.g. from :func:`sign_reference`.

    Returns
    -------
    series : list of ndarray, shapes (n_h, 4)
        Same rotations; ``<q_i, q_{i+1}> >= 0`` within each series and
        ``sum_i <q_i, q_ref> >= 0`` for each series.
    """
    ref = check_quaternions(q_ref, "q_ref")
    out = []
    for s in series:
        cont = make_continuous(check_quaternions(s, "series"))
        out.append(-cont if float(np.sum(cont @ ref)) < 0.0 else cont)
    return out


def count_sign_jumps(q: ArrayLike) -> int:
    """Number of consecutive pairs with ``<q_i, q_{i+1}> < 0`` in a series (n, 4)."""
    arr = np.asarray(q, dtype=np.float64)
    return int(np.count_nonzero(np.sum(arr[1:] * arr[:-1], axis=1) < 0.0))
