"""The Data Logger FSM: samples the TCP pose and the gripper opening, saves and shows demonstrations.

States and events: :data:`recorder.fsm.LOGGER_TABLE`.  Samples are taken at
:attr:`LoggerConfig.rate_hz` of simulated time while recording (not while
paused).  A save writes, for the stem ``<skill>_<NNN>`` (the next free number,
never an existing one):

- ``<stem>.csv`` + ``<stem>.json``: the demonstration in the learning
  package's format (:func:`learning.demonstrations.write_demonstration`), the
  object frames estimated from the camera (:mod:`recorder.vision`);
- ``<stem>.recording.json``: the gripper opening per sample, the events of the
  recording, the camera's estimates with the ground truth beside them (report only).

Everything is written into a temporary folder beside the output and moved in
with ``os.replace``, the ``.csv`` last: a reader globbing ``*.csv`` sees a
demonstration whole or not at all, and a kill loses nothing saved before.
"""

from __future__ import annotations

import abc
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.files import OutputExistsError, check_writable, temporary_dir_beside
from common.types import FloatArray
from geometry.quaternions import make_continuous, quaternion_from_matrix
from learning.demonstrations import Demonstration, read_demonstration, write_demonstration
from recorder.config import LoggerConfig
from recorder.fsm import LOGGER_TABLE, Machine
from recorder.vision import SceneFrames, demonstration_frames

SUFFIXES = (".recording.json", ".json", ".csv")
"""Files of one saved demonstration, in the order they are moved into place (the ``.csv`` last)."""


@dataclass
class Take:
    """The samples of the demonstration being recorded."""

    t: list[float] = field(default_factory=list)  # s, simulated time since start
    poses: list[FloatArray] = field(default_factory=list)  # T_base_tcp (4, 4)
    opening: list[float] = field(default_factory=list)  # m, distance between the fingers
    events: list[tuple[float, str]] = field(default_factory=list)  # (s since start, event)
    closed_at: FloatArray | None = None  # TCP position (3,) where the gripper closed (before or while recording)


def next_stem(folder: Path, skill: str) -> str:
    """``<skill>_<NNN>``: one past the highest number of a ``<skill>_*`` file in ``folder``."""
    used = [-1]
    for p in folder.glob(f"{skill}_*"):
        digits = p.name[len(skill) + 1 :].split(".")[0]
        if digits.isdigit():
            used.append(int(digits))
    return f"{skill}_{max(used) + 1:03d}"


def demonstration_of(take: Take, frames: dict[str, FloatArray], rate_hz: float, name: str) -> Demonstration:
    """The take as a :class:`Demonstration` (base frame), quaternions made sign-continuous."""
    poses = np.asarray(take.poses)
    quats = make_continuous(np.array([quaternion_from_matrix(T[:3, :3]) for T in poses]))
    return Demonstration(np.asarray(take.t), poses[:, :3, 3], quats, frames, rate_hz, name)


def save_take(folder: Path, stem: str, demo: Demonstration, extra: dict[str, Any]) -> Path:
    """Write the demonstration and its ``.recording.json`` as ``folder/<stem>.*`` (see the module docstring).

    Raises OutputExistsError, before anything is written, when any of the files exists.
    """
    targets = [folder / f"{stem}{s}" for s in SUFFIXES]
    for p in targets:
        check_writable(p, overwrite=False, what="demonstration file")
    tmp = temporary_dir_beside(folder / stem)
    try:
        write_demonstration(tmp / f"{stem}.csv", demo)
        (tmp / f"{stem}.recording.json").write_text(json.dumps(extra, indent=1) + "\n", encoding="utf-8")
        for p in targets:
            with open(tmp / p.name, "rb") as f:
                os.fsync(f.fileno())
            if p.exists():  # appeared meanwhile: keep it, lose nothing
                raise OutputExistsError(f"demonstration file {p} already exists")
            os.replace(tmp / p.name, p)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return targets[-1]


class DataLogger(abc.ABC):
    """The Data Logger's interface: the FSM's events and the sampling tick."""

    machine: Machine

    @property
    def state(self) -> str:
        """The FSM state."""
        return self.machine.state

    @abc.abstractmethod
    def handle(self, event: str, now: float) -> str:
        """Carry out a valid ``event`` at simulated time ``now`` (s); returns a log line."""

    @abc.abstractmethod
    def sample(self, now: float, T_base_tcp: FloatArray, opening: float) -> None:
        """Offer one sample (called every control tick); kept when recording and due."""


