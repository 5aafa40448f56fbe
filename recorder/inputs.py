"""The User Input Handler: one thread-safe queue of commands from the GUI, the keyboard, a SpaceMouse and scripts.

A :class:`Command` is an event (by name) or a hand wrench; every source puts
them on one ``queue.Queue`` and the Demo Recorder alone takes them off and
dispatches them, in order.  A command may carry a reply slot (a queue of one)
through which the dispatcher answers whether it was done (the HTTP API's
200 / 409).

Script files (JSON)::

    {"skill": "pick",                       # optional: file stem prefix of the saved demonstrations
     "entries": [
       {"t": 0.0, "event": "prepare"},       # t: simulated seconds since the script began, not decreasing
       {"t": 3.0, "hand": {"force": [0, 0, -5], "torque": [0, 0, 0]}},   # held until the next hand entry
       {"t": 5.0, "hand": {"to": "pregrasp", "speed": 0.1, "offset": [0, 0, 0]}},
       {"t": 9.0, "hand": null},             # let go of the arm
       {"t": 9.5, "event": "stop"}]}

A ``to`` hand is a virtual person guiding the arm: it pushes the TCP towards a
goal taken from the camera's estimates (:data:`GOALS`) with the wrench that
the admittance law turns into a speed-limited approach (:func:`guide_wrench`).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import InputError
from common.files import read_json_input
from common.types import FloatArray
from geometry.quaternions import log, quaternion_from_matrix
from recorder.config import HAND_AXES, InputMapping, TeachConfig

EVENTS = (
    "prepare", "start", "pause", "resume", "stop", "save", "discard", "reset", "visualise",
    "teach", "hold", "open", "close",
)  # fmt: skip
"""Every event a user can send (the logger's and the robot's; ``reset`` resets both, ``prepare`` too)."""
GOALS = ("pregrasp", "grasp", "lift", "drop")
"""Goals of a ``to`` hand: above the target clamp's grasp, the grasp, above where the gripper closed, over the bin."""
GUIDE_GAIN = 2.0
"""1/s: a ``to`` hand asks for ``GUIDE_GAIN x`` the remaining distance as speed (capped at its speed)."""
TURN_GAIN = 2.0
"""1/s: likewise for the remaining rotation."""


class ScriptError(InputError):
    """A malformed script file."""


@dataclass(frozen=True)
class Hand:
    """What a script's hand does: a constant wrench (6,), or guidance ``to`` a goal."""

    wrench: FloatArray = field(default_factory=lambda: np.zeros(6))
    to: str = ""
    speed: float = 0.1  # m/s, for ``to``
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, added to the goal's position (base frame)


@dataclass(frozen=True)
class Command:
    """One input: an ``event`` name, or a ``hand`` (wrench or guidance); ``source`` names who sent it."""

    source: str
    event: str = ""
    hand: Hand | None = None
    reply: queue.Queue[tuple[bool, str]] | None = None


@dataclass(frozen=True)
class Entry:
    """One line of a script: at ``t`` (s), an event or a hand (None: let go)."""

    t: float
    event: str = ""
    hand: Hand | None = None


@dataclass(frozen=True)
class Script:
    """A parsed script."""

    entries: tuple[Entry, ...]
    skill: str = ""

    @property
    def duration(self) -> float:
        """Time of the last entry (s)."""
        return self.entries[-1].t if self.entries else 0.0


def _vector(v: Any, where: str, what: str) -> FloatArray:
    arr = np.asarray(v, dtype=np.float64) if isinstance(v, list) else np.zeros(0)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ScriptError(f"{where}: {what} must be a list of 3 numbers, got {v!r}")
    return arr


