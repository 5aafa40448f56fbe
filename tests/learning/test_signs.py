"""Quaternion signs: continuity and one data-derived reference, on data near w = 0."""

from __future__ import annotations

import numpy as np

from geometry.quaternions import exp_at, log, log_at
from learning.demonstrations import Demonstration
from learning.signs import align_signs, count_sign_jumps, sign_reference


def test_synthetic_series_through_w_zero() -> None:
    u = np.linspace(-0.4, 0.4, 81)[:, None] * np.array([[0.2, 1.0, 0.0]])
    q = exp_at([0.0, 0.0, 1.0, 0.0], u)  # about 180 degrees about y, swinging through it: w crosses 0
    canonical = np.where(q[:, :1] < 0, -q, q)
    flipped = -canonical[::-1]
    assert count_sign_jumps(canonical) == 1
    ref = sign_reference([canonical, flipped])
    out = align_signs([canonical, flipped], ref)
    for s in out:
        assert count_sign_jumps(s) == 0
        assert np.sum(s @ ref) > 0
    np.testing.assert_allclose(out[0], out[1][::-1], atol=1e-15)


def test_real_data_near_w_zero(dlr_demos: list[Demonstration]) -> None:
    qs = [d.quaternions for d in dlr_demos]
    canonical = [np.where(q[:, :1] < 0, -q, q) for q in qs]
    # README: a naive w >= 0 rule makes about 12 jumps of pi on this data
    naive_jumps = sum(count_sign_jumps(q) for q in canonical)
    assert 8 <= naive_jumps <= 16
    ref = sign_reference(canonical)
    assert abs(ref[0]) < 0.1  # the data's own reference sits near w = 0, far from the identity
    out = align_signs(canonical, ref)
    for q in out:
        assert count_sign_jumps(q) == 0
        assert np.max(np.linalg.norm(np.diff(q, axis=0), axis=1)) < 0.05
        # tangent coordinates at the reference are continuous; at the identity they are not
        assert np.max(np.linalg.norm(np.diff(log_at(ref, q), axis=0), axis=1)) < 0.05
    assert max(np.max(np.linalg.norm(np.diff(log(q), axis=0), axis=1)) for q in out) > 3.0
