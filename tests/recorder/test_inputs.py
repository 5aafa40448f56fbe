"""Scripts, the queue's sources and the input mapping."""

from __future__ import annotations

import json
import queue
from pathlib import Path

import numpy as np
import pytest

from common.errors import InputError
from recorder.config import InputMapping, TeachConfig, check_mapping, load_mapping
from recorder.inputs import (
    EVENTS,
    Command,
    ScriptError,
    ScriptSource,
    guide_wrench,
    key_wrench,
    load_script,
    parse_script,
    spacemouse_wrench,
)

SHIPPED = Path(__file__).resolve().parents[2] / "recorder" / "scripts"


def test_shipped_scripts_parse() -> None:
    for path in sorted(SHIPPED.glob("*.json")):
        script = load_script(path)
        assert script.entries[0].event == "prepare"
        assert script.skill in ("pick", "place")


def test_parse_script_entries() -> None:
    s = parse_script({"skill": "lift", "entries": [
        {"t": 0, "event": "prepare"},
        {"t": 1.5, "hand": {"force": [0, 0, 5]}},
        {"t": 2.0, "hand": {"to": "grasp", "speed": 0.05, "offset": [0, 0, 0.01]}},
        {"t": 2.0, "hand": None},
    ]})  # fmt: skip
    assert s.skill == "lift" and s.duration == 2.0
    assert s.entries[0].event == "prepare" and s.entries[0].hand is None
    np.testing.assert_array_equal(s.entries[1].hand.wrench, [0, 0, 5, 0, 0, 0])  # type: ignore[union-attr]
    h = s.entries[2].hand
    assert h is not None and (h.to, h.speed, h.offset) == ("grasp", 0.05, (0.0, 0.0, 0.01))
    assert s.entries[3].hand is None


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ([], "script: expected an object with 'entries'"),
        ({"entries": []}, "script: entries must be a non-empty list"),
        ({"entries": [{"t": 0, "event": "fly"}]}, "script: entry 0: unknown event 'fly'; expected one of prepare,"),
        (
            {"entries": [{"t": 1, "event": "start"}, {"t": 0.5, "event": "stop"}]},
            r"script: entry 1: t must be a number >= the previous entry's \(1 s\), got 0.5",
        ),
        ({"entries": [{"t": 0, "event": "stop", "hand": None}]}, "script: entry 0: expected"),
        (
            {"entries": [{"t": 0, "hand": {"force": [1, 2]}}]},
            r"script: entry 0: force must be a list of 3 numbers, got \[1, 2\]",
        ),
        (
            {"entries": [{"t": 0, "hand": {"to": "moon"}}]},
            "script: entry 0: hand goal 'moon'; expected one of pregrasp",
        ),
        (
            {"entries": [{"t": 0, "hand": {"to": "grasp", "speed": 3}}]},
            r"speed must be a number in \(0, 0.5\] m/s, got 3",
        ),
        ({"skill": "../x", "entries": [{"t": 0, "event": "stop"}]}, "skill must be a name"),
    ],
)
def test_bad_scripts_are_refused_in_one_line(raw: object, message: str) -> None:
    with pytest.raises(ScriptError, match=message) as err:
        parse_script(raw)
    assert "\n" not in str(err.value)


def test_load_script_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    with pytest.raises(ScriptError, match=f"script {bad}: not valid JSON"):
        load_script(bad)
    with pytest.raises(ScriptError, match="no such file"):
        load_script(tmp_path / "missing.json")


def test_script_source_feeds_entries_when_due() -> None:
    q: queue.Queue[Command] = queue.Queue()
    entries = [{"t": 0.0, "event": "prepare"}, {"t": 1.0, "hand": {"force": [1, 0, 0]}}, {"t": 1.0, "hand": None}]
    src = ScriptSource(parse_script({"entries": entries}), q)
    src.begin(10.0)
    src.feed(10.0)
    assert [c.event for c in list(q.queue)] == ["prepare"]
    src.feed(10.99)
    assert q.qsize() == 1 and not src.done
    src.feed(11.0)
    items = list(q.queue)
    assert len(items) == 3 and src.done
    np.testing.assert_array_equal(items[1].hand.wrench, [1, 0, 0, 0, 0, 0])  # type: ignore[union-attr]
    np.testing.assert_array_equal(items[2].hand.wrench, np.zeros(6))  # type: ignore[union-attr]
    assert all(c.source == "script" for c in items)


def test_key_wrench_adds_the_held_keys() -> None:
    m = InputMapping()
    np.testing.assert_array_equal(key_wrench({"w", "r", "q", "x"}, m), [10, 0, 10, 0, 0, 0.5])
    np.testing.assert_array_equal(key_wrench({"w", "s"}, m), np.zeros(6))


def test_spacemouse_axes_scale_to_a_wrench() -> None:
    class State:
        x, y, z, roll, pitch, yaw = 1.0, -0.5, 0.0, 0.0, 0.0, 1.0

    np.testing.assert_allclose(spacemouse_wrench(State(), InputMapping()), [15, -7.5, 0, 0, 0, 0.8])


def test_guide_wrench_asks_for_the_capped_speed() -> None:
    cfg = TeachConfig()
    T, goal = np.eye(4), np.eye(4)
    goal[:3, 3] = [0.3, 0.0, -0.4]  # 0.5 m away: capped at 0.1 m/s
    np.testing.assert_allclose(guide_wrench(T, goal, 0.1, cfg), [6.0, 0, -8.0, 0, 0, 0], atol=1e-12)
    goal[:3, 3] = [0.01, 0.0, 0.0]  # near: gain 2/s -> 0.02 m/s -> 2 N
    np.testing.assert_allclose(guide_wrench(T, goal, 0.1, cfg), [2.0, 0, 0, 0, 0, 0], atol=1e-12)


def test_mapping_is_checked_and_loaded(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="key 'w' drives axis 'fw'"):
        check_mapping(InputMapping(keys_hand={"w": ("fw", 1.0)}), EVENTS)
    with pytest.raises(InputError, match="'k' sends unknown event 'jump'"):
        check_mapping(InputMapping(keys_event={"k": "jump"}), EVENTS)
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"keys_hand": {"i": ["fz", 1]}, "key_force": 4}))
    m = load_mapping(path, EVENTS)
    assert m.keys_hand == {"i": ("fz", 1.0)} and m.key_force == 4 and m.keys_event == InputMapping().keys_event
    assert m.to_dict()["keys_hand"] == {"i": ["fz", 1.0]}


def test_no_spacemouse_is_one_line_and_recording_goes_on() -> None:
    import threading

    from recorder.inputs import start_spacemouse

    said: list[str] = []
    q: queue.Queue[Command] = queue.Queue()
    thread = start_spacemouse(q, InputMapping(), said.append, threading.Event())
    try:
        import pyspacemouse  # type: ignore[import-not-found]  # noqa: F401
    except ImportError:
        assert said == ["SpaceMouse: pyspacemouse is not installed (pip install pyspacemouse); going on without it"]
        assert thread is None
    else:  # installed: a machine without a device says so
        if thread is None:
            assert len(said) == 1 and said[0].startswith("SpaceMouse: ") and "going on without it" in said[0]
    assert q.empty() or thread is not None