def parse_hand(raw: Any, where: str) -> Hand | None:
    """A script's ``hand`` value: null, ``{"force", "torque"}`` or ``{"to", "speed", "offset"}``."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise ScriptError(f"{where}: hand must be an object or null, got {raw!r}")
    if "to" in raw:
        if set(raw) - {"to", "speed", "offset"}:
            raise ScriptError(f"{where}: a 'to' hand takes to, speed, offset; got {sorted(raw)}")
        if raw["to"] not in GOALS:
            raise ScriptError(f"{where}: hand goal {raw['to']!r}; expected one of {', '.join(GOALS)}")
        speed = raw.get("speed", 0.1)
        if not isinstance(speed, (int, float)) or not 0 < speed <= 0.5:
            raise ScriptError(f"{where}: speed must be a number in (0, 0.5] m/s, got {speed!r}")
        off = _vector(raw.get("offset", [0, 0, 0]), where, "offset")
        return Hand(to=raw["to"], speed=float(speed), offset=(float(off[0]), float(off[1]), float(off[2])))
    if not raw or set(raw) - {"force", "torque"}:
        raise ScriptError(f"{where}: hand takes force and/or torque (or to); got {sorted(raw)}")
    f = _vector(raw.get("force", [0, 0, 0]), where, "force")
    tau = _vector(raw.get("torque", [0, 0, 0]), where, "torque")
    return Hand(wrench=np.concatenate([f, tau]))


def parse_script(raw: Any, name: str = "script") -> Script:
    """Validate a script's JSON value (see the module docstring); ScriptError names the entry and the problem."""
    if not isinstance(raw, dict) or "entries" not in raw or set(raw) - {"entries", "skill"}:
        raise ScriptError(f"{name}: expected an object with 'entries' (and optionally 'skill')")
    skill = raw.get("skill", "")
    if not isinstance(skill, str) or (skill and not skill.replace("_", "").replace("-", "").isalnum()):
        raise ScriptError(f"{name}: skill must be a name of letters, digits, '_' or '-', got {skill!r}")
    if not isinstance(raw["entries"], list) or not raw["entries"]:
        raise ScriptError(f"{name}: entries must be a non-empty list")
    out, last = [], 0.0
    for i, e in enumerate(raw["entries"]):
        where = f"{name}: entry {i}"
        if (
            not isinstance(e, dict)
            or "t" not in e
            or len(set(e) & {"event", "hand"}) != 1
            or set(e) - {"t", "event", "hand"}
        ):
            raise ScriptError(f"{where}: expected {{'t': seconds, and 'event': NAME or 'hand': ...}}, got {e!r}")
        t = e["t"]
        if not isinstance(t, (int, float)) or not np.isfinite(t) or t < last:
            raise ScriptError(f"{where}: t must be a number >= the previous entry's ({last:g} s), got {t!r}")
        last = float(t)
        if "event" in e:
            if e["event"] not in EVENTS:
                raise ScriptError(f"{where}: unknown event {e['event']!r}; expected one of {', '.join(EVENTS)}")
            out.append(Entry(float(t), event=e["event"]))
        else:
            out.append(Entry(float(t), hand=parse_hand(e["hand"], where)))
    return Script(tuple(out), skill)


def load_script(path: Path) -> Script:
    """Read and validate a script file."""
    return parse_script(read_json_input(path, "script", ScriptError), f"script {Path(path)}")


class ScriptSource:
    """Feeds a script's entries into the queue as their time comes (simulated seconds since :meth:`begin`)."""

    def __init__(self, script: Script, commands: queue.Queue[Command]) -> None:
        self.script = script
        self.commands = commands
        self.i = 0
        self.t0 = 0.0

    def begin(self, now: float) -> None:
        """The script's time zero is ``now``."""
        self.t0 = now

    def feed(self, now: float) -> None:
        """Queue every entry due at ``now``."""
        while self.i < len(self.script.entries) and self.script.entries[self.i].t <= now - self.t0 + 1e-9:
            e = self.script.entries[self.i]
            self.commands.put(Command("script", event=e.event) if e.event else Command("script", hand=e.hand or Hand()))
            self.i += 1

    @property
    def done(self) -> bool:
        """True when every entry was queued."""
        return self.i >= len(self.script.entries)


