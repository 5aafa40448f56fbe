"""Dynamic time warping of pose demonstrations on R^3 x SO(3).

Local cost between sample ``i`` of series ``a`` and sample ``j`` of series ``b``::

    c[i, j] = ||p_a[i] - p_b[j]||^2 + w_rot * d(q_a[i], q_b[j])^2

with ``d`` the geodesic angle (radians, sign-invariant).  The accumulated cost is
``D[i, j] = c[i, j] + min(D[i-1, j-1], D[i-1, j], D[i, j-1])``, vectorised with no
Python loop per cell, the costs computed in blocks of rows that stay in cache:

- without a band, one anti-diagonal ``k = i + j`` at a time: its cells depend
  only on diagonals ``k - 1`` and ``k - 2``, so each step is three whole-row
  operations on a skewed copy of the matrix (one contiguous row per diagonal);
- with a Sakoe-Chiba band (``|j - i (n_b - 1) / (n_a - 1)| <= window``), one row
  at a time: along a row ``D[i, j] = min(a[j], c[i, j] + D[i, j-1])`` with
  ``a[j] = c[i, j] + min(D[i-1, j-1], D[i-1, j])`` has the closed form
  ``D[i, j] = S[j] + min_{k <= j} (a[k] - S[k])``, ``S`` the running sum of
  ``c[i, :]``: one cumulative minimum per row, restricted to the band.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from common.types import FloatArray, IntArray
from geometry.quaternions import check_quaternions, pairwise_angle, slerp
from learning.demonstrations import Demonstration, demonstration_from_array

BLOCK_ROWS = 32
"""Rows of the cost matrix computed and accumulated together (a block stays in the CPU cache)."""


def _check_series(
    a_positions: ArrayLike,
    b_positions: ArrayLike,
    a_quaternions: ArrayLike | None,
    b_quaternions: ArrayLike | None,
    w_rot: float,
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
    a = np.asarray(a_positions, dtype=np.float64)
    b = np.asarray(b_positions, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"cost_matrix: expected positions (n_a, k) and (n_b, k), got {a.shape} and {b.shape}")
    if (a_quaternions is None) != (b_quaternions is None):
        raise ValueError("cost_matrix: give quaternions for both series or for neither")
    if not (w_rot >= 0 and math.isfinite(w_rot)):
        raise ValueError(f"w_rot must be finite and >= 0, got {w_rot}")
    if a_quaternions is None or b_quaternions is None or w_rot == 0.0:
        return a, b, None, None
    qa = np.asarray(a_quaternions, dtype=np.float64)
    qb = np.asarray(b_quaternions, dtype=np.float64)
    if qa.shape != (len(a), 4) or qb.shape != (len(b), 4):
        raise ValueError(
            f"cost_matrix: expected quaternions ({len(a)}, 4) and ({len(b)}, 4), got {qa.shape}, {qb.shape}"
        )
    return a, b, qa, qb


class _CostRows:
    """Rows of the local cost matrix, computed on demand (see :func:`cost_matrix`)."""

    def __init__(self, a: FloatArray, b: FloatArray, qa: FloatArray | None, qb: FloatArray | None, w_rot: float):
        # ||a - b||^2 = [a, |a|^2, 1] . [-2 b, 1, |b|^2]: one matrix product per block
        self.a_aug = np.concatenate([a, np.einsum("ij,ij->i", a, a)[:, None], np.ones((len(a), 1))], axis=1)
        self.b_aug_t = np.ascontiguousarray(
            np.concatenate([-2.0 * b, np.ones((len(b), 1)), np.einsum("ij,ij->i", b, b)[:, None]], axis=1).T
        )
        self.qa, self.qb = qa, qb
        self.sqrt_w = math.sqrt(w_rot)
        self.scratch = np.empty((BLOCK_ROWS, len(b))) if qa is not None else None

    def fill(self, r0: int, r1: int, out: FloatArray) -> None:
        """Write cost rows ``r0 .. r1 - 1`` (at most BLOCK_ROWS) into ``out`` (r1 - r0, n_b)."""
        np.matmul(self.a_aug[r0:r1], self.b_aug_t, out=out)
        np.maximum(out, 0.0, out=out)  # rounding can make tiny distances negative
        if self.qa is not None and self.qb is not None and self.scratch is not None:
            d = pairwise_angle(self.qa[r0:r1], self.qb, out=self.scratch[: r1 - r0])
            d *= self.sqrt_w
            np.multiply(d, d, out=d)
            out += d


def cost_matrix(
    a_positions: ArrayLike,
    b_positions: ArrayLike,
    a_quaternions: ArrayLike | None = None,
    b_quaternions: ArrayLike | None = None,
    w_rot: float = 1.0,
    out: FloatArray | None = None,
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
    out : ndarray, shape (n_a, n_b), optional
        Buffer for the result.

    Returns
    -------
    c : ndarray, shape (n_a, n_b)
    """
    a, b, qa, qb = _check_series(a_positions, b_positions, a_quaternions, b_quaternions, w_rot)
    c = np.empty((len(a), len(b))) if out is None else out
    rows = _CostRows(a, b, qa, qb, w_rot)
    for r0 in range(0, len(a), BLOCK_ROWS):
        r1 = min(len(a), r0 + BLOCK_ROWS)
        rows.fill(r0, r1, c[r0:r1])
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


