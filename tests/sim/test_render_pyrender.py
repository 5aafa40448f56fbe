"""Two independent renderers agree on one scene: masks (IoU >= 0.95) and depth (median < 2 mm)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.render_pyrender import PyrenderRenderer
from sim.render_sapien import SapienRenderer
from sim.sampling import SceneConfig, ViewConfig, sample_scene
from sim.workcell import CameraModel


@pytest.mark.slow
def test_sapien_and_pyrender_agree_on_masks_and_depth() -> None:
    cfg = ViewConfig(camera=CameraModel(width=320, height=240))
    spec = sample_scene(21, 0, 3, SceneConfig(min_clamps=4, max_clamps=6), cfg)
    a = SapienRenderer(cfg.camera).render(spec)
    b = PyrenderRenderer(cfg.camera).render(spec)
    checked = 0
    for fa, fb in zip(a, b):
        np.testing.assert_array_equal(fa.rgb.shape, fb.rgb.shape)
        for i, obj in enumerate(spec.objects):
            ma, mb = fa.object_index == i, fb.object_index == i
            if ma.sum() < 30 or obj.shape == "table":
                continue
            iou = (ma & mb).sum() / (ma | mb).sum()
            assert iou >= 0.95, f"{obj.name}: mask IoU {iou:.3f}"
            both = ma & mb & (fa.depth > 0) & (fb.depth > 0)
            dz = float(np.median(np.abs(fa.depth[both] - fb.depth[both])))
            assert dz < 0.002, f"{obj.name}: median depth difference {dz * 1000:.2f} mm"
            checked += 1
        # the background and the robot agree too
        assert ((fa.depth > 0) == (fb.depth > 0)).mean() > 0.99
    assert checked >= 10


def test_pyrender_depth_of_the_table_top_is_exact() -> None:
    from geometry.camera import backproject, look_at
    from geometry.transforms import transform_points
    from sim.records import Lighting, ObjectSpec, SceneSpec, View
    from sim.robot import HOME_QPOS
    from sim.sampling import workcell_objects

    model = CameraModel(width=160, height=120)
    table = workcell_objects(np.random.default_rng(0))[0]
    T = look_at([0.9, 0.4, 0.35], [0.6, -0.2, 0.0], up=[0.2, 0.1, 1.0])  # steep and rolled
    spec = SceneSpec(
        scene_id=0,
        objects=(ObjectSpec(table.name, table.shape, table.size, table.T_world_object, table.material),),
        lighting=Lighting((0.5, 0.5, 0.5), (0.0, 0.0, -1.0), (1.0, 1.0, 1.0)),
        views=(View(model.K(), T, model.width, model.height),),
        robot_qpos=HOME_QPOS,
    )
    frame = PyrenderRenderer(model).render(spec)[0]
    rows, cols = np.nonzero(frame.object_index == 0)
    pts = transform_points(T, backproject(np.stack([cols, rows], -1).astype(float), frame.depth[rows, cols], model.K()))
    assert len(pts) > 0.7 * model.width * model.height
    assert np.abs(pts[:, 2]).max() < 1e-4
    assert np.median(np.abs(pts[:, 2])) < 1e-5