class DemonstrationLogger(DataLogger):
    """The Data Logger of the simulated workstation, saving into ``folder``."""

    def __init__(self, folder: Path, cfg: LoggerConfig) -> None:
        self.folder = Path(folder)
        self.cfg = cfg
        self.machine = Machine("logger", LOGGER_TABLE, "idle")
        self.frames = SceneFrames()
        self.take = Take()
        self.started = 0.0
        self.next_due = 0.0
        self.saved: list[Path] = []
        self.last: Path | None = None
        self.last_close: FloatArray | None = None  # TCP position (3,) where the gripper last closed, None once opened

    def prepared(self, frames: SceneFrames) -> None:
        """The frames the camera saw at prepare."""
        self.frames = frames

    def note(self, now: float, event: str) -> None:
        """Remember an event of the recording (the robot's too) with its time."""
        if self.state in ("recording", "paused"):
            self.take.events.append((round(now - self.started, 6), event))

    def handle(self, event: str, now: float) -> str:
        self.machine.check(event)
        line = ""
        if event == "start":
            self.take, self.started, self.next_due = Take(closed_at=self.last_close), now, now
            line = f"recording at {self.cfg.rate_hz:g} Hz"
        elif event == "stop":
            line = f"stopped: {len(self.take.t)} samples, {self.duration():.2f} s"
        elif event == "save":
            if len(self.take.t) < 2:
                raise ValueError(f"nothing to save: {len(self.take.t)} samples (record at least 2)")
            path = self.save()
            line = f"saved {path.name} ({len(self.take.t)} samples)"
        elif event == "discard":
            line = f"discarded {len(self.take.t)} samples"
            self.take = Take()
        elif event == "visualise":
            written = self.visualise()
            line = "wrote " + ", ".join(p.name for p in written) if written else "the views exist already: kept"
        self.note(now, event)
        self.machine.fire(event)
        return line or f"-> {self.state}"

    def duration(self) -> float:
        """Length of the take (s)."""
        return self.take.t[-1] - self.take.t[0] if self.take.t else 0.0

    def sample(self, now: float, T_base_tcp: FloatArray, opening: float) -> None:
        if self.state != "recording" or now + 1e-9 < self.next_due:
            return
        self.take.t.append(round(now - self.started, 9))
        self.take.poses.append(np.asarray(T_base_tcp, dtype=np.float64).copy())
        self.take.opening.append(float(opening))
        self.next_due += 1.0 / self.cfg.rate_hz
        while self.next_due <= now + 1e-9:  # resumed after a pause: keep the grid
            self.next_due += 1.0 / self.cfg.rate_hz

    def gripper(self, closed: bool, T_base_tcp: FloatArray) -> None:
        """The gripper closed (or opened) now: remember where it closed (the grasped clamp's frame is chosen by it)."""
        self.last_close = np.asarray(T_base_tcp, dtype=np.float64)[:3, 3].copy() if closed else None
        if closed and self.state in ("recording", "paused") and self.take.closed_at is None:
            self.take.closed_at = self.last_close

    def save(self) -> Path:
        """Save the take (see the module docstring); returns the ``.csv`` path."""
        self.folder.mkdir(parents=True, exist_ok=True)
        stem = next_stem(self.folder, self.cfg.skill)
        anchor = self.take.closed_at if self.take.closed_at is not None else self.take.poses[-1][:3, 3]
        frames = demonstration_frames(self.frames, anchor, self.take.poses[0])
        demo = demonstration_of(self.take, frames, self.cfg.rate_hz, stem)
        extra = {
            "format": "tidybot-recording",
            "version": 1,
            "demonstration": f"{stem}.csv",
            "t": self.take.t,
            "gripper_opening": [round(v, 6) for v in self.take.opening],
            "events": self.take.events,
            "closed_at": None if self.take.closed_at is None else self.take.closed_at.round(6).tolist(),
            "vision": self.frames.summary(),
        }
        path = save_take(self.folder, stem, demo, extra)
        self.saved.append(path)
        self.last = path
        return path

    def visualise(self) -> list[Path]:
        """A PNG plot and a rerun recording of the last saved demonstration (``<stem>.png``, ``<stem>.rrd``)."""
        if self.last is None:
            raise ValueError("no saved demonstration to visualise")
        return write_views(self.last)


def write_views(csv_path: Path) -> list[Path]:
    """``<stem>.png`` and ``<stem>.rrd`` of a saved demonstration (existing ones are kept, not replaced)."""
    from common.recording import rerun_recording

    demo, _ = read_demonstration(csv_path)
    extra = json.loads(csv_path.with_suffix(".recording.json").read_text(encoding="utf-8"))
    opening = np.asarray(extra["gripper_opening"], dtype=np.float64)
    png, rrd = csv_path.with_suffix(".png"), csv_path.with_suffix(".rrd")
    out = []
    if not png.exists():
        plot_demonstration(png, demo, opening)
        out.append(png)
    if not rrd.exists():
        import rerun as rr

        with rerun_recording(rrd, "tidybot-recorder", overwrite=False) as rec:
            rec.log("world/path", rr.LineStrips3D([demo.positions]), static=True)
            for name, T in demo.frames.items():
                rec.log(f"world/frames/{name}", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
            for i in range(0, len(demo), max(1, len(demo) // 200)):
                rec.set_time("t", duration=float(demo.t[i]))
                rec.log("world/tcp", rr.Points3D([demo.positions[i]], radii=0.006))
                rec.log("gripper/opening", rr.Scalars(float(opening[i])))
        out.append(rrd)
    return out


def plot_demonstration(path: Path, demo: Demonstration, opening: FloatArray) -> None:
    """PNG: TCP position against time, the gripper opening, the path from above and from the side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from common.files import atomic_path

    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    for k, label in enumerate("xyz"):
        ax[0, 0].plot(demo.t, demo.positions[:, k], label=label)
    ax[0, 0].set(xlabel="t (s)", ylabel="TCP position (m)", title=demo.name)
    ax[0, 0].legend()
    ax[0, 1].plot(demo.t, opening * 1000.0)
    ax[0, 1].set(xlabel="t (s)", ylabel="gripper opening (mm)")
    for a, (i, j), lab in ((ax[1, 0], (0, 1), "top view"), (ax[1, 1], (0, 2), "side view")):
        a.plot(demo.positions[:, i], demo.positions[:, j], "-")
        a.plot(*demo.positions[0, [i, j]], "go", label="start")
        for name, T in demo.frames.items():
            a.plot(T[i, 3], T[j, 3], "x", label=name)
        a.set(xlabel="xyz"[i] + " (m)", ylabel="xyz"[j] + " (m)", title=lab)
        a.set_aspect("equal", adjustable="datalim")
        a.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path, overwrite=False) as tmp:
        fig.savefig(tmp, format="png", dpi=80)
    plt.close(fig)
