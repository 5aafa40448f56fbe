"""PhysX settling: loose objects come to rest on the fixed ones, flat, where they fell, in input order."""

from __future__ import annotations

import numpy as np

from geometry.transforms import rotation_about_z, transform_from
from sim import workcell as wc
from sim.physics import settle
from sim.records import Material, ObjectSpec

GREY = Material(rgba=(0.5, 0.5, 0.5, 1.0))


def _table() -> ObjectSpec:
    size = (wc.TABLE_X[1] - wc.TABLE_X[0], wc.TABLE_Y[1] - wc.TABLE_Y[0], wc.TABLE_THICKNESS)
    centre = [(wc.TABLE_X[0] + wc.TABLE_X[1]) / 2, (wc.TABLE_Y[0] + wc.TABLE_Y[1]) / 2, wc.TABLE_TOP_Z]
    return ObjectSpec("table", "table", size, transform_from(np.eye(3), centre), GREY)


def _box(name: str, x: float, y: float, yaw: float, tilt: float) -> ObjectSpec:
    c, s = np.cos(tilt), np.sin(tilt)
    R = rotation_about_z(yaw) @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    T = transform_from(R, [x, y, wc.TABLE_TOP_Z + 0.05])
    return ObjectSpec(name, "box", (0.04, 0.03, 0.02), T, GREY, static=False)


def test_dropped_boxes_rest_flat_on_the_table_in_input_order() -> None:
    loose = [_box("a", 0.45, -0.2, 0.3, 0.2), _box("b", 0.55, 0.2, -1.0, -0.15)]
    poses = settle([_table()], loose, max_time=3.0)
    assert len(poses) == 2
    for spec, T in zip(loose, poses):
        assert T.shape == (4, 4) and np.allclose(T[3], [0, 0, 0, 1])
        # the box's frame sits at the centre of its bottom face: on the table top, z up
        assert abs(T[2, 3] - wc.TABLE_TOP_Z) < 1.5e-3
        assert np.degrees(np.arccos(np.clip(T[2, 2], -1, 1))) < 2.0
        assert np.linalg.norm(T[:2, 3] - spec.T_world_object[:2, 3]) < 0.03  # it fell, it did not fly
    assert poses[0][1, 3] < 0 < poses[1][1, 3]


def test_nothing_loose_needs_no_simulation() -> None:
    assert settle([_table()], [], max_time=1.0) == []
