"""The live simulated workcell (the demo's and the recorder's): physics, rendering, the robot and its camera.

A :class:`World` is built from a :class:`sim.records.SceneSpec` (the same
scene descriptions the dataset is made of, so the detector sees the kind of
images it was trained on) and adds what a dataset does not need: PhysX bodies
for every object, the Panda as a driven articulation with a working gripper,
and the fixed workstation camera with the depth-sensor noise model.

Simplification: a rail's collision shape is its solid profile, so the peg of
a clamp in a rail hole carries no collision shape (the clamp rests on the rail
top and lifts straight out); every other contact is simulated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geometry.transforms import invert_transform, transform_points
from sim import assets, robot
from sim import workcell as wc
from sim.depth_noise import apply_depth_noise
from sim.records import ObjectSpec, SceneSpec
from sim.render_sapien import (
    MaterialCache,
    add_camera,
    add_lighting,
    read_depth,
    read_rgb,
    render_body,
    set_camera_view,
)
from sim.vulkan import configure_vulkan

TIMESTEP = 1.0 / 240.0
"""Physics step (s)."""
FRICTION = 1.2
"""Static and dynamic friction of fingers, clamps and surfaces."""
STATIC_SHAPES = ("table", "rail", "bin")
"""Shapes of the workcell's fixed parts; every other object is a loose rigid body."""
UNBOUNDED_DEPENETRATION = 1e32
"""PhysX's default for how fast an object is pushed out of another (m/s): no bound."""
TRACE_HZ = 20.0
"""Rate at which the executed TCP path is recorded (Hz)."""


@dataclass(frozen=True)
class Capture:
    """One picture of the workstation camera."""

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, m, with sensor noise; 0 = no reading
    K: np.ndarray  # (3, 3)
    T_world_camera: np.ndarray  # (4, 4) the true camera pose (the demo estimates its own)


