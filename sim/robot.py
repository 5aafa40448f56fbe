"""The workcell's robot arm: a Franka Panda, all of its constants in one place.

The URDF and meshes come with the ``pybullet`` wheel (``pybullet_data/franka_panda``,
Apache-2.0, licence file inside the package); ``pybullet_data.getDataPath()``
works without importing pybullet itself.

Frames: the robot base frame (``panda_link0``) IS the world frame (mount pose =
identity).  The tool centre point (TCP) is the ``panda_grasptarget`` link,
between the fingertips, z pointing out of the hand.

Two ways to place the robot:

- :func:`link_poses` is forward kinematics in numpy, straight from the URDF
  joint tree, for renderers that draw visual meshes at link poses;
- :func:`load_panda` loads the articulation into a SAPIEN scene, for
  simulation, IK (:func:`solve_ik`) and driving.
"""

from __future__ import annotations

import functools
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

import numpy as np

from geometry.transforms import matrix_from_rpy, rotation_about_axis, transform_from

ARM_JOINTS = 7
"""Number of arm joints (the two finger joints follow)."""
TCP_LINK = "panda_grasptarget"
"""Name of the TCP link."""
FINGER_LINKS = ("panda_leftfinger", "panda_rightfinger")
"""Finger link names."""
FINGER_OPEN = 0.04
"""Finger joint position when open (m per finger)."""
FINGER_CLOSED = 0.0
"""Finger joint position when closed (m per finger)."""
HOME_QPOS = np.array([0.0, -0.6, 0.0, -2.3, 0.0, 1.75, 0.785, FINGER_OPEN, FINGER_OPEN])
"""Home joint positions (rad for the arm, m for the fingers): hand above the table, clear of the camera view."""
REACH_QPOS = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 1.8, 0.785, FINGER_OPEN, FINGER_OPEN])
"""The arm stretched out over the table, hand down (rad, m): where IK starts for a goal near the edge of its reach."""
T_WORLD_BASE = np.eye(4)
"""Mount pose of the robot base in the world (identity: base frame = world frame)."""
DRIVE_GAINS = (1000.0, 100.0, 100.0)
"""Joint drive stiffness, damping, force limit that track well in SAPIEN."""


def urdf_path() -> str:
    """Absolute path of the Panda URDF shipped by pybullet."""
    import pybullet_data

    path = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
    if not os.path.exists(path):
        raise FileNotFoundError(f"Panda URDF not found at {path}; reinstall with `make setup` (pybullet)")
    return path


@dataclass(frozen=True)
class Joint:
    """One URDF joint: its parent/child links, origin transform and axis."""

    name: str
    kind: str  # revolute | prismatic | fixed
    parent: str
    child: str
    T_parent_joint: np.ndarray  # (4, 4) joint frame in the parent link frame
    axis: np.ndarray  # (3,) unit axis in the joint frame
    lower: float
    upper: float


@dataclass(frozen=True)
class Visual:
    """One visual mesh of a link: file, scale, pose in the link frame, colour."""

    link: str
    mesh_file: str
    scale: tuple[float, float, float]
    T_link_visual: np.ndarray  # (4, 4)
    rgba: tuple[float, float, float, float]


def _origin(elem: ET.Element | None) -> np.ndarray:
    if elem is None:
        return np.eye(4)
    xyz = [float(v) for v in elem.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in elem.get("rpy", "0 0 0").split()]
    # URDF rpy: fixed-axis roll about x, then pitch about y, then yaw about z
    return transform_from(matrix_from_rpy(rpy), xyz)


@functools.lru_cache(maxsize=1)
def parse_urdf() -> tuple[tuple[Joint, ...], tuple[Visual, ...]]:
    """Joints (in tree order from the root) and link visuals of the Panda URDF."""
    path = urdf_path()
    root = ET.parse(path).getroot()
    materials = {
        m.get("name"): tuple(float(v) for v in m.find("color").get("rgba", "1 1 1 1").split())  # type: ignore[union-attr]
        for m in root.iter("material")
        if m.find("color") is not None
    }
    joints: list[Joint] = []
    for j in root.findall("joint"):
        limit = j.find("limit")
        axis = j.find("axis")
        joints.append(
            Joint(
                name=j.get("name", ""),
                kind=j.get("type", "fixed"),
                parent=j.find("parent").get("link", ""),  # type: ignore[union-attr]
                child=j.find("child").get("link", ""),  # type: ignore[union-attr]
                T_parent_joint=_origin(j.find("origin")),
                axis=np.array([float(v) for v in (axis.get("xyz", "1 0 0") if axis is not None else "1 0 0").split()]),
                lower=float(limit.get("lower", 0)) if limit is not None else 0.0,
                upper=float(limit.get("upper", 0)) if limit is not None else 0.0,
            )
        )
    visuals = []
    base = os.path.dirname(path)
    for link in root.findall("link"):
        for v in link.findall("visual"):
            mesh = v.find("geometry/mesh")
            if mesh is None:
                continue
            fname = mesh.get("filename", "").replace("package://", "")
            mat = v.find("material")
            rgba = (1.0, 1.0, 1.0, 1.0)
            if mat is not None:
                col = mat.find("color")
                rgba = (
                    tuple(float(c) for c in col.get("rgba", "1 1 1 1").split())  # type: ignore[assignment]
                    if col is not None
                    else materials.get(mat.get("name"), rgba)
                )
            scale = tuple(float(s) for s in mesh.get("scale", "1 1 1").split())
            visuals.append(
                Visual(link.get("name", ""), os.path.join(base, fname), scale, _origin(v.find("origin")), rgba)  # type: ignore[arg-type]
            )
    # order joints from the root outwards so FK is one pass
    children = {jt.child for jt in joints}
    order: list[Joint] = []
    frontier = [jt.parent for jt in joints if jt.parent not in children][:1]
    while frontier:
        parent = frontier.pop()
        for jt in joints:
            if jt.parent == parent:
                order.append(jt)
                frontier.append(jt.child)
    return tuple(order), tuple(visuals)


