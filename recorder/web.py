"""The web GUI: a Starlette app served by uvicorn, the simulation in a thread of its own.

HTTP API (JSON bodies; see README, "Recording demonstrations"):

- ``GET /``: the page; ``GET /frame.jpg``: the latest live camera frame (header ``X-Frame``: its number);
- ``GET /state``: ``logger``, ``robot``, ``tcp`` {position, quaternion}, ``saved``, ``log``, ``view_fps`` ...;
- ``GET /mapping``: the input mapping and the events;
- ``POST /event`` ``{"event": NAME}``: 200 done, 409 refused now (message), 400 unknown or malformed;
- ``POST /hand`` ``{"force": [fx, fy, fz], "torque": [tx, ty, tz]}``: the hand wrench (N, N m, base frame),
  dropped to zero when not refreshed within ``hand_timeout`` s;
- ``POST /key`` ``{"key": KEY, "down": true|false}``: a key of the mapping (hand axis or event);
- ``POST /keys`` ``{"seq": N, "held": [KEY, ...]}``: the hand keys held now (the page's, ``seq`` its clock in
  ms; a request with a lower ``seq`` than one already seen is ignored, so requests that overtake each other
  undo nothing).
"""

from __future__ import annotations

import json
import queue
import socket
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Route

from common.errors import InputError
from recorder.config import RecorderConfig
from recorder.inputs import EVENTS, Command, Hand, key_wrench
from recorder.session import DemoRecorder

STATIC = Path(__file__).resolve().parent / "static"
REPLY_TIMEOUT = 60.0
"""Seconds a request waits for the simulation thread's answer (a prepare's camera look takes seconds)."""


class LiveView:
    """A small camera at the workstation camera's pose, rendered for the page (JPEG), at most ``hz`` per second."""

    def __init__(self, world: Any, size: tuple[int, int], hz: float) -> None:
        from sim import workcell as wc
        from sim.render_sapien import add_camera

        model = wc.CameraModel(
            width=size[0], height=size[1], fovy_deg=world.model.fovy_deg, near=world.model.near, far=world.model.far
        )
        self.camera = add_camera(world.scene, "live_view", model, wc.workstation_camera_pose())
        self.world = world
        self.period = 1.0 / hz
        self.jpeg = b""
        self.frame = 0
        self.last = 0.0
        self.times: list[float] = []

    def due(self) -> bool:
        """True when a new frame is due (wall time)."""
        return time.monotonic() - self.last >= self.period

    def render(self) -> None:
        """Render and encode one frame (simulation thread)."""
        from sim.render_sapien import read_rgb

        self.last = time.monotonic()
        self.world.scene.update_render()
        self.camera.take_picture()
        ok, buf = cv2.imencode(
            ".jpg", cv2.cvtColor(read_rgb(self.camera), cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80]
        )
        if ok:
            self.jpeg, self.frame = buf.tobytes(), self.frame + 1
            self.times = [t for t in self.times if self.last - t < 2.0] + [self.last]

    def fps(self) -> float:
        """Frames rendered per second over the last 2 s."""
        if len(self.times) < 2:
            return 0.0
        return (len(self.times) - 1) / max(self.times[-1] - self.times[0], 1e-6)


class SimThread:
    """Runs the recorder in real time: ticks paced by the wall clock, the live view rendered when due."""

    def __init__(self, rec: DemoRecorder, view: LiveView) -> None:
        self.rec = rec
        self.view = view
        self.stop = threading.Event()
        self.error = ""
        self.clock: list[tuple[float, float]] = []  # (wall s, simulated s) over the last 2 s
        self.thread = threading.Thread(target=self.loop, name="simulation", daemon=True)

    def realtime(self) -> float:
        """Simulated seconds per wall second over the last 2 s (1: real time)."""
        clock = list(self.clock)
        if len(clock) < 2 or clock[-1][0] - clock[0][0] < 1e-6:
            return 0.0
        return (clock[-1][1] - clock[0][1]) / (clock[-1][0] - clock[0][0])

    def loop(self) -> None:
        rec = self.rec
        period = 1.0 / rec.cfg.teach.control_hz
        next_capture = float(rec.world.time)
        wall0, sim0 = time.monotonic(), float(rec.world.time)
        try:
            while not self.stop.is_set():
                behind = (time.monotonic() - wall0) - (float(rec.world.time) - sim0)
                if behind < 0:
                    time.sleep(min(-behind, period))
                    continue
                if behind > 0.5:  # a camera look or a slow machine: do not rush to catch up
                    wall0 += behind - 0.5
                rec.tick()
                now = time.monotonic()
                self.clock = [c for c in self.clock if now - c[0] < 2.0] + [(now, float(rec.world.time))]
                if self.view.due():
                    self.view.render()
                if rec.world.time >= next_capture and rec.display.rec is not None:
                    rec.display.camera(float(rec.world.time), rec.world.capture())
                    next_capture = float(rec.world.time) + 1.0 / rec.cfg.rerun_image_hz
        except Exception as err:  # shown on the page and in the terminal; the server keeps answering
            self.error = f"{type(err).__name__}: {err}"
            rec.say("recorder", f"simulation stopped: {self.error}", "warn")
            raise


