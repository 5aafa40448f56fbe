"""The Robot Event Handler FSM: hold, teach (admittance), prepare / reset motions, the gripper.

Modes and events: :data:`recorder.fsm.ROBOT_TABLE`.  Everything the arm does
is physics: the handler only sets the PhysX joint drives' targets, once per
control period (:attr:`TeachConfig.control_hz`), and the world steps.

- hold: the targets are the joint positions measured when hold began;
- teach: the targets follow the admittance law of :mod:`recorder.controller`
  under the current hand wrench (zero wrench: they stay, the arm holds);
- prepare / reset: a minimum-jerk joint path to the start / home joints,
  tracked by the drives, then hold (``arrived``);
- open / close: the finger drives' targets.
"""

from __future__ import annotations

import abc
from typing import Any

import numpy as np

from common.types import FloatArray
from recorder.config import MotionConfig, TeachConfig
from recorder.controller import check_wrench, minimum_jerk_path, motion_duration, pinocchio_jacobian, teach_step
from recorder.fsm import ROBOT_TABLE, Machine
from sim import robot


class RobotEventHandler(abc.ABC):
    """The Robot Event Handler's interface."""

    machine: Machine

    @property
    def mode(self) -> str:
        """The FSM state: hold, teach or moving."""
        return self.machine.state

    @abc.abstractmethod
    def handle(self, event: str) -> str:
        """Carry out a valid ``event``; returns a log line."""

    @abc.abstractmethod
    def set_hand(self, wrench: FloatArray) -> None:
        """The virtual hand's wrench (6,) at the TCP, N and N m, base frame (acts in teach mode only)."""

    @abc.abstractmethod
    def control(self) -> str | None:
        """One control period's update of the drive targets; returns ``"arrived"`` when a motion ended."""


class SimPanda(RobotEventHandler):
    """The simulated Panda of a :class:`sim.world.World`."""

    def __init__(self, world: Any, teach: TeachConfig, motion: MotionConfig) -> None:
        self.world = world
        self.teach_cfg = teach
        self.motion_cfg = motion
        self.machine = Machine("robot", ROBOT_TABLE, "hold")
        self.limits = robot.joint_limits()[: robot.ARM_JOINTS]
        self.link_index = robot.find_link(world.robot, robot.TCP_LINK).get_index()
        self.wrench: FloatArray = np.zeros(6)
        self.q_target = self.arm_q()
        self.path: FloatArray | None = None  # (n, 7) joint targets, one per control tick
        self.path_i = 0
        self.settle_ticks = 0
        self.gripper = robot.FINGER_OPEN
        world.set_arm_targets(self.q_target)

    def arm_q(self) -> FloatArray:
        """Measured arm joint positions (7,) rad."""
        return np.asarray(self.world.qpos()[: robot.ARM_JOINTS], dtype=np.float64)

    def opening(self) -> float:
        """Measured distance between the fingers (m)."""
        return float(np.sum(self.world.qpos()[robot.ARM_JOINTS :]))

    def handle(self, event: str) -> str:
        self.machine.check(event)
        line = ""
        if event in ("hold", "teach"):
            self.path = None
            self.q_target = self.arm_q()  # from where the arm is, not where a pressed target went
            self.world.set_arm_targets(self.q_target)
            line = "holding (position control)" if event == "hold" else "teach mode: compliant, guide the hand"
        elif event in ("prepare", "reset"):
            goal = np.asarray(self.motion_cfg.start_qpos if event == "prepare" else self.motion_cfg.home_qpos)
            q0 = self.arm_q()
            dur = motion_duration(q0, goal, self.motion_cfg.joint_speed, self.motion_cfg.min_duration)
            self.path, _ = minimum_jerk_path(q0, goal, dur, 1.0 / self.teach_cfg.control_hz)
            self.path_i, self.settle_ticks = 0, int(round(self.motion_cfg.settle * self.teach_cfg.control_hz))
            self.set_fingers(robot.FINGER_OPEN)
            line = f"moving to the {'start pose' if event == 'prepare' else 'home pose'} ({dur:.1f} s)"
        elif event in ("open", "close"):
            self.set_fingers(robot.FINGER_OPEN if event == "open" else robot.FINGER_CLOSED)
            line = f"gripper {'opening' if event == 'open' else 'closing'}"
        self.machine.fire(event)
        return line

    def set_fingers(self, target: float) -> None:
        """Finger drive targets (m per finger)."""
        self.gripper = target
        self.world.set_gripper(target)

    def set_hand(self, wrench: FloatArray) -> None:
        self.wrench = check_wrench(wrench)

    def jacobian(self, q_arm: FloatArray) -> FloatArray:
        """TCP Jacobian (6, 7) at ``q_arm`` (7,)."""
        return pinocchio_jacobian(self.world.ik_model, self.link_index, q_arm)

    def control(self) -> str | None:
        if self.mode == "teach":
            q = teach_step(self.q_target, self.wrench, self.teach_cfg, self.limits, self.jacobian)
            if not np.array_equal(q, self.q_target):
                self.q_target = q
                self.world.set_arm_targets(q)
        elif self.mode == "moving" and self.path is not None:
            if self.path_i < len(self.path):
                self.q_target = self.path[self.path_i]
                self.world.set_arm_targets(self.q_target)
                self.path_i += 1
            elif self.settle_ticks > 0:
                self.settle_ticks -= 1
            else:
                self.path = None
                self.machine.fire("arrived")
                return "arrived"
        return None