def guide_wrench(T_tcp: FloatArray, T_goal: FloatArray, speed: float, cfg: TeachConfig) -> FloatArray:
    """The wrench (6,) a guiding hand applies to bring the TCP (4, 4) to ``T_goal`` (4, 4), base frame.

    It asks for the twist ``v = min(GUIDE_GAIN |e|, speed) e / |e|`` (and likewise for the rotation,
    capped at the teach mode's turn limit) and pushes with the wrench that the admittance law
    :func:`recorder.controller.admittance_twist` answers with exactly that twist.
    """
    e = np.asarray(T_goal)[:3, 3] - np.asarray(T_tcp)[:3, 3]
    dist = float(np.linalg.norm(e))
    v = e * min(GUIDE_GAIN, speed / dist) if dist > 1e-9 else np.zeros(3)
    r = log(quaternion_from_matrix(np.asarray(T_goal)[:3, :3] @ np.asarray(T_tcp)[:3, :3].T))
    ang = float(np.linalg.norm(r))
    w = r * min(TURN_GAIN, 0.5 * cfg.max_turn / ang) if ang > 1e-9 else np.zeros(3)
    return np.concatenate([v * cfg.linear_damping, w * cfg.angular_damping])


def key_wrench(held: set[str], mapping: InputMapping) -> FloatArray:
    """The hand wrench (6,) of the keys held now (lower-case ``KeyboardEvent.key`` values)."""
    w = np.zeros(6)
    for key in held:
        if key in mapping.keys_hand:
            axis, sign = mapping.keys_hand[key]
            k = HAND_AXES.index(axis)
            w[k] += sign * (mapping.key_force if k < 3 else mapping.key_torque)
    return w


def spacemouse_wrench(state: Any, mapping: InputMapping) -> FloatArray:
    """The hand wrench (6,) of a ``pyspacemouse`` state (axes x, y, z, roll, pitch, yaw in [-1, 1])."""
    axes = [float(getattr(state, a, 0.0)) for a in ("x", "y", "z", "roll", "pitch", "yaw")]
    return np.array(axes) * np.repeat([mapping.spacemouse_force, mapping.spacemouse_torque], 3)


def start_spacemouse(
    commands: queue.Queue[Command], mapping: InputMapping, say: Callable[[str], None], stop: threading.Event
) -> threading.Thread | None:
    """Read a SpaceMouse (``pyspacemouse``) in a thread: axes -> hand wrench, buttons -> events.

    Without the package or a device it says so in one line and returns None; recording goes on.
    """
    try:
        import pyspacemouse  # type: ignore[import-not-found]
    except ImportError:
        say("SpaceMouse: pyspacemouse is not installed (pip install pyspacemouse); going on without it")
        return None
    try:
        ok = pyspacemouse.open()
    except Exception as err:  # the library raises what hidapi raises
        say(f"SpaceMouse: cannot open a device ({type(err).__name__}: {err}); going on without it")
        return None
    if not ok:
        say("SpaceMouse: no device found; going on without it")
        return None

    def loop() -> None:
        pressed: list[int] = []
        while not stop.wait(0.02):
            state = pyspacemouse.read()
            commands.put(Command("spacemouse", hand=Hand(wrench=spacemouse_wrench(state, mapping))))
            buttons = list(getattr(state, "buttons", []))
            for i, b in enumerate(buttons):
                if b and not (i < len(pressed) and pressed[i]) and i < len(mapping.spacemouse_buttons):
                    commands.put(Command("spacemouse", event=mapping.spacemouse_buttons[i]))
            pressed = buttons

    thread = threading.Thread(target=loop, name="spacemouse", daemon=True)
    thread.start()
    say("SpaceMouse: reading the device")
    return thread
