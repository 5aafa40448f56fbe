"""ReferenceDatabase validation and via-point replace-or-insert."""

from __future__ import annotations

import numpy as np
import pytest

from learning import ReferenceDatabase
from learning.database import DEFAULT_VIA_VARIANCE, VIA_DT_TOL, check_covariances, insert_via_points


def small_db() -> ReferenceDatabase:
    t = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    return ReferenceDatabase(t, np.arange(10.0).reshape(5, 2), np.tile(np.eye(2) * 0.1, (5, 1, 1)))


def test_via_point_replaces_within_tolerance_else_inserts() -> None:
    db = small_db()
    out = insert_via_points(db, [(0.5 + 0.9 * VIA_DT_TOL, [7.0, 7.0]), (0.6, [8.0, 8.0], np.eye(2))])
    np.testing.assert_allclose(out.t, [0.0, 0.25, 0.5 + 0.9 * VIA_DT_TOL, 0.6, 0.75, 1.0])
    np.testing.assert_array_equal(out.mean[2], [7.0, 7.0])
    np.testing.assert_array_equal(out.cov[2], DEFAULT_VIA_VARIANCE * np.eye(2))
    np.testing.assert_array_equal(out.mean[3], [8.0, 8.0])
    np.testing.assert_array_equal(out.cov[3], np.eye(2))
    # just outside the tolerance: inserted next to the entry, not replacing it
    out2 = db.with_via_points([(0.5 + 1.1 * VIA_DT_TOL, [7.0, 7.0])])
    assert len(out2) == 6 and out2.mean[2].tolist() == [4.0, 5.0]
    # the original is untouched
    np.testing.assert_array_equal(db.t, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(db.mean[2], [4.0, 5.0])


def test_via_point_validation() -> None:
    db = small_db()
    with pytest.raises(ValueError, match=r"via point 0: mean must have shape \(2,\), got \(3,\)"):
        db.with_via_points([(0.1, [1.0, 2.0, 3.0])])
    with pytest.raises(ValueError, match="via point 0: mean contains NaN"):
        db.with_via_points([(0.1, [1.0, np.nan])])
    with pytest.raises(ValueError, match="via point 1 cov.*not positive semi-definite"):
        db.with_via_points([(0.1, [1.0, 2.0]), (0.2, [1.0, 2.0], -np.eye(2))])
    with pytest.raises(ValueError, match="at least 0.0005 apart"):
        db.with_via_points([(0.1, [1.0, 2.0]), (0.1001, [1.0, 2.0])])
    with pytest.raises(ValueError, match=r"expected \(t, mean\) or \(t, mean, cov\)"):
        db.with_via_points([0.1])  # type: ignore[list-item]


def test_database_validation() -> None:
    with pytest.raises(ValueError, match=r"mean must have shape \(3, d\), got \(2, 2\)"):
        ReferenceDatabase(np.zeros(3), np.zeros((2, 2)), np.zeros((3, 2, 2)))
    with pytest.raises(ValueError, match=r"expected shape \(3, 2, 2\), got \(3, 2\)"):
        ReferenceDatabase(np.zeros(3), np.zeros((3, 2)), np.zeros((3, 2)))
    asym = np.tile(np.array([[1.0, 0.5], [0.0, 1.0]]), (3, 1, 1))
    with pytest.raises(ValueError, match=r"cov\[0\] is not symmetric"):
        ReferenceDatabase(np.zeros(3), np.zeros((3, 2)), asym)
    with pytest.raises(ValueError, match="t or mean contains NaN"):
        ReferenceDatabase(np.array([0.0, np.nan, 1.0]), np.zeros((3, 2)), np.zeros((3, 2, 2)))
    C = check_covariances(np.tile(np.diag([1.0, 0.0]), (2, 1, 1)), 2, 2)  # semi-definite is accepted
    assert C.shape == (2, 2, 2)
