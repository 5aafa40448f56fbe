"""The seeded scene sampler: random workstation tables, settled by PhysX, as :class:`sim.records.SceneSpec`.

:func:`sample_scene` draws the workcell's jittered materials, clamps on and off
the rails, distractors, the bin (on the right or the left of the object zone),
lights, camera views and the robot's joints, from a generator of its own per
``(seed, scene_id)``, and lets PhysX settle the loose objects.  The dataset
generator, calibration captures, the demo, its benchmark and the recorder all
draw their tables here.  Frames: world = robot base, z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely.geometry as sg

from geometry.camera import look_at
from geometry.quaternions import matrix_from_quaternion
from geometry.transforms import rotation_about_axis, rotation_about_z, transform_from
from sim import robot
from sim import workcell as wc
from sim.assets import TEXTURE_VARIANTS, mesh_for
from sim.physics import settle
from sim.records import Lighting, Material, ObjectSpec, SceneSpec, View
from sim.workcell import CameraModel


@dataclass(frozen=True)
class SceneConfig:
    """What a sampled scene contains."""

    min_clamps: int = 1  # clamps per scene, at least
    max_clamps: int = 8  # clamps per scene, at most
    p_on_rail: float = 0.5  # probability that a clamp sits in a rail hole
    min_distractors: int = 1  # unlabelled distractor objects per scene, at least
    max_distractors: int = 6  # ... at most
    p_bin: float = 0.9  # probability that the bin is on the table
    robot_jitter: float = 0.25  # std of the robot's joint offsets from home, rad
    settle_time: float = 1.5  # longest simulated settling time for loose objects, s


@dataclass(frozen=True)
class ViewConfig:
    """How camera views are sampled around the point of interest (mean clamp position)."""

    camera: CameraModel = field(default_factory=CameraModel)
    include_workstation: bool = True  # view 0 of every scene is the fixed workstation camera
    elevation_deg: tuple[float, float] = (25.0, 75.0)  # above the table plane
    azimuth_deg: tuple[float, float] = (-150.0, 150.0)  # about world z, 0 = looking from +x back at the robot
    radius: tuple[float, float] = (0.7, 1.4)  # camera distance to the point of interest, m
    target_jitter: float = 0.08  # std of the look-at point around the point of interest, m
    roll_deg: float = 5.0  # std of the camera roll about its optical axis, degrees


def scene_rng(seed: int, scene_id: int) -> np.random.Generator:
    """The scene's own generator: the same scene whatever worker builds it."""
    return np.random.default_rng([seed, scene_id])


# --------------------------------------------------------------- the workcell
def workcell_objects(rng: np.random.Generator) -> list[ObjectSpec]:
    """Table and rails with jittered textures and materials."""
    tint = rng.uniform(0.85, 1.1, 3)
    table = ObjectSpec(
        name="table",
        shape="table",
        size=(wc.TABLE_X[1] - wc.TABLE_X[0], wc.TABLE_Y[1] - wc.TABLE_Y[0], wc.TABLE_THICKNESS),
        T_world_object=transform_from(
            rotation_about_z(rng.choice([0.0, np.pi])),
            [(wc.TABLE_X[0] + wc.TABLE_X[1]) / 2, (wc.TABLE_Y[0] + wc.TABLE_Y[1]) / 2, wc.TABLE_TOP_Z],
        ),
        material=Material(
            rgba=(*np.clip(tint, 0, 1), 1.0),
            roughness=float(rng.uniform(0.45, 0.8)),
            texture=f"wood_{int(rng.integers(TEXTURE_VARIANTS))}",
            uv_scale=float(rng.uniform(0.5, 0.9)),
        ),
    )
    metal = Material(
        rgba=(*(rng.uniform(0.75, 0.95) * np.ones(3)), 1.0),
        roughness=float(rng.uniform(0.25, 0.5)),
        metallic=float(rng.uniform(0.6, 1.0)),
        texture="metal",
        uv_scale=0.25,
    )
    rails = [
        ObjectSpec(
            name=f"rail_{i}",
            shape="rail",
            size=(wc.RAIL_Y[1] - wc.RAIL_Y[0], wc.RAIL_WIDTH, wc.RAIL_HEIGHT),
            T_world_object=transform_from(np.eye(3), [x, (wc.RAIL_Y[0] + wc.RAIL_Y[1]) / 2, wc.TABLE_TOP_Z]),
            material=metal,
        )
        for i, x in enumerate(wc.RAIL_X)
    ]
    return [table, *rails]


