"""The depth-sensor noise model: its spread, its holes, and 'no reading' staying 0."""

from __future__ import annotations

import numpy as np
import pytest

from sim.depth_noise import apply_depth_noise, axial_sigma


def test_none_is_an_exact_copy() -> None:
    d = np.random.default_rng(0).uniform(0.5, 2.0, (20, 30)).astype(np.float32)
    out = apply_depth_noise(d, "none", np.random.default_rng(1))
    np.testing.assert_array_equal(out, d)
    assert out is not d


def test_kinect_noise_follows_the_axial_model_on_a_flat_wall() -> None:
    z = 1.5
    d = np.full((200, 200), z, np.float32)
    out = apply_depth_noise(d, "kinect", np.random.default_rng(2))
    valid = out > 0
    assert 0.99 < valid.mean() < 0.999  # only random dropout on a flat wall
    # 1 mm quantisation adds 1/12 mm^2 of variance
    expected = np.sqrt(axial_sigma(np.array(z)) ** 2 + 1e-6 / 12)
    assert np.std(out[valid] - z) == pytest.approx(expected, rel=0.05)
    np.testing.assert_allclose(np.round(out[valid] * 1000), out[valid] * 1000, atol=1e-3)


def test_kinect_noise_loses_pixels_at_depth_edges_and_keeps_holes() -> None:
    d = np.full((100, 100), 1.0, np.float32)
    d[:, 50:] = 1.3
    d[10:20, 10:20] = 0.0
    out = apply_depth_noise(d, "kinect", np.random.default_rng(3))
    assert np.all(out[12:18, 12:18] == 0)
    edge = out[5:95, 49:51]
    assert (edge == 0).mean() > 0.4


def test_unknown_model_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown depth noise model"):
        apply_depth_noise(np.ones((2, 2), np.float32), "tof", np.random.default_rng(0))