def movable_joints() -> list[Joint]:
    """The nine movable joints (7 arm + 2 fingers) in qpos order."""
    joints, _ = parse_urdf()
    return [j for j in joints if j.kind != "fixed"]


def joint_limits() -> np.ndarray:
    """Lower and upper limits of the movable joints, shape (9, 2), rad or m."""
    return np.array([[j.lower, j.upper] for j in movable_joints()])


def link_poses(qpos: np.ndarray, T_world_base: np.ndarray = T_WORLD_BASE) -> dict[str, np.ndarray]:
    """Forward kinematics: T_world_link (4, 4) for every link.

    Parameters
    ----------
    qpos : ndarray, shape (9,)
        Joint positions in :func:`movable_joints` order (rad, m).
    T_world_base : ndarray, shape (4, 4)
        Mount pose of ``panda_link0``.
    """
    q = np.asarray(qpos, dtype=np.float64)
    joints, _ = parse_urdf()
    movable = [j.name for j in joints if j.kind != "fixed"]
    if q.shape != (len(movable),):
        raise ValueError(f"qpos: expected shape ({len(movable)},), got {q.shape}")
    value = dict(zip(movable, q))
    poses = {joints[0].parent: np.asarray(T_world_base, dtype=np.float64)}
    for j in joints:
        motion = np.eye(4)
        if j.kind in ("revolute", "continuous"):
            motion[:3, :3] = rotation_about_axis(j.axis, value[j.name])
        elif j.kind == "prismatic":
            motion[:3, 3] = j.axis * value[j.name]
        poses[j.child] = poses[j.parent] @ j.T_parent_joint @ motion
    return poses


def tcp_pose(qpos: np.ndarray) -> np.ndarray:
    """T_world_tcp (4, 4) for joint positions ``qpos`` (9,)."""
    return link_poses(qpos)[TCP_LINK]


# ----------------------------------------------------------------- SAPIEN side
def load_panda(scene: Any, qpos: np.ndarray = HOME_QPOS, fix_root: bool = True) -> Any:
    """Load the Panda into a SAPIEN scene at T_WORLD_BASE with joint positions ``qpos``.

    Returns the ``sapien.physx.PhysxArticulation``.  Joint drives get
    :data:`DRIVE_GAINS` and targets equal to ``qpos``.
    """
    import sapien

    loader = scene.create_urdf_loader()
    loader.fix_root_link = fix_root
    robot = loader.load(urdf_path())
    robot.set_root_pose(sapien.Pose(T_WORLD_BASE))
    robot.set_qpos(np.asarray(qpos, dtype=np.float32))
    for joint, target in zip(robot.get_active_joints(), qpos):
        joint.set_drive_property(*DRIVE_GAINS)
        joint.set_drive_target(float(target))
    return robot


def find_link(robot: Any, name: str) -> Any:
    """The articulation link called ``name``; KeyError listing the names otherwise."""
    for link in robot.get_links():
        if link.get_name() == name:
            return link
    raise KeyError(f"no link {name!r}; links: {[lk.get_name() for lk in robot.get_links()]}")


def solve_ik(
    robot: Any,
    T_base_tcp: np.ndarray,
    q_init: np.ndarray | None = None,
    model: Any = None,
) -> tuple[np.ndarray, bool]:
    """Joint positions (9,) that put the TCP at ``T_base_tcp`` (4, 4), and success.

    Uses SAPIEN's Pinocchio model (damped least squares); only the 7 arm
    joints move, the fingers keep their ``q_init`` values.  Success means the
    solver converged and the result lies inside the joint limits.
    """
    import sapien

    model = model if model is not None else robot.create_pinocchio_model()
    q0 = np.asarray(robot.get_qpos() if q_init is None else q_init, dtype=np.float64)
    link = find_link(robot, TCP_LINK)
    qpos, ok, _ = model.compute_inverse_kinematics(
        link.get_index(),
        sapien.Pose(np.asarray(T_base_tcp, dtype=np.float64)),
        initial_qpos=q0,
        active_qmask=[1] * ARM_JOINTS + [0] * (len(q0) - ARM_JOINTS),
        eps=1e-5,
        max_iterations=1000,
        dt=0.1,
        damp=1e-6,
    )
    q = np.asarray(qpos, dtype=np.float64)
    lim = joint_limits()
    inside = bool(np.all(q >= lim[:, 0] - 1e-6) and np.all(q <= lim[:, 1] + 1e-6))
    return q, bool(ok) and inside


