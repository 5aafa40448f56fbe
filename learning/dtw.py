"""Dynamic time warping of pose demonstrations on R^3 x SO(3).

Local cost between sample ``i`` of series ``a`` and sample ``j`` of series ``b``::

    c[i, j] = ||p_a[i] - p_b[j]||^2 + w_rot * d(q_a[i], q_b[j])^2

with ``d`` the geodesic angle (radians, sign-invariant).  The accumulated cost
``D[i, j] = c[i, j] + min(D[i-1, j-1], D[i-1, j], D[i, j-1])`` is computed one row
at a time, vectorised over the row: along a row the recurrence
``D[i, j] = min(a[j], c[i, j] + D[i, j-1])`` with ``a[j] = c[i, j] + min(D[i-1, j-1], D[i-1, j])``
has the closed form ``D[i, j] = S[j] + min_{k <= j} (a[k] - S[k])``, ``S`` the running
sum of ``c[i, :]``, i.e. one cumulative minimum per row (no Python loop per cell).

An optional Sakoe-Chiba band keeps ``|j - i (n_b - 1) / (n_a - 1)| <= window``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from geometry.quaternions import check_quaternions, pairwise_angle, slerp
from learning.demonstrations import Demonstration, demonstration_from_array

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def cost_matrix(
    a_positions: ArrayLike,
    b_positions: ArrayLike,
    a_quaternions: ArrayLike | None = None,
    b_quaternions: ArrayLike | None = None,
    w_rot: float = 1.0,
    out: FloatArray | None = None,
    rot_buffer: FloatArray | None = None,
) -> FloatArray:
    """Local DTW costs ``||p_a - p_b||^2 + w_rot * d(q_a, q_b)^2`` for all pairs.

    Parameters
    ----------
    a_positions : array-like, shape (n_a, k)
        Positions (m) or any Euclidean features of series a.
    b_positions : array-like, shape (n_b, k)
        The same for series b.
    a_quaternions, b_quaternions : array-like, shapes (n_a, 4), (n_b, 4), optional
        Orientations; omitted (both) for a Euclidean cost.
    w_rot : float
        Weight of the squared geodesic angle, m^2 / rad^2.
    out, rot_buffer : ndarray, shape (n_a, n_b), optional
        Buffers for the result and for the rotation term (saves allocations in loops).

    Returns
    -------
    c : ndarray, shape (n_a, n_b)
    """
    a = np.asarray(a_positions, dtype=np.float64)
    b = np.asarray(b_positions, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"cost_matrix: expected positions (n_a, k) and (n_b, k), got {a.shape} and {b.shape}")
    if (a_quaternions is None) != (b_quaternions is None):
        raise ValueError("cost_matrix: give quaternions for both series or for neither")
    # ||a - b||^2 = [a, |a|^2, 1] . [-2 b, 1, |b|^2]: one matrix product, clipped at 0 against rounding
    ones_a, ones_b = np.ones((len(a), 1)), np.ones((len(b), 1))
    a_aug = np.concatenate([a, np.einsum("ij,ij->i", a, a)[:, None], ones_a], axis=1)
    b_aug = np.concatenate([-2.0 * b, ones_b, np.einsum("ij,ij->i", b, b)[:, None]], axis=1)
    c = np.matmul(a_aug, b_aug.T, out=out)
    np.maximum(c, 0.0, out=c)
    if a_quaternions is not None and b_quaternions is not None and w_rot != 0.0:
        d = pairwise_angle(a_quaternions, b_quaternions, out=rot_buffer)
        d *= math.sqrt(w_rot)
        np.multiply(d, d, out=d)
        c += d
    return c


def band_limits(n_a: int, n_b: int, window: float | None) -> tuple[IntArray, IntArray]:
    """Per row ``i`` of an (n_a, n_b) cost matrix, the allowed columns ``lo[i] <= j < hi[i]``.

    The band is ``|j - i s| <= w`` with ``s = (n_b - 1) / (n_a - 1)``; ``w`` is
    ``window`` raised to at least ``(s + 1) / 2`` so that a warping path always
    exists.  ``window=None`` allows every cell.
    """
    if window is None:
        return np.zeros(n_a, dtype=np.intp), np.full(n_a, n_b, dtype=np.intp)
    if not (window >= 0 and math.isfinite(window)):
        raise ValueError(f"window must be a non-negative number of samples or None, got {window}")
    s = (n_b - 1) / (n_a - 1) if n_a > 1 else float(n_b)
    w = max(float(window), (s + 1.0) / 2.0)
    centre = np.arange(n_a) * s
    lo = np.clip(np.ceil(centre - w - 1e-9), 0, n_b - 1).astype(np.intp)
    hi = np.clip(np.floor(centre + w + 1e-9) + 1, 1, n_b).astype(np.intp)
    lo[0], hi[-1] = 0, n_b
    return lo, hi


def accumulate_inplace(c: FloatArray, lo: IntArray, hi: IntArray) -> FloatArray:
    """Turn local costs (n_a, n_b) into accumulated DTW costs, in place.

    Cells outside the band ``lo[i] <= j < hi[i]`` become ``inf``.  See the
    module docstring for the row recurrence.  Returns ``c``.
    """
    n_a, n_b = c.shape
    np.cumsum(c, axis=1, out=c)  # S, running sums along each row
    c[0, hi[0] :] = np.inf
    tmp = np.empty(n_b)
    for i in range(1, n_a):
        prev, row = c[i - 1], c[i]
        l, h = int(lo[i]), int(hi[i])
        t = tmp[: h - l]
        # m[j] = min(D[i-1, j], D[i-1, j-1]) - S[j-1], with S[-1] = 0
        if l == 0:
            t[0] = prev[0]
            np.minimum(prev[1:h], prev[: h - 1], out=t[1:])
            np.subtract(t[1:], row[: h - 1], out=t[1:])
        else:
            np.minimum(prev[l:h], prev[l - 1 : h - 1], out=t)
            np.subtract(t, row[l - 1 : h - 1], out=t)
        np.fmin.accumulate(t, out=t)  # fmin: same result without NaN, faster scan
        np.add(t, row[l:h], out=row[l:h])
        if l > 0:
            row[:l] = np.inf
        if h < n_b:
            row[h:] = np.inf
    return c


def backtrack(D: FloatArray) -> IntArray:
    """Optimal warping path (L, 2) of index pairs ``(i, j)`` from accumulated costs (n_a, n_b).

    Ties prefer the diagonal step, then ``(i-1, j)``, then ``(i, j-1)``.
    """
    i, j = D.shape[0] - 1, D.shape[1] - 1
    path = [(i, j)]
    item = D.item
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            diag, up, left = item(i - 1, j - 1), item(i - 1, j), item(i, j - 1)
            if diag <= up and diag <= left:
                i, j = i - 1, j - 1
            elif up <= left:
                i -= 1
            else:
                j -= 1
        path.append((i, j))
    return np.array(path[::-1], dtype=np.intp)


def dtw_path(cost: ArrayLike, window: float | None = None) -> tuple[IntArray, float]:
    """Optimal DTW alignment of a local cost matrix.

    Parameters
    ----------
    cost : array-like, shape (n_a, n_b)
        Non-negative local costs, e.g. from :func:`cost_matrix`.
    window : float, optional
        Sakoe-Chiba band half-width in samples (see :func:`band_limits`).

    Returns
    -------
    path : ndarray of int, shape (L, 2)
        Index pairs ``(i, j)`` from ``(0, 0)`` to ``(n_a - 1, n_b - 1)``, each step
        one of ``(1, 1)``, ``(1, 0)``, ``(0, 1)``.
    total : float
        Sum of local costs along the path.
    """
    c = np.array(cost, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1:
        raise ValueError(f"dtw_path: expected a cost matrix (n_a, n_b), got shape {c.shape}")
    if not np.all(np.isfinite(c)) or np.any(c < 0):
        raise ValueError("dtw_path: costs must be finite and non-negative")
    lo, hi = band_limits(c.shape[0], c.shape[1], window)
    D = accumulate_inplace(c, lo, hi)
    return backtrack(D), float(D[-1, -1])


def warp_to_reference(
    path: IntArray, n_ref: int, positions: ArrayLike, quaternions: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Samples of series b on the index grid of the reference a.

    Each reference index ``i`` gets the mean of the b samples matched to it by
    ``path`` (positions averaged; quaternions averaged in R^4 after a sign-continuous
    series, then normalised: matched samples are neighbours).

    Returns
    -------
    positions : ndarray, shape (n_ref, 3)
    quaternions : ndarray, shape (n_ref, 4)
    """
    p = np.asarray(positions, dtype=np.float64)
    q = np.asarray(quaternions, dtype=np.float64)
    i, j = path[:, 0], path[:, 1]
    count = np.bincount(i, minlength=n_ref).astype(np.float64)
    p_sum = np.stack([np.bincount(i, weights=p[j, k], minlength=n_ref) for k in range(p.shape[1])], axis=1)
    q_sum = np.stack([np.bincount(i, weights=q[j, k], minlength=n_ref) for k in range(4)], axis=1)
    p_out: FloatArray = p_sum.astype(np.float64) / count[:, None]
    q_out: FloatArray = q_sum.astype(np.float64) / np.linalg.norm(q_sum, axis=1, keepdims=True)
    return p_out, q_out


