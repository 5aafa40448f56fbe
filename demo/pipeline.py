"""The end-to-end demo: calibrate, teach, then clear the table clamp by clamp.

Stages (each writes into the run folder ``OUT``):

1. ``calibration/``: the robot shows a chessboard to the workstation camera
   (``python -m calibration capture-sim``), intrinsics and eye-to-hand
   calibration recover K and ``T_base_camera``;
2. ``skills/``: the simulated teacher demonstrates picking and placing, the
   learner turns the demonstrations into two skills (KMP);
3. the cleanup loop: the camera looks at the table, the detector finds the
   clamps, pose estimation puts them into the base frame using the
   *calibrated* camera, the pick skill is adapted with via points (start =
   where the hand is, end = the grasp) and executed, the gripper closes, the
   clamp is lifted and carried to the bin by the place skill, and the gripper
   opens.  After every attempt the camera looks again.  Success is counted
   from the simulation: a clamp counts when it lies inside the bin.

The ground truth (true clamp poses, true camera pose) is used only to report
errors, never to act.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from datagen import robot
from datagen.config import SceneConfig, ViewConfig
from datagen.io import write_json_atomic
from datagen.scene import CATEGORIES, SceneSpec, sample_scene
from demo import teacher
from demo.motion import Unreachable, joint_path, segment_times, straight_line
from demo.skills import Skills, teach
from demo.world import World
from geometry.transforms import wrap_angle, yaw_of

FALSE_DETECTION_M = 0.03
"""An estimate farther than this from every clamp is reported as a false detection (m)."""
CATEGORY_NAME: dict[int, str] = {c["id"]: c["name"] for c in CATEGORIES}


@dataclass(frozen=True)
class DemoConfig:
    """One demo run."""

    seed: int = 3  # picks the scene, the teacher's demonstrations and the sensor noise
    min_clamps: int = 5  # clamps on the table, at least
    max_clamps: int = 7  # ... at most
    reach: float = 0.75  # scenes are drawn until every clamp lies within this distance of the robot base, m
    bin_reach: float = 0.78  # ... and the bin's centre within this one (the Panda reaches the drop pose up to 0.80 m)
    calibration_poses: int = 12  # chessboard poses for the hand-eye calibration
    depth_noise: str = "kinect"  # depth-sensor model of the workstation camera
    min_score: float = 0.5  # detections below this score are ignored
    max_attempts: int = 12  # pick attempts before the demo gives up
    weights: str = ""  # detector weights; empty = the shipped ones


@dataclass
class Attempt:
    """What happened in one pick-and-place attempt (plain data for the report)."""

    target: str  # nearest true clamp to the estimate (for the report only); "none" for a false detection
    category: str  # detected class
    score: float
    position_error_mm: float  # estimate vs truth
    yaw_error_deg: float
    outcome: str  # placed | placed <other clamp> | dropped | missed | unreachable: ...
    seconds: float  # simulated time of the attempt


@dataclass
class Report:
    """The demo's results."""

    clamps: int
    placed: int = 0
    attempts: list[Attempt] = field(default_factory=list)
    calibration: dict[str, float] = field(default_factory=dict)
    wall_seconds: float = 0.0
    sim_seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def demo_scene(cfg: DemoConfig, view: ViewConfig) -> SceneSpec:
    """The first scene of ``cfg.seed`` (by scene id) with a bin, where the bin and all clamps lie within reach."""
    scene_cfg = SceneConfig(min_clamps=cfg.min_clamps, max_clamps=cfg.max_clamps, p_bin=1.0)
    for scene_id in range(1000):
        spec = sample_scene(cfg.seed, scene_id, 1, scene_cfg, view)
        clamps = [o for o in spec.objects if o.shape == "clamp"]
        bins = [o for o in spec.objects if o.shape == "bin"]
        near = all(np.hypot(*o.T_world_object[:2, 3]) < cfg.reach for o in clamps)
        bin_near = bool(bins) and np.hypot(*bins[0].T_world_object[:2, 3]) < cfg.bin_reach
        if near and bin_near and len(clamps) >= cfg.min_clamps:
            return spec
    raise RuntimeError(
        f"no scene of seed {cfg.seed} has {cfg.min_clamps}+ clamps within {cfg.reach} m"
        f" and a bin within {cfg.bin_reach} m"
    )


def move_along(world: World, positions: np.ndarray, quaternions: np.ndarray, nominal: float) -> None:
    """IK a TCP path and execute it (raises Unreachable before moving when IK fails anywhere)."""
    path = joint_path(world.solve_ik, positions, quaternions, world.qpos())
    world.follow(path, segment_times(path, positions, nominal))


def go_home(world: World) -> None:
    """Back to the home joint configuration, out of the camera's way."""
    q0 = world.qpos()
    path = np.linspace(q0, robot.HOME_QPOS, 50)
    world.follow(path, segment_times(path, np.zeros((50, 3)), 1.0))
    world.settle(0.3)


