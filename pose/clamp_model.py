"""The clamp as the pose fit sees it: surface samples, a nearest-neighbour index and its resting poses.

Built from ``sim.assets.mesh_for("clamp", ())`` (object frame: origin at the
centre of the base block's bottom face, x towards the taller lever block, z up,
peg below the origin).  A *resting pose* is a rotation ``R_s`` (3, 3) and a
height ``z_s`` (m) such that the clamp at ``[R_s, (0, 0, z_s)]`` touches the
plane ``z = 0`` from above: the upright pose with its peg in a rail hole
(``R_s = I``, ``z_s = 0`` on the rail top) and the statically stable poses on a
flat table from ``trimesh.poses.compute_stable_poses`` (the loose clamps PhysX
settles in the dataset come to rest in exactly these).
"""

from __future__ import annotations

import contextlib
import functools
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from common.types import BoolArray, FloatArray, IntArray
from sim.assets import mesh_for


@dataclass(frozen=True)
class RestingPose:
    """A way the clamp can rest on a plane: rotation ``R`` (3, 3), origin height ``z`` (m), prior probability."""

    name: str
    R: FloatArray
    z: float
    probability: float
    in_hole: bool = False  # upright with the peg in a rail hole (its bottom face on the rail top)


SUBSET_TREES = 256
"""Visible-subset k-d trees a :class:`ClampModel` keeps (least recently used dropped)."""


@dataclass(frozen=True)
class ClampModel:
    """Surface samples (object frame) with outward normals, their k-d tree, and the resting poses."""

    points: FloatArray  # (m, 3) m
    normals: FloatArray  # (m, 3) unit
    tree: cKDTree
    resting: tuple[RestingPose, ...]
    vertices: FloatArray  # (v, 3) mesh vertices, m
    normal_offsets: FloatArray = field(init=False, repr=False, compare=False)  # (m,) n_i . x_i, m
    # k-d trees over visible subsets, by visibility mask (ICP meets the same mask again once it settles)
    _subset_trees: OrderedDict[bytes, tuple[cKDTree, IntArray]] = field(
        default_factory=OrderedDict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "normal_offsets", np.einsum("ij,ij->i", self.normals, self.points))

    def subset_tree(self, visible: BoolArray) -> tuple[cKDTree, IntArray]:
        """A k-d tree over the samples where ``visible`` (m,) is True and their indices; all when fewer than 3.

        Built on first use and kept for the last :data:`SUBSET_TREES` masks.
        """
        sel = np.flatnonzero(visible)
        if len(sel) < 3:
            return self.tree, np.arange(len(self.points))
        key = np.packbits(visible).tobytes()
        trees = self._subset_trees
        hit = trees.get(key)
        if hit is not None:
            # each OrderedDict call is atomic; another thread may have dropped the key in between
            with contextlib.suppress(KeyError):
                trees.move_to_end(key)
            return hit
        # an unbalanced tree with big leaves builds faster; the nearest neighbour is the same
        entry = (cKDTree(self.points[sel], leafsize=32, balanced_tree=False, compact_nodes=False), sel)
        trees[key] = entry
        with contextlib.suppress(KeyError):
            while len(trees) > SUBSET_TREES:
                trees.popitem(last=False)
        return entry

    def footprint_axis(self, pose: RestingPose) -> float:
        """Angle (rad) of the principal axis of the resting clamp's top view, in [0, pi)."""
        xy = (self.points @ pose.R.T)[:, :2]
        return principal_angle(xy)


def principal_angle(xy: FloatArray) -> float:
    """Angle (rad) in [0, pi) of the direction of largest spread of 2-D points (n, 2) (PCA)."""
    d = xy - xy.mean(axis=0)
    cov = d.T @ d / max(len(d), 1)
    w, v = np.linalg.eigh(cov)
    a = v[:, int(np.argmax(w))]
    return float(np.arctan2(a[1], a[0]) % np.pi)


def _name(R: FloatArray) -> str:
    """Which object axes point down, e.g. ``down-y`` or ``down+x-z``, for reports."""
    down = R.T @ np.array([0.0, 0.0, -1.0])
    parts = [f"{'+' if v > 0 else '-'}{ax}" for ax, v in zip("xyz", down) if abs(v) > 0.3]
    return "down" + "".join(parts)


@functools.lru_cache(maxsize=4)
def clamp_model(n_points: int = 3000, seed: int = 0, min_probability: float = 0.02) -> ClampModel:
    """The clamp model with ``n_points`` seeded surface samples and the resting poses above ``min_probability``."""
    mesh: trimesh.Trimesh = mesh_for("clamp", ())
    pts, faces = trimesh.sample.sample_surface_even(mesh, n_points, seed=seed)
    normals = mesh.face_normals[faces]
    transforms, probs = trimesh.poses.compute_stable_poses(mesh)
    # trimesh orders the poses with an unstable np.argsort: the clamp's mirror-image sides have equal
    # probabilities, and numpy's SIMD sorts (AVX-512, AVX2, baseline) leave such ties in different orders,
    # so the list (and the names) differed between CPUs.  Ties (to 1e-9) go by the down direction instead.
    rotations = [np.asarray(T[:3, :3], dtype=np.float64) for T in transforms]
    order = sorted(
        range(len(rotations)),
        key=lambda i: (-round(float(probs[i]), 9), *np.round(rotations[i].T @ [0.0, 0.0, -1.0], 6).tolist()),
    )
    resting = [RestingPose("upright_in_hole", np.eye(3), 0.0, 1.0, in_hole=True)]
    for i in order:
        R, p = rotations[i], float(probs[i])
        if p < min_probability:
            continue
        # keep the origin above (0, 0): only the rotation and the height matter, yaw is searched
        z = float(-(np.asarray(mesh.vertices) @ R.T)[:, 2].min())
        resting.append(RestingPose(f"table{len(resting)}_{_name(R)}", R, z, p))
    points = np.asarray(pts, dtype=np.float64)
    unit = np.asarray(normals, dtype=np.float64)
    return ClampModel(
        points,
        unit,
        cKDTree(points),
        tuple(resting),
        np.asarray(mesh.vertices, dtype=np.float64),
    )
