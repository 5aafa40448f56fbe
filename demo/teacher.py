"""A simulated teacher: kinesthetic-style demonstrations of the pick and the place skill.

No human guides the simulated arm, so this module plays one: for a clamp (or
the bin) placed somewhere on the table it records the TCP pose at
``rate_hz`` while the hand travels the way a person moves a compliant arm —
a curved, minimum-jerk approach from wherever the hand was, a slow final
descent, a short dwell — with person-to-person variety in the start pose,
speed profile and a millimetre of hand tremor that fades near the goal.
Every sample is checked with the Panda's IK, so each demonstration is one the
robot can follow.  The demonstrations are written in the learning package's
file format and learned exactly as recorded ones would be.

Frames: samples are ``T_base_tcp``; each demonstration carries the frame the
skill is learned in as ``T_base_<frame>``: ``approach`` (the pick skill) has
its origin at the grasp's TCP position and its x axis pointing horizontally
away from the robot base, so every approach looks alike from the robot's side
whatever the clamp's yaw (:func:`approach_frame`); the grasp itself is the TCP
pose :func:`pose.grasp.grasp_pose` defines (top-down, fingers across the clamp,
the wrist turned least from home), given to the skill as its end via point.
``bin`` (the place skill) is the bin's frame (floor centre, z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geometry.quaternions import make_continuous, quaternion_from_matrix, slerp
from geometry.transforms import rotation_about_z, transform_from
from learning.demonstrations import Demonstration
from pose.grasp import grasp_of_transform
from sim import robot
from sim import workcell as wc

APPROACH_HEIGHT = 0.08
"""Height of the pre-grasp pose above the grasp (m)."""
LIFT_HEIGHT = 0.10
"""How far a grasped clamp is lifted straight up before the place skill starts (m)."""
DROP_HEIGHT = 0.11
"""TCP height above the bin's floor where the place skill ends (m): the fingertips reach just inside the
0.10 m tall bin while the hand stays above its rim, and the clamp, hanging 1-3 cm below the TCP, falls
about 6 cm (from higher up, one landing on the clamps already there bounced over the wall)."""


@dataclass(frozen=True)
class TeacherConfig:
    """How the simulated teacher demonstrates."""

    n_demos: int = 6  # demonstrations per skill
    rate_hz: float = 100.0  # recording rate, Hz
    duration: tuple[float, float] = (3.6, 4.6)  # range of demonstration durations, s
    tremor: float = 0.0008  # hand tremor amplitude far from the goal, m
    seed: int = 0


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk phase ``10 t^3 - 15 t^4 + 6 t^5`` of ``tau`` in [0, 1]."""
    t = np.clip(tau, 0.0, 1.0)
    return 10 * t**3 - 15 * t**4 + 6 * t**5


