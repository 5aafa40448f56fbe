"""The Demo Recorder: builds the subsystems around one live world, takes commands off the queue, dispatches them.

One thread (the simulation thread) owns the world: it drains the queue, runs
the robot's control period, steps PhysX and offers the logger its sample, in
that order, every control period (:meth:`DemoRecorder.tick`).  Other threads
(the web server, a SpaceMouse) only put commands on the queue and read
:meth:`DemoRecorder.snapshot`.

An event goes to the logger, the robot or both (:data:`ROUTES`); it is done
only when every machine it goes to accepts it now and no guard refuses it (the
robot still moving to the start pose, the camera not yet looked); otherwise it
is refused with a log line, no state changes and nothing is written.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from common.types import FloatArray
from geometry.transforms import yaw_of
from recorder.config import RecorderConfig
from recorder.display import InformationDisplay
from recorder.fsm import InvalidTransition
from recorder.inputs import EVENTS, Command, Hand, Script, ScriptSource, guide_wrench
from recorder.logger import DemonstrationLogger
from recorder.robot import SimPanda
from recorder.vision import CameraFrames, SceneFrames, nearest
from sim import world as sim_world

ROUTES: dict[str, tuple[str | None, str | None]] = {
    **{e: (e, None) for e in ("start", "pause", "resume", "stop", "save", "discard", "visualise")},
    "prepare": ("prepare", "prepare"),
    "reset": ("reset", "reset"),
    **{e: (None, e) for e in ("teach", "hold", "open", "close")},
}
"""Event -> (logger event, robot event); None: that machine is not involved."""
assert set(ROUTES) == set(EVENTS)
EXPIRING = ("gui", "keyboard")
"""Sources whose hand wrench drops to zero unless sent again within :attr:`InputMapping.hand_timeout`."""


class Refused(Exception):
    """An event refused now (invalid transition or a guard); the message says why."""


def build_world(seed: int, depth_noise: str) -> Any:
    """The demo's workstation of ``seed`` (:func:`demo.pipeline.episode_world`)."""
    from demo.pipeline import DemoConfig, episode_world

    return episode_world(DemoConfig(seed=seed, depth_noise=depth_noise))