def state_of(rec: DemoRecorder, view: LiveView, sim: SimThread) -> dict[str, Any]:
    """``GET /state``."""
    extra = {"view_fps": round(view.fps(), 2), "frame": view.frame, "realtime": round(sim.realtime(), 3)}
    return {**rec.snapshot(), "log": rec.display.recent(60), **extra, "error": sim.error}


class Api:
    """The HTTP handlers of one recorder (the routes are in :func:`build_app`).

    ``held`` is the set of hand keys held now; ``last_seq`` the newest ``POST /keys`` clock seen.
    """

    def __init__(self, rec: DemoRecorder, view: LiveView, sim: SimThread) -> None:
        self.rec, self.view, self.sim = rec, view, sim
        self.mapping = rec.cfg.mapping
        self.held: set[str] = set()
        self.last_seq = -1.0

    async def index(self, request: Request) -> Response:
        return FileResponse(STATIC / "index.html")

    async def state(self, request: Request) -> Response:
        return JSONResponse(state_of(self.rec, self.view, self.sim))

    async def frame(self, request: Request) -> Response:
        if not self.view.jpeg:
            return JSONResponse({"message": "no camera frame yet"}, 503)
        headers = {"X-Frame": str(self.view.frame), "Cache-Control": "no-store"}
        return Response(self.view.jpeg, media_type="image/jpeg", headers=headers)

    async def get_mapping(self, request: Request) -> Response:
        return JSONResponse({"mapping": self.mapping.to_dict(), "events": list(EVENTS)})

    async def event(self, request: Request) -> Response:
        try:
            data = await json_body(request)
        except InputError as err:
            return JSONResponse({"ok": False, "message": str(err)}, 400)
        return self.event_response(data.get("event"), "gui")

    async def hand(self, request: Request) -> Response:
        try:
            data = await json_body(request)
            if set(data) - {"force", "torque"}:
                raise InputError(f"hand takes force and torque, got {sorted(data)}")
            parts = [np.asarray(data.get(k, [0, 0, 0]), dtype=np.float64) for k in ("force", "torque")]
            if any(p.shape != (3,) or not np.all(np.isfinite(p)) for p in parts):
                raise InputError("force and torque must be lists of 3 finite numbers")
        except (InputError, ValueError, TypeError) as err:
            return JSONResponse({"ok": False, "message": str(err)}, 400)
        self.rec.submit(Command("gui", hand=Hand(wrench=np.concatenate(parts))))
        return JSONResponse({"ok": True})

    async def key(self, request: Request) -> Response:
        try:
            data = await json_body(request)
        except InputError as err:
            return JSONResponse({"ok": False, "message": str(err)}, 400)
        k, down = str(data.get("key", "")).lower(), bool(data.get("down", True))
        if k in self.mapping.keys_hand:
            if down:
                self.held.add(k)
            else:
                self.held.discard(k)
            return self.hand_keys()
        if k in self.mapping.keys_event:
            return self.event_response(self.mapping.keys_event[k], "keyboard") if down else JSONResponse({"ok": True})
        return JSONResponse({"ok": False, "message": f"key {k!r} is not mapped"}, 400)

    async def keys(self, request: Request) -> Response:
        # the page's hand keys: the whole held set, numbered, so that a late request never undoes a newer one
        try:
            data = await json_body(request)
            seq, names = data.get("seq"), data.get("held")
            if isinstance(seq, bool) or not isinstance(seq, (int, float)) or not isinstance(names, list):
                raise InputError('expected {"seq": N, "held": [keys]}')
            unknown = [k for k in names if k not in self.mapping.keys_hand]
            if unknown:
                raise InputError(f"keys {unknown} do not drive the hand")
        except InputError as err:
            return JSONResponse({"ok": False, "message": str(err)}, 400)
        if seq <= self.last_seq:
            return JSONResponse({"ok": True, "held": sorted(self.held)})
        self.last_seq = seq
        self.held = set(names)
        return self.hand_keys()

    def hand_keys(self) -> JSONResponse:
        """Send the wrench of the held keys to the hand."""
        self.rec.submit(Command("keyboard", hand=Hand(wrench=key_wrench(self.held, self.mapping))))
        return JSONResponse({"ok": True, "held": sorted(self.held)})

    def event_response(self, event: Any, source: str) -> JSONResponse:
        """Submit ``event`` and wait for the simulation's answer: 200 done, 409 refused, 400 unknown."""
        if not isinstance(event, str) or event not in EVENTS:
            message = f"unknown event {event!r}; expected one of {', '.join(EVENTS)}"
            return JSONResponse({"ok": False, "message": message}, 400)
        reply: queue.Queue[tuple[bool, str]] = queue.Queue()
        self.rec.submit(Command(source, event=event, reply=reply))
        try:
            ok, message = reply.get(timeout=REPLY_TIMEOUT)
        except queue.Empty:
            return JSONResponse({"ok": False, "message": "the simulation did not answer"}, 503)
        return JSONResponse({"ok": ok, "message": message, "state": self.rec.snapshot()}, 200 if ok else 409)