def bezier(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Cubic Bezier points (n, 3) at parameters ``s`` (n,)."""
    s = s[:, None]
    return (1 - s) ** 3 * p0 + 3 * (1 - s) ** 2 * s * p1 + 3 * (1 - s) * s**2 * p2 + s**3 * p3


def _tremor(rng: np.random.Generator, n: int, amplitude: float, rate_hz: float) -> np.ndarray:
    """Smooth random offsets (n, 3), m: white noise low-passed at about 2 Hz."""
    white = rng.normal(0.0, 1.0, (n + 200, 3))
    k = np.exp(-0.5 * (np.arange(-60, 61) / (0.08 * rate_hz)) ** 2)
    smooth = np.stack([np.convolve(white[:, i], k / np.linalg.norm(k), mode="same") for i in range(3)], 1)
    return amplitude * smooth[100 : 100 + n]


def demonstrate(
    rng: np.random.Generator,
    cfg: TeacherConfig,
    poses: tuple[np.ndarray, np.ndarray, np.ndarray],
    curve_first: bool,
    lift: float,
    frames: dict[str, np.ndarray],
    name: str,
) -> Demonstration:
    """Record one demonstration through ``poses = (start, via, goal)``, each T_base_tcp (4, 4).

    ``curve_first``: a curved, lifted (by ``lift`` m) approach to the via pose,
    then a straight move to the goal (picking: descend onto the clamp);
    otherwise a straight move to the via pose, then the curve (placing: lift
    the clamp out, then carry it over).  The wrist turns during the curve.
    """
    T_s, T_v, T_g = poses
    duration = rng.uniform(*cfg.duration)
    n = int(round(duration * cfg.rate_hz)) + 1
    t = np.arange(n) / cfg.rate_hz
    tau = t / t[-1]
    dwell = rng.uniform(0.03, 0.07)  # time resting at the goal
    split = rng.uniform(0.62, 0.76) if curve_first else rng.uniform(0.2, 0.3)  # when the via pose is reached
    s1 = minimum_jerk(tau / split)
    s2 = minimum_jerk((tau - split) / (1.0 - split - dwell))
    up = np.array([0.0, 0.0, 1.0])
    (a, qa), (b, qb), (c, qc) = ((T[:3, 3], quaternion_from_matrix(T[:3, :3])) for T in poses)
    if curve_first:
        c1 = a + up * lift * rng.uniform(0.6, 1.0) + rng.normal(0, 0.02, 3) * [1, 1, 0]
        curve = bezier(a, c1, b + up * lift * rng.uniform(0.5, 0.9), b, s1)
        positions = np.where((tau < split)[:, None], curve, b + (c - b) * s2[:, None])
        turn = minimum_jerk(tau / (split * rng.uniform(0.7, 0.9)))
        quats = np.where((tau < split)[:, None], slerp(qa, qb, turn), slerp(qb, qc, s2))
    else:
        c2 = c + up * lift * rng.uniform(0.5, 0.9) + rng.normal(0, 0.02, 3) * [1, 1, 0]
        curve = bezier(b, b + up * lift * rng.uniform(0.6, 1.0), c2, c, s2)
        positions = np.where((tau < split)[:, None], a + (b - a) * s1[:, None], curve)
        quats = np.where((tau < split)[:, None], slerp(qa, qb, s1), slerp(qb, qc, s2))
    # tremor fades near the ends where the hand is careful (the clamp and the goal)
    near = np.minimum(np.linalg.norm(positions - c, axis=1), np.linalg.norm(positions - a, axis=1))
    fade = np.clip(near / 0.1, 0.0, 1.0)[:, None]
    positions = positions + fade * _tremor(rng, n, cfg.tremor, cfg.rate_hz)
    return Demonstration(t, positions, make_continuous(quats), frames, cfg.rate_hz, name)


def approach_frame(T_base_grasp: np.ndarray) -> np.ndarray:
    """T_base_approach (4, 4): at the grasp's TCP position, x horizontal and pointing away from the robot base."""
    p = T_base_grasp[:3, 3]
    return transform_from(rotation_about_z(np.arctan2(p[1], p[0])), p)


def rail_grasp(T_base_object: np.ndarray) -> np.ndarray:
    """The grasp T_base_tcp (4, 4) of a clamp standing in a rail hole at T_base_object (4, 4)."""
    return grasp_of_transform(T_base_object, wc.TABLE_TOP_Z + wc.RAIL_HEIGHT)


def lifted(T: np.ndarray, dz: float) -> np.ndarray:
    """``T`` moved up by ``dz`` along world z (m)."""
    out = T.copy()
    out[2, 3] += dz
    return out


def random_table_pose(rng: np.random.Generator, yaw_spread: float = np.pi) -> np.ndarray:
    """A clamp pose on a rail top somewhere in the reachable part of the table (yaw only)."""
    for _ in range(100):
        xy = rng.uniform([0.32, -0.36], [0.66, 0.36])
        if np.hypot(*xy) > wc.ROBOT_KEEPOUT_RADIUS + 0.05:
            break
    z = wc.TABLE_TOP_Z + wc.RAIL_HEIGHT
    return transform_from(rotation_about_z(rng.uniform(-yaw_spread, yaw_spread)), [xy[0], xy[1], z])


def start_pose(rng: np.random.Generator) -> np.ndarray:
    """Where a demonstration starts: near the robot's home TCP pose, hand down, some yaw."""
    T = robot.tcp_pose(robot.HOME_QPOS)
    T = T @ transform_from(rotation_about_z(rng.normal(0.0, 0.35)), [0.0, 0.0, 0.0])
    T[:3, 3] += rng.normal(0.0, [0.05, 0.08, 0.03])
    return T


def reachable(demo: Demonstration, ik: object | None = None, every: int = 10) -> bool:
    """True when the Panda's IK reaches every ``every``-th sample, warm-started along the path."""
    from geometry.transforms import transform_from_pose

    if ik is None:
        return True
    q = robot.HOME_QPOS.copy()
    for p, qu in zip(demo.positions[::every], demo.quaternions[::every]):
        q, ok = ik(transform_from_pose(p, qu), q)  # type: ignore[operator]
        if not ok:
            return False
    return True


def pick_demonstrations(cfg: TeacherConfig, ik: object | None = None) -> list[Demonstration]:
    """``cfg.n_demos`` demonstrations of approaching a clamp and reaching its grasp (skill frame ``approach``)."""
    rng = np.random.default_rng([cfg.seed, 1])
    demos: list[Demonstration] = []
    while len(demos) < cfg.n_demos:
        grasp = rail_grasp(random_table_pose(rng))
        poses = (start_pose(rng), lifted(grasp, APPROACH_HEIGHT), grasp)
        demo = demonstrate(rng, cfg, poses, True, 0.06, {"approach": approach_frame(grasp)}, f"pick_{len(demos)}")
        if reachable(demo, ik):
            demos.append(demo)
    return demos


def bin_pose(rng: np.random.Generator) -> np.ndarray:
    """A bin pose in the workcell's bin zone (its frame: floor centre, z up)."""
    xy = rng.uniform([wc.BIN_ZONE_X[0], wc.BIN_ZONE_Y[0]], [wc.BIN_ZONE_X[1], wc.BIN_ZONE_Y[1]])
    return transform_from(rotation_about_z(rng.normal(0.0, 0.15)), [xy[0], xy[1], wc.TABLE_TOP_Z])


def carry_frame(T_base_start: np.ndarray, T_base_drop: np.ndarray) -> np.ndarray:
    """T_base_carry (4, 4): at the drop pose's TCP position, x horizontal along the way from the start to it.

    The place skill is learned in this frame rather than the bin's: a carry to a bin on the left looks
    in it like a carry to a bin on the right, so demonstrations with the bin on one side serve both.
    """
    d = T_base_drop[:2, 3] - T_base_start[:2, 3]
    return transform_from(rotation_about_z(np.arctan2(d[1], d[0])), T_base_drop[:3, 3])


def drop_pose(T_base_bin: np.ndarray) -> np.ndarray:
    """TCP pose above the bin's centre where the clamp is let go: hand down, the home pose's yaw."""
    T = robot.tcp_pose(robot.HOME_QPOS)
    T[:3, 3] = T_base_bin[:3, 3] + [0.0, 0.0, DROP_HEIGHT]
    return T


def place_demonstrations(cfg: TeacherConfig, ik: object | None = None) -> list[Demonstration]:
    """``cfg.n_demos`` demonstrations of carrying a lifted clamp from above the table to above the bin.

    Each starts where a pick left the hand after lifting the clamp straight up
    by :data:`LIFT_HEIGHT`, and ends at :func:`drop_pose`; the wrist turns to
    the home yaw on the way, so every placement ends in the same comfortable
    wrist configuration whatever the clamp's yaw was.
    """
    rng = np.random.default_rng([cfg.seed, 2])
    demos: list[Demonstration] = []
    while len(demos) < cfg.n_demos:
        T_bin = bin_pose(rng)
        start = lifted(rail_grasp(random_table_pose(rng)), LIFT_HEIGHT)
        goal = drop_pose(T_bin)
        poses = (start, lifted(goal, 0.04), goal)
        frames = {"bin": T_bin, "carry": carry_frame(start, goal)}
        demo = demonstrate(rng, cfg, poses, True, 0.08, frames, f"place_{len(demos)}")
        if reachable(demo, ik):
            demos.append(demo)
    return demos
