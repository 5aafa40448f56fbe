"""The web GUI: its HTTP API, and the page driven in a real browser (Debian's chromium through Playwright)."""

from __future__ import annotations

import json
import socket
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from learning.demonstrations import read_demonstration
from recorder.config import RecorderConfig
from recorder.display import InformationDisplay
from recorder.session import DemoRecorder
from recorder.web import Server, check_port

pytestmark = pytest.mark.slow  # a live world, the camera calibrated
CHROMIUM = Path("/usr/bin/chromium")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("gui")


@pytest.fixture(scope="module")
def server(world: Any, estimator: Any, out: Path) -> Iterator[Server]:
    rec = DemoRecorder(world, estimator, out, RecorderConfig(calibration_poses=6), InformationDisplay(None))
    srv = Server(rec, "127.0.0.1", free_port())
    srv.start()
    yield srv
    srv.stop()


def call(srv: Server, path: str, body: Any = None, raw: bytes | None = None) -> tuple[int, Any]:
    data = raw if raw is not None else None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(srv.url + path, data=data, method="GET" if data is None else "POST")
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def test_http_api_answers_200_409_400(server: Server) -> None:
    status, state = call(server, "/state")
    assert status == 200 and {"logger", "robot", "tcp", "saved", "log"} <= set(state)
    assert state["logger"] == "idle" and len(state["tcp"]["position"]) == 3 and len(state["tcp"]["quaternion"]) == 4
    status, reply = call(server, "/event", {"event": "save"})
    assert status == 409 and reply["message"] == "logger: 'save' is not accepted in state 'idle' (accepted: prepare)"
    assert call(server, "/event", {"event": "fly"})[0] == 400
    assert call(server, "/event", raw=b"{not json")[0] == 400
    assert call(server, "/hand", {"force": [1, 2]})[0] == 400
    assert call(server, "/key", {"key": "F13"})[0] == 400
    assert call(server, "/keys", {"seq": 5, "held": ["w"]})[1]["held"] == ["w"]
    assert call(server, "/keys", {"seq": 4, "held": []})[1]["held"] == ["w"]  # older: ignored
    assert call(server, "/keys", {"seq": 6, "held": []})[1]["held"] == []
    assert call(server, "/keys", {"seq": 7, "held": ["enter"]})[0] == 400
    status, reply = call(server, "/event", {"event": "hold"})
    assert status == 200 and reply["message"] == "holding (position control)"
    assert call(server, "/hand", {"force": [0, 0, 0], "torque": [0, 0, 0]})[0] == 200
    status, m = call(server, "/mapping")
    assert status == 200 and m["mapping"]["keys_event"]["p"] == "prepare" and "visualise" in m["events"]
    assert call(server, "/state")[1]["logger"] == "idle"


def test_a_port_in_use_is_refused(server: Server) -> None:
    from common.errors import InputError

    port = int(server.url.rsplit(":", 1)[1])
    with pytest.raises(InputError, match=f"cannot listen on 127.0.0.1:{port}"):
        check_port("127.0.0.1", port)


def hold_key(page: Any, srv: Server, key: str, axis: int, distance: float, timeout: float = 20.0) -> None:
    """Hold ``key`` in the page until the TCP moved ``distance`` (m) along ``axis`` (or ``timeout`` s passed)."""
    start = srv.rec.snapshot()["tcp"]["position"][axis]
    page.keyboard.down(key)
    deadline = time.monotonic() + timeout
    while srv.rec.snapshot()["tcp"]["position"][axis] - start < distance and time.monotonic() < deadline:
        time.sleep(0.02)
    page.keyboard.up(key)


@pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian's chromium is not installed (make setup installs it)")
def test_record_a_demonstration_in_the_browser(server: Server, out: Path) -> None:
    from playwright.sync_api import expect, sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=["--no-sandbox"])
        page = browser.new_page()
        page.goto(server.url)
        # the live camera: frames arrive and the page counts at least 5 a second
        expect(page.locator("#btn-prepare")).to_be_visible()
        page.wait_for_function("Number(document.getElementById('frame').textContent) > 3", timeout=20000)
        time.sleep(2.5)
        fps = float(page.locator("#fps").text_content() or 0)
        realtime = float(page.locator("#realtime").text_content() or 0)
        print(f"camera view in the browser: {fps:.1f} frames/s, simulation at {realtime:.2f} x real time")
        assert fps >= 5.0
        # the frame shown is the 320-pixel render (a frame being swapped in has no size for a moment)
        page.wait_for_function("document.getElementById('camera').naturalWidth === 320", timeout=10000)
        expect(page.locator("#mapping")).to_contain_text("hand +fz (10 N)")
        page.click("#btn-prepare")
        expect(page.locator("#logger")).to_have_text("prepared")
        expect(page.locator("#vision")).to_contain_text("clamps, bin seen", timeout=60000)
        # the camera's estimates are listed, so a person knows where to steer the hand
        n_seen = int((page.locator("#vision").text_content() or "0").split()[0])
        expect(page.locator("#clamps tr.clamp")).to_have_count(n_seen)
        _, state = call(server, "/state")
        assert len(state["clamps"]) == n_seen > 0 and {"position", "yaw_deg", "score", "category_id"} <= set(
            state["clamps"][0]
        )
        expect(page.locator("#robot")).to_have_text("hold")
        page.click("#btn-teach")
        expect(page.locator("#robot")).to_have_text("teach")
        page.click("#btn-start")
        expect(page.locator("#logger")).to_have_text("recording")
        page.click("#btn-save")  # refused while recording: the page says so
        expect(page.locator("#message")).to_contain_text("'save' is not accepted in state 'recording'")
        page.locator("body").click(position={"x": 5, "y": 5})
        # a person holds a key until the hand got where they wanted: up 5 cm, then 3 cm away from the base
        hold_key(page, server, "r", axis=2, distance=0.05)
        hold_key(page, server, "w", axis=0, distance=0.03)
        time.sleep(0.5)
        page.click("#btn-stop")
        expect(page.locator("#logger")).to_have_text("stopped")
        page.click("#btn-save")
        expect(page.locator("#saved li")).to_have_text(["pick_000.csv"])
        browser.close()
    demo, _ = read_demonstration(out / "pick_000.csv")
    d = demo.positions[-1] - demo.positions[0]
    v = np.diff(demo.positions, axis=0) / np.diff(demo.t)[:, None]
    print(f"browser demonstration: {demo.duration:.1f} s, moved {np.round(d, 3)} m")
    # the keys said: first up, then away from the base, each at 10 N / 100 N s/m = 0.1 m/s, nothing sideways
    up, out_ = v[:, 2] > 0.05, v[:, 0] > 0.05
    assert up.sum() >= 10 and out_.sum() >= 5
    assert np.flatnonzero(up).mean() < np.flatnonzero(out_).mean()
    np.testing.assert_allclose([np.median(v[up, 2]), np.median(v[out_, 0])], [0.1, 0.1], atol=0.012)
    assert d[2] > 0.05 and d[0] > 0.03 and abs(d[1]) < 0.005
    assert {"approach", "clamp", "bin", "carry"} <= set(demo.frames)
