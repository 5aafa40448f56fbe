"""One episode of the workstation cleanup: scene, calibration, skills, perception, the cleanup loop.

Stages (each writes into the run folder ``OUT``):

1. the scene: for ``make demo`` the first scene of the seed with every clamp
   comfortably within reach and the bin on the right (``scene="demo"``); for the
   bench the whole task (``scene="task"``): clamps anywhere in the zone the
   detector was trained on, the bin on the right or on the left, nothing
   filtered out;
2. ``calibration/``: the robot shows a chessboard to the workstation camera,
   intrinsics and eye-to-hand calibration recover K and ``T_base_camera``
   (:func:`demo.perception.calibrate`: what ``python -m calibration
   capture-sim``, ``intrinsics`` and ``handeye --refine-intrinsics`` do);
3. ``skills/``: the simulated teacher demonstrates picking and placing (the bin
   on the right only, as in the thesis), the learner turns the demonstrations
   into skills (KMP); a bench teaches once and shares them;
4. the cleanup loop (:mod:`demo.cleanup`); a clamp counts only when the
   simulation shows it inside the bin.

The ground truth (true clamp poses, true camera pose) is used only to report
errors and outcomes (:mod:`demo.accounting`), never to act.
"""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from common.errors import InputError
from common.files import write_json_atomic
from demo import planning, teacher
from demo.cleanup import Cleanup, LookConfig
from demo.records import ClampRecord, Report
from demo.skills import Skills, load_skills, teach, with_skill_files
from pose.support import known_support_height
from sim import workcell as wc
from sim.records import CATEGORIES, SceneSpec
from sim.sampling import SceneConfig, ViewConfig, sample_scene
from sim.world import World

if TYPE_CHECKING:
    from demo.perception import Perception

CATEGORY_NAME: dict[int, str] = {c["id"]: c["name"] for c in CATEGORIES}
SCENES = ("demo", "task")
"""``demo``: the seed's first scene with every clamp within :attr:`DemoConfig.reach` and the bin on the right;
``task``: the seed's scene as sampled, over the whole object zone, with the bin on :attr:`DemoConfig.bin_side`."""


@dataclass(frozen=True)
class DemoConfig:
    """One episode."""

    seed: int = 3  # picks the scene, the teacher's demonstrations and the sensor noise
    min_clamps: int = 5  # clamps on the table, at least
    max_clamps: int = 7  # ... at most
    scene: str = "demo"  # one of SCENES
    bin_side: str = "right"  # for scene "task": one of sim.workcell.BIN_SIDES
    planner: str = "via"  # one of demo.planning.PLANNERS
    reach: float = 0.75  # scene "demo": drawn until every clamp lies within this distance of the robot base, m
    bin_reach: float = 0.78  # ... and the bin's centre within this one
    calibration_poses: int = 12  # chessboard poses for the hand-eye calibration
    depth_noise: str = "kinect"  # depth-sensor model of the workstation camera
    min_score: float = 0.5  # detections at or above this score are taken when their pose fits
    max_attempts: int = 0  # pick attempts before the episode gives up; 0: twice the clamps, plus two
    weights: str = ""  # detector weights; empty = the shipped ones
    skill_files: tuple[tuple[str, str], ...] = ()  # (name, skill file): replace the taught pick / place / place_bin
    calibration_pictures: bool = True  # write the calibration's pictures (camera_viz/, handeye_viz/) for a person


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
    raise InputError(
        f"no scene of seed {cfg.seed} has {cfg.min_clamps}+ clamps within {cfg.reach} m"
        f" and a bin within {cfg.bin_reach} m; try another --seed or fewer --clamps"
    )


def task_scene(cfg: DemoConfig, view: ViewConfig) -> SceneSpec:
    """The seed's scene of the whole task: drawn as the data sets draw them, with a bin on ``cfg.bin_side``."""
    scene_cfg = SceneConfig(min_clamps=cfg.min_clamps, max_clamps=cfg.max_clamps, p_bin=1.0)
    return sample_scene(cfg.seed, 0, 1, scene_cfg, view, cfg.bin_side)


def clamp_records(world: World) -> list[ClampRecord]:
    """Every clamp with its distance and whether some grasp of it is reachable (ground truth, accounting only)."""
    out = []
    categories = {o.name: o.category or "" for o in world.spec.objects}
    visible = world.visibility()
    for name, T in world.clamp_poses().items():
        support = float(known_support_height(T[None, :2, 3])[0])
        reachable = planning.grasp_reachable(world.solve_ik, T, support)
        distance = round(float(np.hypot(*T[:2, 3])), 4)
        out.append(ClampRecord(name, categories[name], distance, reachable, visible[name]))
    return out