class World:
    """Physics + rendering of one workstation scene with the Panda and the workstation camera."""

    def __init__(self, spec: SceneSpec, camera: wc.CameraModel, depth_noise: str = "kinect", seed: int = 0) -> None:
        configure_vulkan()
        import sapien

        self.spec = spec
        self.model = camera
        self.depth_noise = depth_noise
        self.rng = np.random.default_rng([seed, 99])
        self.scene = sapien.Scene()
        self.scene.set_timestep(TIMESTEP)
        self.material = sapien.physx.PhysxMaterial(FRICTION, FRICTION, 0.0)
        self.materials = MaterialCache()
        add_lighting(self.scene, spec.lighting, shadows=True)
        self.bodies: dict[str, Any] = {}
        for obj in spec.objects:
            self.bodies[obj.name] = self._add(obj)
        self.loose = {obj.name for obj in spec.objects if obj.shape not in STATIC_SHAPES}  # what physics moves
        self.robot = robot.load_panda(self.scene, robot.HOME_QPOS)
        for link in self.robot.get_links():
            link.disable_gravity = True
            for shape in link.get_collision_shapes():
                shape.set_physical_material(self.material)
        self.joints = self.robot.get_active_joints()
        self.ik_model = self.robot.create_pinocchio_model()
        self.camera = add_camera(self.scene, "workstation", camera, wc.workstation_camera_pose())
        self.wrist = add_camera(self.scene, "wrist", wc.WRIST_CAMERA, self.wrist_camera_pose())
        self.time = 0.0
        self._steps = 0
        self.trace: list[tuple[float, np.ndarray]] = []  # (sim time s, TCP position (3,) m) at TRACE_HZ
        self.settle(0.5)

    # ------------------------------------------------------------- building
    def _add(self, obj: ObjectSpec) -> Any:
        import sapien

        dynamic = obj.shape not in STATIC_SHAPES
        body = sapien.physx.PhysxRigidDynamicComponent() if dynamic else sapien.physx.PhysxRigidStaticComponent()
        parts = assets.collision_parts(obj.shape, obj.size)
        if obj.category == "clamp_on_rail":
            parts = parts[:-1]  # the peg sits in a hole the rail's solid collision profile lacks
        for part in parts:
            shape = sapien.physx.PhysxCollisionShapeConvexMesh(
                np.asarray(part.vertices, np.float32), np.ones(3, np.float32), self.material
            )
            shape.set_density(1200.0)
            body.attach(shape)
        entity = sapien.Entity()
        entity.set_name(obj.name)
        entity.add_component(render_body(obj, self.materials))
        entity.add_component(body)
        entity.set_pose(sapien.Pose(np.asarray(obj.T_world_object, np.float64)))
        self.scene.add_entity(entity)
        return body

    # -------------------------------------------------------------- sensing
    def capture(self) -> Capture:
        """A picture from the workstation camera, depth with the sensor-noise model."""
        self.scene.update_render()
        self.camera.take_picture()
        depth = apply_depth_noise(read_depth(self.camera), self.depth_noise, self.rng)
        return Capture(read_rgb(self.camera), depth, self.model.K(), wc.workstation_camera_pose())

    def wrist_camera_pose(self) -> np.ndarray:
        """True T_world_camera (4, 4) of the camera on the hand, OpenCV frame."""
        return self.tcp_pose() @ wc.tcp_from_wrist_camera()

    def capture_wrist(self) -> Capture:
        """A picture from the camera on the hand (it moves with the TCP), depth with the sensor-noise model."""
        model, T = wc.WRIST_CAMERA, self.wrist_camera_pose()
        set_camera_view(self.wrist, model.K(), T, model.near, model.far)
        self.scene.update_render()
        self.wrist.take_picture()
        depth = apply_depth_noise(read_depth(self.wrist), self.depth_noise, self.rng)
        return Capture(read_rgb(self.wrist), depth, model.K(), T)

    def visibility(self) -> dict[str, float]:
        """Each clamp's visible fraction in the workstation camera now (visible / unoccluded pixels), from the
        rendered segmentation (ground truth, for the report only)."""
        from dataclasses import replace

        from sim.masks import amodal_mask
        from sim.records import View
        from sim.render_sapien import read_entity_ids

        self.scene.update_render()
        self.camera.take_picture()
        ids = read_entity_ids(self.camera)
        view = View(self.model.K(), wc.workstation_camera_pose(), self.model.width, self.model.height, "workstation")
        out = {}
        for obj in self.spec.objects:
            if obj.shape != "clamp":
                continue
            amodal = amodal_mask(replace(obj, T_world_object=self.pose_of(obj.name)), view)
            visible = ids == self.bodies[obj.name].entity.per_scene_id
            out[obj.name] = round(float((visible & amodal).sum()) / max(int(amodal.sum()), 1), 3)
        return out

    def pose_of(self, name: str) -> np.ndarray:
        """True T_world_object (4, 4) of an object right now."""
        return self.bodies[name].entity.pose.to_transformation_matrix().astype(np.float64)

    def clamp_names(self) -> list[str]:
        """Names of every clamp in the scene."""
        return [o.name for o in self.spec.objects if o.shape == "clamp"]

    def clamp_poses(self) -> dict[str, np.ndarray]:
        """True T_world_clamp (4, 4) of every clamp right now, by name."""
        return {n: self.pose_of(n) for n in self.clamp_names()}

    def on_table(self) -> list[str]:
        """Clamps still in play: on the table top (or held above it), not in the bin, not fallen off."""
        out = []
        for name in self.clamp_names():
            x, y, z = self.pose_of(name)[:3, 3]
            on = wc.TABLE_X[0] < x < wc.TABLE_X[1] and wc.TABLE_Y[0] < y < wc.TABLE_Y[1] and z > wc.TABLE_TOP_Z - 0.01
            if on and not self.in_bin(name):
                out.append(name)
        return out

    def _in_bin_frame(self, p_world: np.ndarray) -> tuple[tuple[float, ...], np.ndarray] | None:
        """The bin's size (sx, sy, sz, wall) and a point (3,) in the bin's current frame; None without a bin."""
        bin_spec = next((o for o in self.spec.objects if o.shape == "bin"), None)
        if bin_spec is None:
            return None
        return tuple(bin_spec.size), transform_points(invert_transform(self.pose_of("bin")), p_world)

    def over_bin(self, p_world: np.ndarray, margin: float = 0.0) -> bool:
        """True when a point (3,) lies above or in the bin's outer footprint grown by ``margin`` (m), at any height."""
        found = self._in_bin_frame(p_world)
        if found is None:
            return False
        (sx, sy, _, _), p = found
        return bool(abs(p[0]) < sx / 2 + margin and abs(p[1]) < sy / 2 + margin)

    def in_bin(self, name: str) -> bool:
        """True when the object's origin lies inside the bin's inner volume."""
        found = self._in_bin_frame(self.pose_of(name)[:3, 3])
        if found is None:
            return False
        (sx, sy, sz, wall), p = found
        return bool(abs(p[0]) < sx / 2 - wall and abs(p[1]) < sy / 2 - wall and -0.005 < p[2] < sz)

    # -------------------------------------------------------------- acting
    def step(self, n: int = 1) -> None:
        """Advance physics by ``n`` steps, recording the TCP path at :data:`TRACE_HZ`."""
        every = int(round(1.0 / (TRACE_HZ * TIMESTEP)))
        for _ in range(n):
            self.scene.step()
            self._steps += 1
            if self._steps % every == 0:
                self.trace.append((self._steps * TIMESTEP, self.tcp_pose()[:3, 3]))
        self.time = self._steps * TIMESTEP

    def settle(self, seconds: float) -> None:
        """Let physics run for ``seconds`` with the current drive targets."""
        self.step(int(round(seconds / TIMESTEP)))

    def qpos(self) -> np.ndarray:
        """Joint positions (9,) now."""
        return np.asarray(self.robot.get_qpos(), dtype=np.float64)

    def tcp_pose(self) -> np.ndarray:
        """T_world_tcp (4, 4) measured now."""
        return robot.find_link(self.robot, robot.TCP_LINK).entity_pose.to_transformation_matrix().astype(np.float64)

    def set_arm_targets(self, q: np.ndarray) -> None:
        """Drive targets of the 7 arm joints (rad)."""
        for joint, v in zip(self.joints[: robot.ARM_JOINTS], q[: robot.ARM_JOINTS]):
            joint.set_drive_target(float(v))

    def limit_depenetration(self, speed: float | None) -> None:
        """Cap how fast PhysX pushes each loose object out of another (m/s), or lift the cap (None).

        Unbounded, a clamp let go while wedged between the opening fingers and the clamps already in the
        bin was flung metres away; capped while the hand closes on a clamp, the fingers sink into it and
        grasps slip.  So the cap holds only while the hand lets go.
        """
        v = UNBOUNDED_DEPENETRATION if speed is None else float(speed)
        for name in self.loose:
            self.bodies[name].set_max_depenetration_velocity(v)

    def set_gripper(self, opening: float) -> None:
        """Drive target of both fingers (m per finger, 0 closed .. 0.04 open)."""
        for joint in self.joints[robot.ARM_JOINTS :]:
            joint.set_drive_target(float(opening))

    def follow(self, joint_path: np.ndarray, times: np.ndarray) -> None:
        """Track a joint-space path (n, 7 or 9) reaching sample i at ``times[i]`` s, interpolating per step."""
        path = np.asarray(joint_path, dtype=np.float64)[:, : robot.ARM_JOINTS]
        t = np.asarray(times, dtype=np.float64)
        steps = np.arange(0.0, t[-1] + TIMESTEP / 2, TIMESTEP)
        targets = np.stack([np.interp(steps, t, path[:, j]) for j in range(path.shape[1])], axis=1)
        for q in targets:
            self.set_arm_targets(q)
            self.step()

    def solve_ik(self, T_world_tcp: np.ndarray, q_init: np.ndarray) -> tuple[np.ndarray, bool]:
        """IK for a TCP pose (the base frame is the world frame)."""
        return robot.solve_ik(self.robot, T_world_tcp, q_init, self.ik_model)
