"""Clearance of a planned arm motion from what the robot knows is around it.

The robot knows its workcell (the table top, the rails and the bin, as boxes,
:func:`workcell_boxes`) and sees the rest: every depth point above the table
and rails that does not belong to the clamp it is about to grasp is an
obstacle (:func:`obstacle_points`): the other clamps, the distractors.  Points
on the workcell's own parts (a bin wall) are left to their boxes, which are
exact, while their depth points scatter with the sensor's noise.  A motion is
clear when every sampled configuration keeps the arm's lower links
(:data:`CHECKED_LINKS`, their collision-mesh vertices) at least a margin from
both (:func:`first_collision`); the fingers get a smaller margin than the hand,
since they must come within a few millimetres of the table to grasp.

This is a conservative check for planning, not a physics query: the mesh
vertices stand for the links' surfaces and the depth points for the objects'
visible surfaces.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from common.types import FloatArray
from geometry.camera import depth_to_points
from geometry.transforms import invert_transform, transform_points
from sim import assets, robot
from sim import workcell as wc

CHECKED_LINKS = ("panda_link5", "panda_link6", "panda_link7", "panda_hand", *robot.FINGER_LINKS)
"""The links that come near the table; the upper arm stays well above everything on it."""
FINGER_MARGIN = 0.0
"""Clearance the fingers keep from the table, the rails and the bin (m): none, since a grasp brings them
within 1-4 mm of the surface the clamp rests on."""
HAND_MARGIN = 0.008
"""Clearance every other checked link keeps (m)."""
POINT_MARGIN = 0.003
"""Clearance the fingers keep from the depth points of other objects (m)."""
MIN_OBSTACLE_HEIGHT = 0.008
"""Depth points less than this above the table or a rail are taken for the surface (m): the sensor's noise
reaches a few millimetres at the far end of the table, and every clamp stands at least 18 mm tall."""
TARGET_GROW = 0.006
"""Depth points within this distance of the target clamp's box belong to the target (m): pose error."""
KNOWN_GROW = 0.012
"""Depth points within this distance of a workcell box (the bin) are that box's (m): the sensor's noise at the
far end of the table reaches several millimetres, and the box itself is checked with the full margin."""
MAX_OBSTACLE_HEIGHT = 0.20
"""Nothing on the table stands higher than this (m); configurations whose checked links are all above it
are clear without a look."""


@dataclass(frozen=True)
class Box:
    """An oriented box: its frame T_base_box (4, 4) at the centre and its half sizes (3,) (m)."""

    T: FloatArray
    half: FloatArray


def box_distance(points: FloatArray, box: Box) -> FloatArray:
    """Signed distance (n,) of points (n, 3) to the box surface (m); negative inside."""
    local = transform_points(invert_transform(box.T), points)
    q = np.abs(local) - box.half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return outside + np.minimum(np.max(q, axis=1), 0.0)


def boxes_of_parts(shape: str, size: tuple[float, ...], T_base_object: FloatArray) -> list[Box]:
    """The boxes of an object's convex collision parts (each part's axis-aligned bounds in the object frame)."""
    out = []
    for part in assets.collision_parts(shape, size):
        lo, hi = np.asarray(part.bounds[0]), np.asarray(part.bounds[1])
        centre = np.eye(4)
        centre[:3, 3] = (lo + hi) / 2
        out.append(Box(T_base_object @ centre, (hi - lo) / 2))
    return out


def workcell_boxes(T_base_bin: FloatArray | None) -> list[Box]:
    """Table top, rails and (where there is one) the bin, as boxes in the base frame."""
    table = np.eye(4)
    table[:3, 3] = [(wc.TABLE_X[0] + wc.TABLE_X[1]) / 2, 0.0, wc.TABLE_TOP_Z - 0.05]
    boxes = [Box(table, np.array([(wc.TABLE_X[1] - wc.TABLE_X[0]) / 2, wc.TABLE_Y[1], 0.05]))]
    for x in wc.RAIL_X:
        rail = np.eye(4)
        rail[:3, 3] = [x, (wc.RAIL_Y[0] + wc.RAIL_Y[1]) / 2, wc.TABLE_TOP_Z]
        boxes += boxes_of_parts("rail", (wc.RAIL_Y[1] - wc.RAIL_Y[0], wc.RAIL_WIDTH, wc.RAIL_HEIGHT), rail)
    if T_base_bin is not None:
        boxes += bin_boxes(T_base_bin)
    return boxes