class DemoRecorder:
    """Connects the world, the Data Logger, the Robot Event Handler, the inputs and the display."""

    def __init__(
        self, world: Any, estimator: CameraFrames | None, out: Path, cfg: RecorderConfig, display: InformationDisplay
    ) -> None:
        self.world = world
        self.estimator = estimator
        self.cfg = cfg
        self.display = display
        self.commands: queue.Queue[Command] = queue.Queue()
        self.logger = DemonstrationLogger(out, cfg.logger)
        self.robot = SimPanda(world, cfg.teach, cfg.motion)
        self.steps_per_tick = int(round(1.0 / (cfg.teach.control_hz * sim_world.TIMESTEP)))
        if abs(self.steps_per_tick * cfg.teach.control_hz * sim_world.TIMESTEP - 1.0) > 1e-9:
            raise ValueError(
                f"control_hz {cfg.teach.control_hz:g} must divide the physics rate {1 / sim_world.TIMESTEP:g} Hz"
            )
        self.hand = Hand()
        self.hand_until = float("inf")  # wall time at which a GUI hand expires
        self.vision_pending = False
        self.frames = SceneFrames()
        self.lock = threading.Lock()
        self.ticks = 0
        self._snapshot: dict[str, Any] = {}
        self.say("recorder", f"ready: scene seed {cfg.seed}, saving into {out}")
        self.update_snapshot()

    # ------------------------------------------------------------ dispatch
    def say(self, source: str, text: str, level: str = "info") -> None:
        """A log line at the current simulated time."""
        self.display.log(float(self.world.time), source, text, level)

    def submit(self, cmd: Command) -> None:
        """Put a command on the queue (any thread)."""
        self.commands.put(cmd)

    def check(self, event: str) -> None:
        """Raise Refused when ``event`` cannot be done now (states unchanged)."""
        if event not in ROUTES:
            raise Refused(f"unknown event {event!r}; expected one of {', '.join(EVENTS)}")
        log_ev, robot_ev = ROUTES[event]
        try:
            if log_ev:
                self.logger.machine.check(log_ev)
            if robot_ev:
                self.robot.machine.check(robot_ev)
        except InvalidTransition as err:
            raise Refused(str(err)) from None
        if event == "start" and (self.vision_pending or self.robot.mode == "moving"):
            raise Refused("start: wait until the robot reached the start pose and the camera looked")

    def dispatch(self, event: str, source: str) -> str:
        """Do ``event`` or raise Refused; returns the log line."""
        self.check(event)
        log_ev, robot_ev = ROUTES[event]
        lines = []
        try:
            if log_ev:
                lines.append(self.logger.handle(log_ev, float(self.world.time)))
        except (ValueError, OSError) as err:  # a save that cannot be done: nothing changed, nothing written
            raise Refused(f"{event}: {err}") from None
        if robot_ev:
            lines.append(self.robot.handle(robot_ev))
            if not log_ev:
                self.logger.note(float(self.world.time), event)
        if event == "prepare":
            self.vision_pending = True
        if event in ("close", "open"):
            self.logger.gripper(event == "close", self.world.tcp_pose())
        if event == "save" and self.logger.last is not None:
            from learning.demonstrations import read_demonstration

            demo, _ = read_demonstration(self.logger.last)
            self.display.path(self.logger.last.stem, demo.positions)
        if event in ("reset", "teach", "hold", "prepare") and self.hand.to:
            self.hand = Hand()
        return "; ".join(line for line in lines if line)

    def handle(self, cmd: Command) -> None:
        """Carry out one command, answer its reply slot, log the outcome."""
        if cmd.hand is not None:
            self.hand = cmd.hand
            expires = cmd.source in EXPIRING  # a page that went away must not leave the arm pushed
            self.hand_until = time.monotonic() + self.cfg.mapping.hand_timeout if expires else float("inf")
            return
        try:
            line = self.dispatch(cmd.event, cmd.source)
        except Refused as err:
            self.say(cmd.source, f"refused: {err}", "warn")
            if cmd.reply is not None:
                cmd.reply.put((False, str(err)))
            return
        self.say(cmd.source, f"{cmd.event}: {line}")
        if cmd.reply is not None:
            cmd.reply.put((True, line))

    # ---------------------------------------------------------- simulation
    def goal(self, name: str) -> FloatArray | None:
        """T_base_tcp (4, 4) of a ``to`` hand's goal from the camera's estimates (None when unknown)."""
        from demo import teacher
        from pose.grasp import grasp_of_transform
        from pose.support import known_support_height

        T_tcp = self.world.tcp_pose()
        if name in ("pregrasp", "grasp") and self.frames.clamps:
            T = self.frames.clamps[nearest(np.array([c.T_base_clamp[:3, 3] for c in self.frames.clamps]), T_tcp[:3, 3])]
            support = float(known_support_height(T.T_base_clamp[None, :2, 3])[0])
            g = grasp_of_transform(T.T_base_clamp, support)
            return teacher.lifted(g, teacher.APPROACH_HEIGHT) if name == "pregrasp" else g
        if name == "lift":
            anchor = self.logger.last_close
            if anchor is None:  # nothing grasped: no goal to lift to
                return None
            g = T_tcp.copy()
            g[:3, 3] = anchor
            return teacher.lifted(g, teacher.LIFT_HEIGHT)
        if name == "drop" and self.frames.T_base_bin is not None:
            return teacher.drop_pose(self.frames.T_base_bin)
        return None

    def hand_wrench(self) -> FloatArray:
        """The wrench of the current hand (a guiding hand recomputes it from where the TCP is)."""
        if self.hand.to:
            goal = self.goal(self.hand.to)
            if goal is None:
                return np.zeros(6)
            goal = goal.copy()
            goal[:3, 3] += self.hand.offset
            return guide_wrench(self.world.tcp_pose(), goal, self.hand.speed, self.cfg.teach)
        if time.monotonic() > self.hand_until:
            self.hand = Hand()
        return self.hand.wrench

    def look(self) -> None:
        """Estimate the object frames from the camera (after a prepare arrived)."""
        self.vision_pending = False
        if self.estimator is None:
            self.say("vision", "no camera estimator: the demonstrations carry no object frames", "warn")
            return
        t0 = time.perf_counter()
        self.frames = self.estimator.estimate(self.world)
        self.logger.prepared(self.frames)
        s = self.frames.summary()
        errs = [c["error"]["translation_mm"] for c in s["clamps"] if c["error"]]
        bin_text = (
            "not seen" if s["T_base_bin"] is None else f"seen, {s['bin_error']['translation_mm']} mm from the truth"
        )
        median = float(np.median(errs)) if errs else float("nan")
        took = time.perf_counter() - t0
        self.say(
            "vision",
            f"{len(self.frames.clamps)} clamps (median {median:.1f} mm from the truth), bin {bin_text} ({took:.1f} s)",
        )

    def tick(self) -> None:
        """One control period: commands, control, physics, sampling."""
        while True:
            try:
                self.handle(self.commands.get_nowait())
            except queue.Empty:
                break
        self.robot.set_hand(self.hand_wrench())
        if self.robot.control() == "arrived":
            self.say("robot", "arrived: holding")
            if self.vision_pending:
                self.look()
        self.world.step(self.steps_per_tick)
        T = self.world.tcp_pose()
        self.logger.sample(float(self.world.time), T, self.robot.opening())
        self.ticks += 1
        if self.ticks % max(1, int(self.cfg.teach.control_hz / 10)) == 0:
            self.display.tcp(float(self.world.time), T[:3, 3])
        self.update_snapshot()

    def update_snapshot(self) -> None:
        """Refresh what :meth:`snapshot` returns (the simulation thread's view, for other threads)."""
        T = self.world.tcp_pose()
        from geometry.quaternions import quaternion_from_matrix

        snap = {
            "logger": self.logger.state,
            "robot": self.robot.mode,
            "time": round(float(self.world.time), 3),
            "tcp": {
                "position": np.round(T[:3, 3], 5).tolist(),
                "quaternion": np.round(quaternion_from_matrix(T[:3, :3]), 5).tolist(),
            },
            "gripper": round(self.robot.opening(), 5),
            "hand": np.round(self.robot.wrench, 3).tolist(),
            "samples": len(self.logger.take.t),
            "saved": [p.name for p in self.logger.saved],
            "vision_pending": self.vision_pending,
            "clamps_seen": len(self.frames.clamps),
            "clamps": [
                {
                    "position": np.round(c.T_base_clamp[:3, 3], 4).tolist(),
                    "yaw_deg": round(float(np.degrees(yaw_of(c.T_base_clamp))), 1),
                    "score": round(c.score, 2),
                    "category_id": c.category_id,
                }
                for c in self.frames.clamps
            ],
            "bin_seen": self.frames.T_base_bin is not None,
        }
        with self.lock:
            self._snapshot = snap

    def snapshot(self) -> dict[str, Any]:
        """The last state the simulation thread published (any thread)."""
        with self.lock:
            return dict(self._snapshot)

    # ----------------------------------------------------------- sessions
    def run_script(self, script: Script, capture_hz: float | None = None) -> None:
        """Run a script headless, as fast as the machine goes, until its last entry and every motion is done."""
        source = ScriptSource(script, self.commands)
        source.begin(float(self.world.time))
        hz = self.cfg.rerun_image_hz if capture_hz is None else capture_hz
        next_capture = float(self.world.time)
        while not (source.done and self.commands.empty() and self.robot.mode != "moving" and not self.vision_pending):
            source.feed(float(self.world.time))
            self.tick()
            if hz > 0 and self.display.rec is not None and self.world.time >= next_capture:
                self.display.camera(float(self.world.time), self.world.capture())
                next_capture += 1.0 / hz


def recorder_config(cfg: RecorderConfig, script: Script | None) -> RecorderConfig:
    """``cfg`` with the script's skill name, if it has one."""
    if script is not None and script.skill:
        return replace(cfg, logger=replace(cfg.logger, skill=script.skill))
    return cfg