def resample(
    t: ArrayLike, positions: ArrayLike, quaternions: ArrayLike, t_new: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Interpolate a pose series at new times: positions linearly, quaternions by slerp.

    Parameters
    ----------
    t : array-like, shape (n,)
        Strictly increasing sample times, s.
    positions : array-like, shape (n, 3)
    quaternions : array-like, shape (n, 4)
    t_new : array-like, shape (m,)
        Query times within ``[t[0], t[-1]]`` (clipped to it).

    Returns
    -------
    positions : ndarray, shape (m, 3)
    quaternions : ndarray, shape (m, 4)
    """
    tt = np.asarray(t, dtype=np.float64)
    tn = np.clip(np.asarray(t_new, dtype=np.float64), tt[0], tt[-1])
    p = np.asarray(positions, dtype=np.float64)
    q = np.asarray(quaternions, dtype=np.float64)
    k = np.clip(np.searchsorted(tt, tn, side="right") - 1, 0, len(tt) - 2)
    s = (tn - tt[k]) / (tt[k + 1] - tt[k])
    p_new = p[k] + s[:, None] * (p[k + 1] - p[k])
    return p_new, slerp(q[k], q[k + 1], s)


def _as_demonstration(d: Demonstration | ArrayLike, h: int) -> Demonstration:
    if isinstance(d, Demonstration):
        return d
    demo, _ = demonstration_from_array(d, name=f"demo {h}")
    return demo


def dtw_align(
    demos: Sequence[Demonstration | ArrayLike],
    reference: int = 0,
    *,
    w_rot: float = 1.0,
    window: float | None = None,
    n_samples: int | None = None,
) -> list[Demonstration]:
    """Align every demonstration to a reference one in time and resample all on one time base.

    Parameters
    ----------
    demos : sequence of Demonstration or array-like (n_h, 8)
        Demonstrations (arrays: columns ``t, x, y, z, qw, qx, qy, qz``, repeated
        timestamps dropped), all in the same frame.  Give sign-continuous
        quaternions (see :mod:`learning.signs`); the cost itself is sign-invariant.
    reference : int
        Index of the reference demonstration.
    w_rot : float
        Weight of the squared geodesic angle in the local cost, m^2 / rad^2.
    window : float, optional
        Sakoe-Chiba band half-width in samples; None for no band.
    n_samples : int, optional
        Length of the common time base; default: the reference's length.

    Returns
    -------
    aligned : list of Demonstration
        One per input, in the input frame, all with the same times
        ``linspace(t_ref[0], t_ref[-1], n_samples)`` (s) and the input's ``frames``.
    """
    ds = [_as_demonstration(d, h) for h, d in enumerate(demos)]
    if not ds:
        raise ValueError("dtw_align: needs at least one demonstration, got none")
    if not 0 <= reference < len(ds):
        raise ValueError(f"dtw_align: reference index {reference} out of range for {len(ds)} demonstrations")
    if not (w_rot >= 0 and math.isfinite(w_rot)):
        raise ValueError(f"dtw_align: w_rot must be finite and >= 0, got {w_rot}")
    ref = ds[reference]
    n_ref = len(ref)
    n_out = n_ref if n_samples is None else int(n_samples)
    if n_out < 2:
        raise ValueError(f"dtw_align: n_samples must be at least 2, got {n_samples}")
    t_new = np.linspace(ref.t[0], ref.t[-1], n_out)
    q_ref_series = check_quaternions(ref.quaternions)
    size = n_ref * max(len(d) for d in ds)
    buf, rot_buf = np.empty(size), np.empty(size)
    out = []
    for d in ds:
        if d is ref:
            p_w, q_w = ref.positions, q_ref_series
        else:
            shape = (n_ref, len(d))
            c = cost_matrix(
                ref.positions,
                d.positions,
                q_ref_series,
                d.quaternions,
                w_rot,
                out=buf[: shape[0] * shape[1]].reshape(shape),
                rot_buffer=rot_buf[: shape[0] * shape[1]].reshape(shape),
            )
            lo, hi = band_limits(n_ref, len(d), window)
            path = backtrack(accumulate_inplace(c, lo, hi))
            p_w, q_w = warp_to_reference(path, n_ref, d.positions, d.quaternions)
        p_new, q_new = resample(ref.t, p_w, q_w, t_new)
        out.append(Demonstration(t_new, p_new, q_new, d.frames, d.rate_hz, d.name, d.frame))
    return out