def account_leftovers(report: Report, world: World, targeted: set[str], refused: Collection[str] = ()) -> None:
    """Mark what ended in the bin and why the rest is still on the table (``refused``: never targeted,
    because the hand's check took them for something else)."""
    on_table = set(world.on_table())
    given_up = {a.target for a in report.attempts if a.outcome == "path_unreachable"}
    for rec in report.clamp_records:
        rec.placed = world.in_bin(rec.name)
        if rec.name in on_table:
            rec.left = "given_up" if rec.name in given_up else "timeout"
            if rec.name not in targeted:
                rec.left = "refused" if rec.name in refused else "not_detected"
    report.placed = sum(r.placed for r in report.clamp_records)
    report.reachable = sum(r.reachable for r in report.clamp_records)
    report.placed_reachable = sum(r.placed and r.reachable for r in report.clamp_records)


def episode_world(cfg: DemoConfig) -> World:
    """The episode's simulated workstation: the scene of ``cfg.scene`` and the camera's depth model."""
    view = ViewConfig()
    spec = demo_scene(cfg, view) if cfg.scene == "demo" else task_scene(cfg, view)
    return World(spec, view.camera, cfg.depth_noise, cfg.seed)


def start_report(cfg: DemoConfig, world: World) -> Report:
    """The episode's report before anything moved: the settings, the bin's side and every clamp."""
    bin_side = "left" if world.pose_of("bin")[1, 3] > 0 else "right"
    report = Report(cfg.seed, cfg.scene, bin_side, cfg.planner, len(world.clamp_names()))
    report.clamp_records = clamp_records(world)
    report.skill_files = dict(cfg.skill_files)
    return report


def calibrated_perception(cfg: DemoConfig, folder: Path) -> tuple[Perception, dict[str, float]]:
    """Calibrate the camera into ``folder``; the perception behind it, and the calibration's error against
    the true camera pose (rotation deg, translation mm, chessboard poses) for the report."""
    from demo.perception import Perception, calibrate

    calib = calibrate(folder, cfg.calibration_poses, cfg.seed, cfg.calibration_pictures)
    errors = {**calib.errors(wc.workstation_camera_pose()), "poses": cfg.calibration_poses}
    return Perception(calib, cfg.weights, cfg.min_score), errors


def clear_table(
    cfg: DemoConfig, world: World, perception: Perception, skills: Skills, report: Report, progress: bool
) -> Cleanup:
    """Run the cleanup loop; fill the report's attempts, looks and the account of every clamp."""
    cleanup = Cleanup(world, perception, skills.as_dict(), cfg.planner, LookConfig(min_score=cfg.min_score))
    max_attempts = cfg.max_attempts or 2 * report.clamps + 2
    report.attempts = cleanup.run(max_attempts, progress)
    report.looks = cleanup.looks
    for a in report.attempts:
        a.category = CATEGORY_NAME.get(int(a.category), a.category)
    account_leftovers(report, world, cleanup.targeted, cleanup.refused)
    return cleanup


def write_report(out: Path, report: Report) -> None:
    """Write ``out/report.json``, atomically."""
    write_json_atomic(out / "report.json", report.to_dict(), indent=2)


def run_episode(cfg: DemoConfig, out: Path, skills: Skills, progress: bool = False) -> tuple[Report, Cleanup]:
    """Calibrate and clear one scene with ``skills``; writes ``out/report.json``."""
    t_wall = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    world = episode_world(cfg)
    report = start_report(cfg, world)
    t_calibration = time.perf_counter()
    perception, report.calibration = calibrated_perception(cfg, out / "calibration")
    report.calibration_seconds = round(time.perf_counter() - t_calibration, 1)
    cleanup = clear_table(cfg, world, perception, skills, report, progress)
    report.wall_seconds = round(time.perf_counter() - t_wall, 1)
    report.sim_seconds = round(world.time, 1)
    write_report(out, report)
    return report, cleanup


def run(cfg: DemoConfig, out: Path, progress: bool = True) -> Report:
    """The whole demo into ``out``: teach, run one episode, write the report, picture and recording."""
    from demo.report import write_picture, write_recording

    t_wall = time.perf_counter()
    skills = teach(out / "skills", teacher.TeacherConfig(seed=cfg.seed), ik=None)
    skills = with_skill_files(skills, dict(cfg.skill_files))
    report, cleanup = run_episode(cfg, out, skills, progress)
    report.wall_seconds = round(time.perf_counter() - t_wall, 1)
    write_report(out, report)
    write_picture(out / "demo.png", cleanup.frames[0], cleanup.world.capture().rgb)
    write_recording(out / "demo.rrd", cleanup.frames, cleanup.world.trace)
    return report


__all__ = ["DemoConfig", "Report", "demo_scene", "load_skills", "run", "run_episode", "task_scene"]
