"""Finite-state machines as transition tables: the Data Logger's and the Robot Event Handler's.

A table maps ``(state, event) -> next state``; a pair absent from it is an
invalid transition, refused with :class:`InvalidTransition` and no change.
"""

from __future__ import annotations

from collections.abc import Mapping

Table = Mapping[tuple[str, str], str]
"""``(state, event) -> next state``."""

LOGGER_STATES = ("idle", "prepared", "recording", "paused", "stopped", "saved", "discarded")
"""States of the Data Logger."""
LOGGER_EVENTS = ("prepare", "start", "pause", "resume", "stop", "save", "discard", "reset", "visualise")
"""Events of the Data Logger."""
LOGGER_TABLE: Table = {
    ("idle", "prepare"): "prepared",
    ("prepared", "prepare"): "prepared",  # prepare again: back to the start pose, the frames estimated anew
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
"""The Data Logger's transitions: a stopped demonstration must be saved or discarded before anything else."""

ROBOT_STATES = ("hold", "teach", "moving")
"""Modes of the Robot Event Handler: position control, compliant teach mode, a prepare / reset motion."""
ROBOT_EVENTS = ("hold", "teach", "prepare", "reset", "open", "close", "arrived")
"""Events of the Robot Event Handler (``arrived`` is internal: a motion ended)."""
ROBOT_TABLE: Table = {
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
    ("moving", "hold"): "hold",  # stop the motion where the arm is
}
"""The Robot Event Handler's transitions."""


class InvalidTransition(ValueError):
    """An event that the machine's current state does not accept."""


def check_table(table: Table, states: tuple[str, ...], events: tuple[str, ...]) -> Table:
    """Refuse a table naming a state or event outside ``states`` / ``events`` (ValueError)."""
    for (state, event), nxt in table.items():
        if state not in states or nxt not in states or event not in events:
            raise ValueError(f"transition ({state!r}, {event!r}) -> {nxt!r} leaves the states {states} / events")
    return table


def next_state(table: Table, state: str, event: str, machine: str = "machine") -> str:
    """The state after ``event`` in ``state``; InvalidTransition (with what is accepted) otherwise."""
    nxt = table.get((state, event))
    if nxt is None:
        accepted = sorted(e for (s, e) in table if s == state)
        raise InvalidTransition(
            f"{machine}: {event!r} is not accepted in state {state!r} (accepted: {', '.join(accepted)})"
        )
    return nxt


class Machine:
    """A state and its table: ``fire(event)`` moves or raises InvalidTransition leaving the state as it was."""

    def __init__(self, name: str, table: Table, initial: str) -> None:
        self.name = name
        self.table = table
        self.state = initial

    def accepts(self, event: str) -> bool:
        """True when ``event`` is valid now."""
        return (self.state, event) in self.table

    def check(self, event: str) -> str:
        """The state ``event`` would lead to (InvalidTransition if none), without moving."""
        return next_state(self.table, self.state, event, self.name)

    def fire(self, event: str) -> str:
        """Take the transition; returns the new state."""
        self.state = self.check(event)
        return self.state


check_table(LOGGER_TABLE, LOGGER_STATES, LOGGER_EVENTS)
check_table(ROBOT_TABLE, ROBOT_STATES, ROBOT_EVENTS)