def bin_boxes(T_base_bin: FloatArray) -> list[Box]:
    """The bin's floor and walls, as boxes in the base frame."""
    return boxes_of_parts("bin", (*wc.BIN_SIZE, wc.BIN_WALL), T_base_bin)


def clamp_box(T_base_clamp: FloatArray, grow: float = 0.0) -> Box:
    """The clamp's bounding box (peg and lever included) at its pose, grown by ``grow`` on every side (m)."""
    mesh = assets.mesh_for("clamp", ())
    lo, hi = np.asarray(mesh.bounds[0]), np.asarray(mesh.bounds[1])
    centre = np.eye(4)
    centre[:3, 3] = (lo + hi) / 2
    return Box(T_base_clamp @ centre, (hi - lo) / 2 + grow)


def obstacle_points(
    depth: FloatArray,
    K: FloatArray,
    T_base_camera: FloatArray,
    target: FloatArray,
    step: int = 2,
    known: Sequence[Box] = (),
) -> FloatArray:
    """Depth points (n, 3) in the base frame standing on the table or the rails, except the target clamp's
    and those of the ``known`` workcell boxes.

    ``target`` is the estimated T_base_clamp (4, 4) of the clamp about to be grasped; points in its
    box grown by :data:`TARGET_GROW` are its own, points within :data:`KNOWN_GROW` of a ``known`` box
    are that box's.  Every ``step``-th pixel in each direction is used.
    """
    from pose.support import known_support_height

    sub = np.zeros_like(depth)
    sub[::step, ::step] = depth[::step, ::step]
    pts, _ = depth_to_points(sub, K)
    pts = transform_points(T_base_camera, pts)
    on_table = (
        (pts[:, 0] > wc.TABLE_X[0])
        & (pts[:, 0] < wc.TABLE_X[1])
        & (pts[:, 1] > wc.TABLE_Y[0])
        & (pts[:, 1] < wc.TABLE_Y[1])
    )
    pts = pts[on_table]
    height = pts[:, 2] - known_support_height(pts[:, :2], 0.003)
    pts = pts[(height > MIN_OBSTACLE_HEIGHT) & (height < MAX_OBSTACLE_HEIGHT)]
    pts = pts[box_distance(pts, clamp_box(target)) > TARGET_GROW]
    for box in known:
        pts = pts[box_distance(pts, box) > KNOWN_GROW]
    return pts