def ik_seeds(T_base_tcp: np.ndarray, fingers: np.ndarray) -> list[np.ndarray]:
    """Joint positions (9,) for IK to start from when the goal ``T_base_tcp`` (4, 4) is far from the arm:
    home, home turned towards the goal, and the stretched arm (:data:`REACH_QPOS`) turned towards it;
    the fingers at ``fingers`` (2,) m.

    Damped least squares is local: of 300 random top-down poses 0.7-0.9 m from the base it solved 118
    from home and 141 when these seeds were tried as well.
    """
    lim = joint_limits()[0]
    towards = float(np.clip(np.arctan2(T_base_tcp[1, 3], T_base_tcp[0, 3]), lim[0], lim[1]))
    home = np.concatenate([HOME_QPOS[:ARM_JOINTS], fingers])
    turned, reach = home.copy(), np.concatenate([REACH_QPOS[:ARM_JOINTS], fingers])
    turned[0] = reach[0] = towards
    return [home, turned, reach]


def ik_solver() -> Any:
    """IK of a Panda of its own (a SAPIEN scene without objects): ``ik(T_base_tcp, q_init) -> (q, ok)``."""
    from sim.vulkan import configure_vulkan

    configure_vulkan()
    import sapien

    scene = sapien.Scene()
    panda = load_panda(scene)
    model = panda.create_pinocchio_model()

    def ik(T_base_tcp: np.ndarray, q_init: np.ndarray) -> tuple[np.ndarray, bool]:
        return solve_ik(panda, T_base_tcp, q_init, model)

    ik.scene = scene  # type: ignore[attr-defined]  # keeps the articulation alive as long as the solver
    return ik


# ------------------------------------------------------- collision geometry
HAND_LINK = "panda_hand"
"""Name of the hand link (rigidly fixed to the flange ``panda_link8``)."""
FLANGE_LINK = "panda_link8"
"""Name of the flange link, the mounting face of the last arm joint."""


@functools.lru_cache(maxsize=1)
def collision_vertices() -> dict[str, np.ndarray]:
    """Vertices of every link's collision meshes, in that link's frame.

    Returns
    -------
    dict
        Link name -> ndarray, shape (n, 3), metres, link frame.  Links without
        collision geometry are absent.
    """
    import trimesh

    path = urdf_path()
    base = os.path.dirname(path)
    out: dict[str, np.ndarray] = {}
    for link in ET.parse(path).getroot().findall("link"):
        parts = []
        for c in link.findall("collision"):
            mesh = c.find("geometry/mesh")
            if mesh is None:
                continue
            fname = os.path.join(base, mesh.get("filename", "").replace("package://", ""))
            scale = np.array([float(s) for s in mesh.get("scale", "1 1 1").split()])
            loaded: Any = trimesh.load(fname, force="mesh")
            verts = np.asarray(loaded.vertices, dtype=np.float64) * scale
            T = _origin(c.find("origin"))
            parts.append(verts @ T[:3, :3].T + T[:3, 3])
        if parts:
            out[link.get("name", "")] = np.concatenate(parts)
    return out


def collision_points(qpos: np.ndarray, T_world_base: np.ndarray = T_WORLD_BASE) -> dict[str, np.ndarray]:
    """Collision-mesh vertices of every link posed at ``qpos`` (9,): link name -> (n, 3), world frame, m.

    A vertex sampling of the URDF's collision meshes, good for clearance
    checks against planes and boxes (table, a carried plate) with a margin of
    a few millimetres; it is not an exact mesh-mesh distance.
    """
    poses = link_poses(qpos, T_world_base)
    return {name: verts @ poses[name][:3, :3].T + poses[name][:3, 3] for name, verts in collision_vertices().items()}


def place_on_link(actor: Any, robot: Any, link_name: str, T_link_actor: np.ndarray) -> np.ndarray:
    """Move a (kinematic) SAPIEN actor so that it rides rigidly on a link.

    ``T_world_actor = T_world_link @ T_link_actor``.

    Call after every ``robot.set_qpos``; returns T_world_actor (4, 4).
    """
    import sapien

    T_world_link = find_link(robot, link_name).entity_pose.to_transformation_matrix()
    T = np.asarray(T_world_link, dtype=np.float64) @ np.asarray(T_link_actor, dtype=np.float64)
    actor.set_pose(sapien.Pose(T))
    return T