def _accumulate_rows(c: FloatArray, lo: IntArray, hi: IntArray, r0: int, r1: int, tmp: FloatArray) -> None:
    """Rows ``r0 .. r1 - 1`` of ``c`` hold running sums ``S`` of local costs and row ``r0 - 1``
    holds accumulated costs; turn the rows into accumulated costs (module docstring)."""
    n_b = c.shape[1]
    if r0 == 0:
        c[0, hi[0] :] = np.inf  # D[0, j] = S[j] inside the band
        r0 = 1
    for i in range(r0, r1):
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
        np.fmin.accumulate(t, out=t)  # fmin: the same result as minimum here (no NaN), and a faster scan
        np.add(t, row[l:h], out=row[l:h])
        if l > 0:
            row[:l] = np.inf
        if h < n_b:
            row[h:] = np.inf


def accumulate_inplace(c: FloatArray, lo: IntArray, hi: IntArray) -> FloatArray:
    """Turn local costs (n_a, n_b) into accumulated DTW costs, in place.

    Cells outside the band ``lo[i] <= j < hi[i]`` become ``inf``.  See the
    module docstring for the row recurrence.  Returns ``c``.
    """
    np.cumsum(c, axis=1, out=c)  # S, running sums along each row
    _accumulate_rows(c, lo, hi, 0, c.shape[0], np.empty(c.shape[1]))
    return c


def _skewed_accumulate(
    fill: Callable[[int, int, FloatArray], None], n_a: int, n_b: int, work: FloatArray | None = None
) -> FloatArray:
    """Accumulated DTW costs without a band, one anti-diagonal at a time.

    ``fill(r0, r1, out)`` writes local-cost rows ``r0 .. r1 - 1`` into ``out``.
    Cell ``(i, j)`` lives at ``S[i + j, i + 1]`` of the returned (n_a + n_b - 1, n_a + 1)
    array: each anti-diagonal is one contiguous row, and its cells depend only on
    the two rows before, ``D(i, j) = c + min(S[k-1, i], S[k-1, i+1], S[k-2, i])`` with
    ``k = i + j``, so every step is three whole-row numpy operations (no scan).
    Column 0 and the cells just past each early diagonal hold ``inf``.
    """
    K, L = n_a + n_b - 1, n_a + 1
    S = np.empty((K, L)) if work is None else work[: K * L].reshape(K, L)
    S[:, 0] = np.inf
    m = np.arange(min(n_a - 1, K))
    S.reshape(-1)[m * L + m + 2] = np.inf  # cell (m + 1, -1) of diagonal m
    # skewed view: V[i, j] = S[i + j, i + 1]
    V = np.lib.stride_tricks.as_strided(S[:, 1:], shape=(n_a, n_b), strides=((L + 1) * 8, L * 8), writeable=True)
    block = np.empty((BLOCK_ROWS, n_b))
    tmp = np.empty(n_a)
    rows = list(S)  # 1-D row views: cheaper to slice than S[k, a:b] in the loop
    k_all = np.arange(K)
    lows = np.maximum(0, k_all - n_b + 1).tolist()
    highs = (np.minimum(k_all, n_a - 1) + 1).tolist()
    minimum, add = np.minimum, np.add
    done = 1  # diagonal 0 is the local cost of (0, 0)
    for r0 in range(0, n_a, BLOCK_ROWS):
        r1 = min(n_a, r0 + BLOCK_ROWS)
        fill(r0, r1, block[: r1 - r0])
        V[r0:r1] = block[: r1 - r0]  # the block's footprint in S stays in cache
        last = r1 if r1 < n_a else K  # diagonals k < r1 only touch rows i <= k < r1
        for k in range(done, last):
            lo, hi = lows[k], highs[k]
            t = tmp[: hi - lo]
            up = rows[k - 1]
            minimum(up[lo:hi], up[lo + 1 : hi + 1], out=t)  # (i-1, j), (i, j-1)
            if k >= 2:
                minimum(t, rows[k - 2][lo:hi], out=t)  # (i-1, j-1)
            cur = rows[k][lo + 1 : hi + 1]
            add(t, cur, out=cur)
        done = max(done, last)
    return S