def pick_and_place(world: World, skills: Skills, obj: Any, T_base_bin: np.ndarray, plans: dict[str, Any]) -> str:
    """One attempt on the clamp estimated as ``obj`` (a pose.ObjectPose); returns the outcome word.

    The planned TCP paths are stored in ``plans`` (name -> (n, 3) positions) for the recording.
    """
    from pose.grasp import grasp_pose

    start = world.tcp_pose()
    grasp = grasp_pose(obj)
    plan = skills.pick.plan(teacher.approach_frame(grasp), start_pose=start, end_pose=grasp, n=200)
    plans["pick"] = plan.positions
    world.set_gripper(robot.FINGER_OPEN)
    move_along(world, plan.positions, plan.quaternions, float(plan.t[-1]))
    world.settle(0.3)
    world.set_gripper(robot.FINGER_CLOSED)
    world.settle(0.6)
    if np.all(world.qpos()[robot.ARM_JOINTS :] < 0.002):
        world.set_gripper(robot.FINGER_OPEN)
        world.settle(0.3)
        return "missed"
    here = world.tcp_pose()
    move_along(world, *straight_line(here, teacher.lifted(here, teacher.LIFT_HEIGHT), 30), 1.2)
    start = world.tcp_pose()
    plan = skills.place.plan(T_base_bin, start_pose=start, end_pose=teacher.drop_pose(T_base_bin), n=200)
    plans["place"] = plan.positions
    move_along(world, plan.positions, plan.quaternions, float(plan.t[-1]))
    world.settle(0.2)
    world.set_gripper(robot.FINGER_OPEN)
    world.settle(1.0)
    return "released"


def nearest_clamp(world: World, position: np.ndarray) -> tuple[str, np.ndarray]:
    """The true clamp nearest to an estimated position (for error reporting only)."""
    names = world.clamp_names()
    name = names[int(np.argmin([np.linalg.norm(world.pose_of(n)[:3, 3] - position) for n in names]))]
    return name, world.pose_of(name)


def run(cfg: DemoConfig, out: Path, progress: bool = True) -> Report:
    """Run the whole demo into ``out`` and return its report."""
    from demo.perception import Perception, calibrate

    t_wall = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    view = ViewConfig()
    spec = demo_scene(cfg, view)
    world = World(spec, view.camera, cfg.depth_noise, cfg.seed)
    report = Report(clamps=len(world.clamp_names()))

    calib = calibrate(out / "calibration", cfg.calibration_poses, cfg.seed)
    report.calibration = {**calib.errors(world.capture().T_world_camera), "poses": cfg.calibration_poses}
    skills = teach(out / "skills", teacher.TeacherConfig(seed=cfg.seed), ik=world.solve_ik)
    perception = Perception(calib, cfg.weights, cfg.min_score)
    T_base_bin = world.pose_of("bin")  # the bin's place in the workcell is part of the task, like the rails

    given_up: list[np.ndarray] = []  # positions of clamps the robot could not reach
    frames: list[dict[str, Any]] = []
    for _ in range(cfg.max_attempts):
        go_home(world)
        capture = world.capture()
        poses = perception.estimate(capture)
        frame: dict[str, Any] = {
            "rgb": capture.rgb,
            "depth": capture.depth,
            "K": calib.K,
            "T_base_camera": calib.T_base_camera,
            "poses": poses,
            "estimated": [p.T_base_object for p in poses],
            "truth": {n: world.pose_of(n) for n in world.clamp_names() if not world.in_bin(n)},
            "plans": {},
        }
        frames.append(frame)
        # clamps already in the bin, and clamps the arm could not reach, are not targets
        poses = [
            p
            for p in poses
            if not world.over_bin(p.T_base_object[:3, 3], margin=0.02)
            and all(np.linalg.norm(p.T_base_object[:3, 3] - g) > 0.02 for g in given_up)
        ]
        if not poses:
            break
        # nearest to the robot first: its arm then never reaches over an unpicked clamp
        target = min(poses, key=lambda p: float(np.hypot(*p.T_base_object[:2, 3])))
        name, T_true = nearest_clamp(world, target.T_base_object[:3, 3])
        false_detection = float(np.linalg.norm(target.T_base_object[:3, 3] - T_true[:3, 3])) > FALSE_DETECTION_M
        in_bin_before = {n for n in world.clamp_names() if world.in_bin(n)}
        t0 = world.time
        try:
            outcome = pick_and_place(world, skills, target, T_base_bin, frame["plans"])
        except Unreachable as exc:
            outcome = f"unreachable: {exc}"
            given_up.append(target.T_base_object[:3, 3])
        if outcome == "released":
            new = sorted(n for n in world.clamp_names() if world.in_bin(n) and n not in in_bin_before)
            outcome = "placed" if new == [name] else f"placed {', '.join(new)}" if new else "dropped"
        report.attempts.append(
            Attempt(
                target="none" if false_detection else name,
                category=CATEGORY_NAME.get(target.category_id, str(target.category_id)),
                score=round(float(target.score), 3),
                position_error_mm=round(float(np.linalg.norm(target.T_base_object[:3, 3] - T_true[:3, 3])) * 1000, 2),
                yaw_error_deg=round(
                    float(np.degrees(np.abs(wrap_angle(yaw_of(target.T_base_object) - yaw_of(T_true))))), 2
                ),
                outcome=outcome,
                seconds=round(world.time - t0, 2),
            )
        )
        if progress:
            a = report.attempts[-1]
            print(
                f"demo: attempt {len(report.attempts)}: {a.target} ({a.category}, score {a.score:.2f}, "
                f"error {a.position_error_mm:.1f} mm / {a.yaw_error_deg:.1f} deg) -> {a.outcome}",
                flush=True,
            )
    report.placed = sum(world.in_bin(n) for n in world.clamp_names())
    report.wall_seconds = round(time.perf_counter() - t_wall, 1)
    report.sim_seconds = round(world.time, 1)
    from demo.report import write_picture, write_recording

    write_json_atomic(out / "report.json", report.to_dict(), indent=2)
    write_picture(out / "demo.png", frames[0], world.capture().rgb)
    write_recording(out / "demo.rrd", frames, world.trace)
    return report