async def json_body(request: Request) -> dict[str, Any]:
    """The request's JSON object; InputError otherwise."""
    try:
        data = json.loads(await request.body())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise InputError("the body must be a JSON object") from None
    if not isinstance(data, dict):
        raise InputError("the body must be a JSON object")
    return data


def build_app(rec: DemoRecorder, view: LiveView, sim: SimThread) -> Starlette:
    """The Starlette application of one recorder."""
    api = Api(rec, view, sim)
    routes = [Route("/", api.index), Route("/state", api.state), Route("/frame.jpg", api.frame)]
    routes.append(Route("/mapping", api.get_mapping))
    for path, fn in (("/event", api.event), ("/hand", api.hand), ("/key", api.key), ("/keys", api.keys)):
        routes.append(Route(path, fn, methods=["POST"]))
    return Starlette(routes=routes)


def check_port(host: str, port: int) -> None:
    """InputError when ``host:port`` cannot be listened on (in use, not an address of this machine)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as err:
            raise InputError(f"cannot listen on {host}:{port} ({err.strerror}); pick another --port") from None


class Server:
    """The recorder, its simulation thread and the HTTP server, startable in a thread (tests) or the foreground."""

    def __init__(self, rec: DemoRecorder, host: str, port: int) -> None:
        import uvicorn

        check_port(host, port)
        self.rec = rec
        self.view = LiveView(rec.world, rec.cfg.view_size, rec.cfg.view_hz)
        self.sim = SimThread(rec, self.view)
        self.app = build_app(rec, self.view, self.sim)
        self.server = uvicorn.Server(uvicorn.Config(self.app, host=host, port=port, log_level="warning"))
        self.url = f"http://{host}:{port}"
        self.thread: threading.Thread | None = None

    def start_inputs(self) -> None:
        """The simulation thread, and a SpaceMouse if one is attached (otherwise one line says so)."""
        from recorder.inputs import start_spacemouse

        self.sim.thread.start()
        start_spacemouse(
            self.rec.commands, self.rec.cfg.mapping, lambda text: self.rec.say("input", text), self.sim.stop
        )

    def start(self) -> None:
        """Start the simulation and serve in a background thread; returns once the server listens."""
        self.start_inputs()
        self.thread = threading.Thread(target=self.server.run, name="http", daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started and time.monotonic() < deadline:
            time.sleep(0.05)

    def run(self) -> None:
        """Serve in the foreground until Ctrl-C."""
        self.start_inputs()
        self.rec.say("recorder", f"open {self.url} in a browser")
        try:
            self.server.run()
        finally:
            self.stop()

    def stop(self) -> None:
        """Stop serving and the simulation."""
        self.server.should_exit = True
        if self.thread is not None:
            self.thread.join(10)
        self.sim.stop.set()
        if self.sim.thread.is_alive():
            self.sim.thread.join(10)


def serve(cfg: RecorderConfig, out: Path, calibration: Path | None, host: str, port: int) -> None:
    """``python -m recorder gui``."""
    from recorder.app import recorder_session

    check_port(host, port)
    with recorder_session(cfg, out, calibration) as rec:
        Server(rec, host, port).run()