@functools.lru_cache(maxsize=1)
def _link_vertices() -> dict[str, FloatArray]:
    """The checked links' collision vertices in their own frames, thinned to at most 400 each."""
    out = {}
    for name in CHECKED_LINKS:
        v = robot.collision_vertices()[name]
        out[name] = v[:: max(1, len(v) // 400)]
    return out


def link_points(q: FloatArray) -> dict[str, FloatArray]:
    """The checked links' vertices (n, 3) in the base frame at joint positions ``q`` (9,)."""
    poses = robot.link_poses(q)
    return {n: v @ poses[n][:3, :3].T + poses[n][:3, 3] for n, v in _link_vertices().items()}


@dataclass
class Scene:
    """What a motion must keep clear of: workcell boxes and a KD-tree of obstacle points."""

    boxes: list[Box]
    points: FloatArray  # (n, 3) m, base frame

    def __post_init__(self) -> None:
        self.tree = cKDTree(self.points) if len(self.points) else None
        self._centres = np.array([b.T[:3, 3] for b in self.boxes]).reshape(-1, 3)
        self._rotations = np.array([b.T[:3, :3] for b in self.boxes]).reshape(-1, 3, 3)
        self._half = np.array([b.half for b in self.boxes]).reshape(-1, 3)
        # nothing above the highest box top can touch a box
        reach = np.einsum("bj,bj->b", np.abs(self._rotations[:, 2, :]), self._half)
        self._top = float(np.max(self._centres[:, 2] + reach)) if self.boxes else -np.inf

    def collides(self, q: FloatArray, carried: Box | None = None) -> str:
        """What the arm at ``q`` (9,) touches ("" when clear); ``carried`` is a box riding on the TCP (its
        frame given in the TCP frame)."""
        parts = link_points(q)
        held = None
        if carried is not None:
            held = Box(robot.link_poses(q)[robot.TCP_LINK] @ carried.T, carried.half)
            parts["carried"] = transform_points(held.T, surface_grid(held.half))
        names = list(parts)
        pts = np.concatenate([parts[n] for n in names])
        owner = np.repeat(np.arange(len(names)), [len(parts[n]) for n in names])
        if pts[:, 2].min() > MAX_OBSTACLE_HEIGHT:
            return ""
        fingerish = np.array([n in robot.FINGER_LINKS or n == "carried" for n in names])[owner]
        hit = self._box_hits(pts, np.where(fingerish, FINGER_MARGIN, HAND_MARGIN))
        if hit is not None:
            return f"{names[owner[hit[1]]]} touches workcell part {hit[0]}"
        if self.tree is not None:
            d, _ = self.tree.query(pts, distance_upper_bound=HAND_MARGIN)
            touching = np.flatnonzero(d < np.where(fingerish, POINT_MARGIN, HAND_MARGIN))
            if len(touching):
                return f"{names[owner[touching[0]]]} touches an object on the table"
        if held is not None and self.tree is not None:
            near = self.tree.query_ball_point(held.T[:3, 3], float(np.linalg.norm(held.half)) + POINT_MARGIN)
            if near and np.any(box_distance(self.points[near], held) < POINT_MARGIN):
                return "carried touches an object on the table"
        return ""

    def _box_hits(self, pts: FloatArray, margin: FloatArray) -> tuple[int, int] | None:
        """(box, point) of the first point (n, 3) closer than its ``margin`` (n,) to a box, or None.

        Every box at once: ``local = R^T (p - c)``, distance as in :func:`box_distance`.
        """
        low = np.flatnonzero(pts[:, 2] < self._top + HAND_MARGIN)
        if not len(low) or not self.boxes:
            return None
        local = np.einsum("bni,bij->bnj", pts[None, low] - self._centres[:, None], self._rotations)
        excess = np.abs(local) - self._half[:, None]
        dist = np.linalg.norm(np.maximum(excess, 0.0), axis=2) + np.minimum(excess.max(axis=2), 0.0)
        box, point = np.nonzero(dist < margin[None, low])
        if not len(box):
            return None
        first = int(np.argmin(point))
        return int(box[first]), int(low[point[first]])


def surface_grid(half: FloatArray, n: int = 3) -> FloatArray:
    """Points (m, 3) on the surface of a box centred at the origin with half sizes ``half`` (3,): an
    ``n``-per-edge grid of each face (corners, edge and face centres for n = 3)."""
    g = np.linspace(-1.0, 1.0, n)
    cube = np.array([[a, b, c] for a in g for b in g for c in g])
    return cube[np.max(np.abs(cube), axis=1) == 1.0] * half


def first_collision(scene: Scene, joints: FloatArray, every: int = 2, carried: Box | None = None) -> str:
    """The first sampled configuration of a joint path (n, 9) that is not clear, as a message ("" when clear)."""
    idx = list(range(0, len(joints), every))
    if idx[-1] != len(joints) - 1:
        idx.append(len(joints) - 1)
    for i in idx:
        what = scene.collides(joints[i], carried)
        if what:
            return f"{what} at sample {i} of {len(joints)}"
    return ""
