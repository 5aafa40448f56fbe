"""Every transition of both machines, valid and invalid, against the thesis' lists."""

from __future__ import annotations

import itertools

import pytest

from recorder.fsm import (
    LOGGER_EVENTS,
    LOGGER_STATES,
    LOGGER_TABLE,
    ROBOT_EVENTS,
    ROBOT_STATES,
    ROBOT_TABLE,
    InvalidTransition,
    Machine,
    check_table,
    next_state,
)

# written out again here, independently of the module: (state, event) -> next state
LOGGER_VALID = {
    ("idle", "prepare"): "prepared",
    ("prepared", "prepare"): "prepared",
    ("prepared", "start"): "recording",
    ("prepared", "reset"): "idle",
    ("recording", "pause"): "paused",
    ("recording", "stop"): "stopped",
    ("paused", "resume"): "recording",
    ("paused", "stop"): "stopped",
    ("stopped", "save"): "saved",
    ("stopped", "discard"): "discarded",
    ("saved", "visualise"): "saved",
    ("saved", "prepare"): "prepared",
    ("saved", "reset"): "idle",
    ("discarded", "prepare"): "prepared",
    ("discarded", "reset"): "idle",
}
ROBOT_VALID = {
    ("hold", "hold"): "hold",
    ("hold", "teach"): "teach",
    ("hold", "prepare"): "moving",
    ("hold", "reset"): "moving",
    ("hold", "open"): "hold",
    ("hold", "close"): "hold",
    ("teach", "hold"): "hold",
    ("teach", "teach"): "teach",
    ("teach", "prepare"): "moving",
    ("teach", "reset"): "moving",
    ("teach", "open"): "teach",
    ("teach", "close"): "teach",
    ("moving", "arrived"): "hold",
    ("moving", "hold"): "hold",
}
LOGGER_PAIRS = list(itertools.product(LOGGER_STATES, LOGGER_EVENTS))
ROBOT_PAIRS = list(itertools.product(ROBOT_STATES, ROBOT_EVENTS))


def test_the_tables_are_the_lists() -> None:
    assert dict(LOGGER_TABLE) == LOGGER_VALID
    assert dict(ROBOT_TABLE) == ROBOT_VALID
    assert len(LOGGER_PAIRS) == 63 and len(ROBOT_PAIRS) == 21


@pytest.mark.parametrize(("state", "event"), LOGGER_PAIRS)
def test_logger_transition(state: str, event: str) -> None:
    m = Machine("logger", LOGGER_TABLE, state)
    if (state, event) in LOGGER_VALID:
        assert m.fire(event) == LOGGER_VALID[(state, event)]
    else:
        with pytest.raises(InvalidTransition, match=f"logger: '{event}' is not accepted in state '{state}'"):
            m.fire(event)
        assert m.state == state


@pytest.mark.parametrize(("state", "event"), ROBOT_PAIRS)
def test_robot_transition(state: str, event: str) -> None:
    m = Machine("robot", ROBOT_TABLE, state)
    if (state, event) in ROBOT_VALID:
        assert m.fire(event) == ROBOT_VALID[(state, event)]
    else:
        with pytest.raises(InvalidTransition, match=f"robot: '{event}' is not accepted in state '{state}'"):
            m.fire(event)
        assert m.state == state


def test_refusal_names_what_is_accepted() -> None:
    with pytest.raises(InvalidTransition) as err:
        next_state(LOGGER_TABLE, "recording", "save", "logger")
    assert str(err.value) == "logger: 'save' is not accepted in state 'recording' (accepted: pause, stop)"


def test_check_table_refuses_unknown_states() -> None:
    with pytest.raises(ValueError, match="leaves the states"):
        check_table({("idle", "fly"): "idle"}, LOGGER_STATES, LOGGER_EVENTS)
