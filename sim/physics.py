"""Let loose objects come to rest on the workcell with PhysX (no renderer needed)."""

from __future__ import annotations

import numpy as np

from sim.assets import collision_parts
from sim.records import ObjectSpec

TIMESTEP = 1.0 / 240.0
"""Physics step (s)."""
DENSITY = 1200.0
"""Density of every loose object (kg/m^3, about that of plastic)."""


def settle(fixed: list[ObjectSpec], loose: list[ObjectSpec], max_time: float) -> list[np.ndarray]:
    """Drop ``loose`` objects onto the ``fixed`` ones and return their resting poses.

    Parameters
    ----------
    fixed : list of ObjectSpec
        Static colliders (table, rails, bin, clamps in holes).
    loose : list of ObjectSpec
        Dynamic objects at their (collision-free) spawn poses.
    max_time : float
        Longest simulated time (s); stops earlier once every body sleeps.

    Returns
    -------
    poses : list of ndarray, shape (4, 4)
        T_world_object of each loose object at rest, in input order.
    """
    if not loose:
        return []
    import sapien

    scene = sapien.Scene([sapien.physx.PhysxCpuSystem()])
    scene.set_timestep(TIMESTEP)
    material = sapien.physx.PhysxMaterial(0.7, 0.6, 0.05)

    def add(obj: ObjectSpec, dynamic: bool) -> sapien.physx.PhysxRigidBaseComponent:
        body = sapien.physx.PhysxRigidDynamicComponent() if dynamic else sapien.physx.PhysxRigidStaticComponent()
        for part in collision_parts(obj.shape, obj.size):
            shape = sapien.physx.PhysxCollisionShapeConvexMesh(
                np.asarray(part.vertices, np.float32), np.ones(3, np.float32), material
            )
            shape.set_density(DENSITY)
            body.attach(shape)
        entity = sapien.Entity()
        entity.add_component(body)
        entity.set_pose(sapien.Pose(np.asarray(obj.T_world_object, np.float64)))
        scene.add_entity(entity)
        return body

    for obj in fixed:
        add(obj, dynamic=False)
    bodies = [add(obj, dynamic=True) for obj in loose]
    for step in range(int(max_time / TIMESTEP)):
        scene.step()
        if step % 24 == 23 and all(b.is_sleeping for b in bodies):  # type: ignore[attr-defined]
            break
    return [b.entity.pose.to_transformation_matrix().astype(np.float64) for b in bodies]