def rail_strips(margin: float) -> list[sg.Polygon]:
    """Footprints of the rails on the table, grown by ``margin`` (m)."""
    return [
        sg.box(
            x - wc.RAIL_WIDTH / 2 - margin, wc.RAIL_Y[0] - margin, x + wc.RAIL_WIDTH / 2 + margin, wc.RAIL_Y[1] + margin
        )
        for x in wc.RAIL_X
    ]


def footprint(shape: str, size: tuple[float, ...], T: np.ndarray) -> sg.Polygon:
    """Conservative top-view footprint of an object at pose T (a circle of its xy radius for tilted objects)."""

    pts = mesh_for(shape, size).vertices @ T[:3, :3].T + T[:3, 3]
    return sg.MultiPoint([tuple(p) for p in pts[:, :2]]).convex_hull


def clamp_material(rng: np.random.Generator) -> Material:
    """Black plastic with a little variation."""
    g = rng.uniform(0.02, 0.07)
    return Material(rgba=(g, g, g * rng.uniform(0.9, 1.1), 1.0), roughness=float(rng.uniform(0.35, 0.7)))


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly random rotation matrix (3, 3)."""
    q = rng.normal(size=4)
    return matrix_from_quaternion(q / np.linalg.norm(q))


DISTRACTOR_SHAPES = ("box", "cylinder", "sphere", "cone", "capsule")


def distractor(rng: np.random.Generator) -> tuple[str, tuple[float, ...], Material]:
    """A random unlabelled object: shape, size, material."""
    shape = DISTRACTOR_SHAPES[int(rng.integers(len(DISTRACTOR_SHAPES)))]
    if shape == "box":
        size: tuple[float, ...] = tuple(float(v) for v in rng.uniform(0.015, 0.08, 3))
    elif shape in ("cylinder", "cone"):
        size = (float(rng.uniform(0.01, 0.04)), float(rng.uniform(0.02, 0.1)))
    elif shape == "capsule":
        size = (float(rng.uniform(0.006, 0.02)), float(rng.uniform(0.03, 0.12)))
    else:
        size = (float(rng.uniform(0.01, 0.035)),)
    # mostly coloured; sometimes dark so that "black" alone does not mean "clamp"
    rgb = rng.uniform(0.02, 0.12, 3) if rng.random() < 0.15 else rng.uniform(0.05, 1.0, 3)
    mat = Material(rgba=(*rgb, 1.0), roughness=float(rng.uniform(0.2, 0.9)), metallic=float(rng.random() < 0.2))
    return shape, size, mat


# --------------------------------------------------------------------- sampler
def sample_robot_qpos(rng: np.random.Generator, jitter: float) -> np.ndarray:
    """Home pose plus Gaussian joint offsets, kept within limits and with the arm well above the table."""
    lim = robot.joint_limits()
    for _ in range(50):
        q = robot.HOME_QPOS.copy()
        q[: robot.ARM_JOINTS] += rng.normal(0.0, jitter, robot.ARM_JOINTS)
        q[robot.ARM_JOINTS :] = rng.uniform(0.0, robot.FINGER_OPEN)
        q = np.clip(q, lim[:, 0], lim[:, 1])
        poses = robot.link_poses(q)
        if min(poses[name][2, 3] for name in ("panda_link5", "panda_link7", "panda_hand", robot.TCP_LINK)) > 0.22:
            return q
    return robot.HOME_QPOS.copy()


def _place_on_rails(rng: np.random.Generator, n: int, taken: list[sg.Polygon]) -> list[np.ndarray]:
    """Poses of ``n`` clamps with their pegs in distinct, free rail holes."""
    holes = wc.hole_positions()
    poses: list[np.ndarray] = []
    for idx in rng.permutation(len(holes)):
        if len(poses) == n:
            break
        T = transform_from(rotation_about_z(rng.uniform(-np.pi, np.pi)), holes[idx])
        fp = footprint("clamp", (), T).buffer(0.002)
        if any(fp.intersects(t) for t in taken):
            continue
        taken.append(fp)
        poses.append(T)
    return poses


def _spawn_loose(
    rng: np.random.Generator, shape: str, size: tuple[float, ...], taken: list[sg.Polygon], keepout: list[sg.Polygon]
) -> np.ndarray | None:
    """A collision-free drop pose above the table for a loose object, or None if the table is full."""

    mesh = mesh_for(shape, size)
    for _ in range(60):
        R = random_rotation(rng)
        xy = rng.uniform([wc.OBJECT_ZONE_X[0], wc.OBJECT_ZONE_Y[0]], [wc.OBJECT_ZONE_X[1], wc.OBJECT_ZONE_Y[1]])
        if np.hypot(*xy) < wc.ROBOT_KEEPOUT_RADIUS:
            continue
        # the footprint of the settled object is unknown: reserve the disc of its largest extent
        radius = float(np.max(np.linalg.norm(mesh.vertices, axis=1)))
        disc = sg.Point(*xy).buffer(radius + 0.003)
        if any(disc.intersects(t) for t in taken + keepout):
            continue
        # start above the rail tops where it may land on a rail, so nothing starts inside anything
        floor = wc.TABLE_TOP_Z + (wc.RAIL_HEIGHT if any(disc.intersects(r) for r in rail_strips(0.0)) else 0.0)
        T = transform_from(R, [xy[0], xy[1], floor - float((mesh.vertices @ R.T)[:, 2].min()) + 0.003])
        taken.append(disc)
        return T
    return None


def sample_views(rng: np.random.Generator, cfg: ViewConfig, poi: np.ndarray, n: int) -> list[View]:
    """``n`` camera views: the workstation camera first (if configured), then random ones around ``poi``."""
    K = cfg.camera.K()
    views = []
    if cfg.include_workstation and n > 0:
        views.append(View(K, wc.workstation_camera_pose(), cfg.camera.width, cfg.camera.height, "workstation"))
    while len(views) < n:
        el = np.radians(rng.uniform(*cfg.elevation_deg))
        az = np.radians(rng.uniform(*cfg.azimuth_deg))
        r = rng.uniform(*cfg.radius)
        target = poi + np.array([*rng.normal(0.0, cfg.target_jitter, 2), 0.0])
        eye = target + r * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        T = look_at(eye, target)
        # roll about the optical axis (camera z)
        T[:3, :3] = T[:3, :3] @ rotation_about_axis([0, 0, 1], np.radians(rng.normal(0.0, cfg.roll_deg)))
        views.append(View(K, T, cfg.camera.width, cfg.camera.height))
    return views


def sample_lighting(rng: np.random.Generator) -> Lighting:
    """Random ambient level, sun direction, colour temperature and intensity; sometimes a lamp."""
    warm = rng.uniform(-0.1, 0.1)
    color = np.array([1.0 + warm, 1.0, 1.0 - warm])
    el = np.radians(rng.uniform(35, 85))
    az = rng.uniform(-np.pi, np.pi)
    direction = -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    points: tuple = ()
    if rng.random() < 0.4:
        pos = (float(rng.uniform(0.0, 0.9)), float(rng.uniform(-0.8, 0.8)), float(rng.uniform(0.6, 1.2)))
        points = ((pos, tuple(float(c) for c in color * rng.uniform(0.5, 2.0))),)
    return Lighting(
        ambient=tuple(float(c) for c in color * rng.uniform(0.15, 0.45)),  # type: ignore[arg-type]
        sun_direction=tuple(float(c) for c in direction),  # type: ignore[arg-type]
        sun_color=tuple(float(c) for c in color * rng.uniform(1.5, 4.0)),  # type: ignore[arg-type]
        points=points,  # type: ignore[arg-type]
    )


def sample_scene(
    seed: int, scene_id: int, n_views: int, scene_cfg: SceneConfig, view_cfg: ViewConfig, bin_side: str = "right"
) -> SceneSpec:
    """Sample one workstation scene and let its loose objects come to rest.

    The scene depends only on ``(seed, scene_id)``, the configs and ``bin_side``
    (:data:`sim.workcell.BIN_SIDES`; the data sets keep the bin on the right).
    A scene with the bin on the left draws the same numbers as its right-hand twin,
    with the bin's y and yaw mirrored.
    """
    mirror = 1.0 if wc.bin_zone_y(bin_side) == wc.BIN_ZONE_Y else -1.0
    rng = scene_rng(seed, scene_id)
    objects = workcell_objects(rng)
    taken: list[sg.Polygon] = []
    rails = rail_strips(margin=0.004)

    if rng.random() < scene_cfg.p_bin:
        bin_xy = rng.uniform([wc.BIN_ZONE_X[0], wc.BIN_ZONE_Y[0]], [wc.BIN_ZONE_X[1], wc.BIN_ZONE_Y[1]])
        yaw = mirror * rng.normal(0, 0.15)
        T_bin = transform_from(rotation_about_z(yaw), [bin_xy[0], mirror * bin_xy[1], wc.TABLE_TOP_Z])
        bin_size = (*wc.BIN_SIZE, wc.BIN_WALL)
        objects.append(
            ObjectSpec(
                "bin", "bin", bin_size, T_bin, Material((*rng.uniform([0.0, 0.15, 0.5], [0.15, 0.4, 0.9]), 1.0), 0.5)
            )
        )
        taken.append(footprint("bin", bin_size, T_bin).buffer(0.01))

    n_clamps = int(rng.integers(scene_cfg.min_clamps, scene_cfg.max_clamps + 1))
    n_on = int(rng.binomial(n_clamps, scene_cfg.p_on_rail))
    rail_taken: list[sg.Polygon] = []
    for i, T_rail in enumerate(_place_on_rails(rng, n_on, rail_taken)):
        objects.append(ObjectSpec(f"clamp_rail_{i}", "clamp", (), T_rail, clamp_material(rng), "clamp_on_rail"))
    taken += rail_taken

    loose: list[ObjectSpec] = []
    dropped: dict[str, int] = {}
    n_off = n_clamps - n_on
    n_dis = int(rng.integers(scene_cfg.min_distractors, scene_cfg.max_distractors + 1))
    for i in range(n_off + n_dis):
        size: tuple[float, ...]
        if i < n_off:
            name, shape, size, mat, cat = f"clamp_loose_{i}", "clamp", (), clamp_material(rng), "clamp_off_rail"
        else:
            shape, size, mat = distractor(rng)
            name, cat = f"distractor_{i - n_off}", None
        # loose clamps stay off the rails (a clamp lying across a rail would look half inserted)
        T_spawn = _spawn_loose(rng, shape, size, taken, rails if cat else [])
        if T_spawn is None:
            dropped["no_free_space"] = dropped.get("no_free_space", 0) + 1
            continue
        loose.append(ObjectSpec(name, shape, size, T_spawn, mat, cat, static=False))

    settled = settle(objects, loose, scene_cfg.settle_time)
    for obj, T in zip(loose, settled):
        on_table = wc.TABLE_X[0] < T[0, 3] < wc.TABLE_X[1] and wc.TABLE_Y[0] < T[1, 3] < wc.TABLE_Y[1]
        if not on_table or T[2, 3] < wc.TABLE_TOP_Z - 0.01:
            dropped["fell_off_table"] = dropped.get("fell_off_table", 0) + 1
            continue
        # a loose clamp that slid onto a rail is still 'off rail': only a peg in a hole counts as on
        objects.append(ObjectSpec(obj.name, obj.shape, obj.size, T, obj.material, obj.category, static=False))

    clamps = [o.T_world_object[:3, 3] for o in objects if o.shape == "clamp"]
    poi = np.mean(clamps, axis=0) if clamps else np.array([0.5, 0.0, wc.TABLE_TOP_Z])
    return SceneSpec(
        scene_id=scene_id,
        objects=tuple(objects),
        lighting=sample_lighting(rng),
        views=tuple(sample_views(rng, view_cfg, poi, n_views)),
        robot_qpos=sample_robot_qpos(rng, scene_cfg.robot_jitter),
        dropped=dropped,
    )