def _skewed_backtrack(S: FloatArray, n_a: int, n_b: int) -> IntArray:
    """Optimal path (L, 2) from :func:`_skewed_accumulate` output; ties as in :func:`backtrack`."""
    i, j = n_a - 1, n_b - 1
    path = [(i, j)]
    item = S.item
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            k = i + j
            diag, up, left = item(k - 2, i), item(k - 1, i), item(k - 1, i + 1)
            if diag <= up and diag <= left:
                i, j = i - 1, j - 1
            elif up <= left:
                i -= 1
            else:
                j -= 1
        path.append((i, j))
    return np.array(path[::-1], dtype=np.intp)


def _banded_dtw(
    fill: Callable[[int, int, FloatArray], None], n_a: int, n_b: int, window: float, work: FloatArray | None
) -> tuple[IntArray, float]:
    """DTW inside a Sakoe-Chiba band, one row at a time (module docstring), block by block in cache."""
    D = np.empty((n_a, n_b)) if work is None else work[: n_a * n_b].reshape(n_a, n_b)
    lo, hi = band_limits(n_a, n_b, window)
    tmp = np.empty(n_b)
    for r0 in range(0, n_a, BLOCK_ROWS):
        r1 = min(n_a, r0 + BLOCK_ROWS)
        block = D[r0:r1]
        fill(r0, r1, block)
        np.cumsum(block, axis=1, out=block)
        _accumulate_rows(D, lo, hi, r0, r1, tmp)
    return backtrack(D), float(D[-1, -1])


def _dtw(
    fill: Callable[[int, int, FloatArray], None],
    n_a: int,
    n_b: int,
    window: float | None,
    work: FloatArray | None,
) -> tuple[IntArray, float]:
    if n_a == 0 or n_b == 0:
        raise ValueError(f"DTW of an empty series, got lengths {n_a} and {n_b}")
    if window is not None:
        return _banded_dtw(fill, n_a, n_b, window, work)
    S = _skewed_accumulate(fill, n_a, n_b, work)
    return _skewed_backtrack(S, n_a, n_b), float(S[-1, n_a])


def work_size(n_a: int, n_b: int) -> int:
    """Length of a work buffer that :func:`pose_dtw` and :func:`dtw_path` can reuse for (n_a, n_b) inputs."""
    return (n_a + n_b - 1) * (n_a + 1)


def pose_dtw(
    a_positions: ArrayLike,
    b_positions: ArrayLike,
    a_quaternions: ArrayLike | None = None,
    b_quaternions: ArrayLike | None = None,
    w_rot: float = 1.0,
    window: float | None = None,
    work: FloatArray | None = None,
) -> tuple[IntArray, float]:
    """DTW of two pose series with the manifold cost of :func:`cost_matrix`.

    The same result as ``dtw_path(cost_matrix(...), window)``, with the costs
    computed block by block (never a separate full cost matrix).

    Parameters
    ----------
    a_positions, b_positions, a_quaternions, b_quaternions, w_rot
        As for :func:`cost_matrix`.
    window : float, optional
        Sakoe-Chiba band half-width in samples (see :func:`band_limits`).
    work : ndarray, 1-D, optional
        Work buffer of at least :func:`work_size` elements, reused between calls.

    Returns
    -------
    path : ndarray of int, shape (L, 2)
        Index pairs ``(i, j)`` from ``(0, 0)`` to ``(n_a - 1, n_b - 1)``.
    total : float
        Sum of local costs along the path.
    """
    a, b, qa, qb = _check_series(a_positions, b_positions, a_quaternions, b_quaternions, w_rot)
    rows = _CostRows(a, b, qa, qb, w_rot)
    return _dtw(rows.fill, len(a), len(b), window, work)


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
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1:
        raise ValueError(f"dtw_path: expected a cost matrix (n_a, n_b), got shape {c.shape}")
    if not np.all(np.isfinite(c)) or np.any(c < 0):
        raise ValueError("dtw_path: costs must be finite and non-negative")

    def fill(r0: int, r1: int, out: FloatArray) -> None:
        out[...] = c[r0:r1]

    return _dtw(fill, c.shape[0], c.shape[1], window, None)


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
    work = np.empty(max(work_size(n_ref, len(d)) for d in ds))
    out = []
    for d in ds:
        if d is ref:
            p_w, q_w = ref.positions, q_ref_series
        else:
            path, _ = pose_dtw(ref.positions, d.positions, q_ref_series, d.quaternions, w_rot, window, work)
            p_w, q_w = warp_to_reference(path, n_ref, d.positions, d.quaternions)
        p_new, q_new = resample(ref.t, p_w, q_w, t_new)
        out.append(Demonstration(t_new, p_new, q_new, d.frames, d.rate_hz, d.name, d.frame))
    return out
