"""Scene sampling: rails, holes, resting objects, no interpenetration."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from geometry.transforms import invert_transform, transform_points
from sim import workcell as wc
from sim.assets import mesh_for
from sim.records import SceneSpec
from sim.sampling import SceneConfig, ViewConfig, sample_scene


@pytest.fixture(scope="module")
def scenes() -> list[SceneSpec]:
    cfg = SceneConfig(min_clamps=6, max_clamps=8, min_distractors=4, max_distractors=6)
    return [sample_scene(11, sid, 2, cfg, ViewConfig()) for sid in range(6)]


def test_on_rail_clamps_sit_upright_with_their_peg_in_a_hole(scenes: list[SceneSpec]) -> None:
    holes = wc.hole_positions()
    n = 0
    for s in scenes:
        for o in s.objects:
            if o.category == "clamp_on_rail":
                p = o.T_world_object[:3, 3]
                assert np.min(np.linalg.norm(holes - p, axis=1)) < 1e-9
                assert o.T_world_object[2, 2] == pytest.approx(1.0)
                n += 1
    assert n > 0


def test_the_peg_fits_the_hole_with_clearance() -> None:
    assert 2 * wc.CLAMP_PEG_RADIUS < wc.HOLE_DIAMETER * np.cos(np.pi / 24)  # hole is a 24-gon
    assert wc.CLAMP_PEG_LENGTH < wc.RAIL_HEIGHT


def test_loose_objects_rest_on_the_table_or_rails(scenes: list[SceneSpec]) -> None:
    for s in scenes:
        for o in s.objects:
            if o.static:
                continue
            pts = transform_points(o.T_world_object, mesh_for(o.shape, o.size).vertices)
            lowest = pts[:, 2].min()
            # resting: touching the table (z = 0) or a rail top, within PhysX's contact offset
            assert lowest > wc.TABLE_TOP_Z - 1.5e-3, f"{o.name} sinks {(-lowest) * 1000:.1f} mm into the table"
            assert lowest < wc.TABLE_TOP_Z + wc.RAIL_HEIGHT + 0.02, f"{o.name} floats"


def _penetration(a: trimesh.Trimesh, T_a: np.ndarray, b: trimesh.Trimesh, T_b: np.ndarray) -> float:
    """Deepest point of a's surface inside b (m, >= 0)."""
    pts = transform_points(invert_transform(T_b) @ T_a, trimesh.sample.sample_surface_even(a, 400, seed=0)[0])
    pts = np.vstack([pts, transform_points(invert_transform(T_b) @ T_a, a.vertices)])
    lo, hi = b.bounds
    near = np.all((pts > lo - 1e-3) & (pts < hi + 1e-3), axis=1)
    if not near.any():
        return 0.0
    d = trimesh.proximity.signed_distance(b, pts[near])  # positive inside
    return float(max(0.0, d.max()))


def test_nothing_interpenetrates(scenes: list[SceneSpec]) -> None:
    worst = 0.0
    for s in scenes:
        objs = [o for o in s.objects if o.shape != "table"]
        for i, a in enumerate(objs):
            for b in objs[i + 1 :]:
                if a.static and b.static and "clamp" not in (a.shape, b.shape):
                    continue  # rails and bin are laid out apart by construction
                ma, mb = mesh_for(a.shape, a.size), mesh_for(b.shape, b.size)
                worst = max(worst, _penetration(ma, a.T_world_object, mb, b.T_world_object))
                worst = max(worst, _penetration(mb, b.T_world_object, ma, a.T_world_object))
    # PhysX keeps resting contacts within its contact offset (about a millimetre)
    assert worst < 1.5e-3, f"deepest interpenetration {worst * 1000:.2f} mm"


def test_the_same_seed_gives_the_same_scene() -> None:
    a = sample_scene(5, 2, 3, SceneConfig(), ViewConfig())
    b = sample_scene(5, 2, 3, SceneConfig(), ViewConfig())
    assert [o.name for o in a.objects] == [o.name for o in b.objects]
    for oa, ob in zip(a.objects, b.objects):
        np.testing.assert_array_equal(oa.T_world_object, ob.T_world_object)
    np.testing.assert_array_equal(a.robot_qpos, b.robot_qpos)


def test_views_look_at_the_clamps_and_view_zero_is_the_workstation_camera(scenes: list[SceneSpec]) -> None:
    for s in scenes:
        assert s.views[0].name == "workstation"
        np.testing.assert_allclose(s.views[0].T_world_camera, wc.workstation_camera_pose())
        poi = np.mean([o.T_world_object[:3, 3] for o in s.objects if o.shape == "clamp"], axis=0)
        for v in s.views[1:]:
            p = transform_points(invert_transform(v.T_world_camera), poi)
            assert p[2] > 0.3
            assert np.hypot(p[0], p[1]) / p[2] < 0.4  # within about 22 degrees of the optical axis
