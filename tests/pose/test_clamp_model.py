"""The clamp model: resting poses and surface samples."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pose.clamp_model import clamp_model, principal_angle
from sim import workcell as wc
from sim.assets import mesh_for


def test_resting_poses_touch_the_plane() -> None:
    m = clamp_model()
    assert m.resting[0].name == "upright_in_hole" and m.resting[0].in_hole
    np.testing.assert_array_equal(m.resting[0].R, np.eye(3))
    for r in m.resting:
        z = m.vertices @ r.R.T[:, 2] + r.z
        if r.in_hole:
            # the base's bottom face rests on the rail top; only the peg goes lower, into the hole
            assert abs(z.min() + wc.CLAMP_PEG_LENGTH) < 1e-9
        else:
            assert abs(z.min()) < 1e-7
        np.testing.assert_allclose(r.R.T @ r.R, np.eye(3), atol=1e-9)
    names = [r.name for r in m.resting]
    assert len(set(names)) == len(names)
    assert sum(r.probability for r in m.resting if not r.in_hole) <= 1.0 + 1e-9


def test_lying_on_a_side_puts_the_origin_at_half_the_width() -> None:
    m = clamp_model()
    side = [r for r in m.resting if r.name.endswith("_down-y")]
    assert side and abs(side[0].z - wc.CLAMP_WIDTH / 2) < 1e-6


def test_samples_lie_on_the_mesh_with_unit_normals() -> None:
    m = clamp_model()
    assert m.points.shape == (3000, 3)
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-9)
    lo, hi = m.points.min(axis=0), m.points.max(axis=0)
    np.testing.assert_allclose(lo, [-wc.CLAMP_LENGTH / 2, -wc.CLAMP_WIDTH / 2, -wc.CLAMP_PEG_LENGTH], atol=1e-3)
    np.testing.assert_allclose(hi, [wc.CLAMP_LENGTH / 2, wc.CLAMP_WIDTH / 2, wc.CLAMP_HEIGHT], atol=1e-3)


def test_principal_angle() -> None:
    t = np.linspace(-1.0, 1.0, 21)
    line = np.column_stack([t * np.cos(0.3), t * np.sin(0.3)])
    assert abs(principal_angle(line) - 0.3) < 1e-12
    assert abs(principal_angle(-line[:, ::-1]) - (np.pi / 2 - 0.3)) < 1e-12


def test_resting_poses_do_not_depend_on_the_order_of_equal_probabilities(monkeypatch: pytest.MonkeyPatch) -> None:
    # the mirror-image sides have equal probabilities, which trimesh's unstable argsort left in an order that
    # depended on numpy's SIMD sort (AVX-512, AVX2, baseline): names and indices differed between CPUs
    transforms, probs = trimesh.poses.compute_stable_poses(mesh_for("clamp", ()))
    ref = clamp_model.__wrapped__(100)
    assert any(abs(a.probability - b.probability) < 1e-12 for a, b in zip(ref.resting, ref.resting[1:]))
    for perm in (np.arange(len(probs))[::-1], np.random.default_rng(0).permutation(len(probs))):
        monkeypatch.setattr(trimesh.poses, "compute_stable_poses", lambda mesh, p=perm: (transforms[p], probs[p]))
        again = clamp_model.__wrapped__(100)
        assert [r.name for r in again.resting] == [r.name for r in ref.resting]
        for a, b in zip(again.resting, ref.resting):
            np.testing.assert_array_equal(a.R, b.R)
