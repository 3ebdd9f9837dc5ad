"""Every Zenoh key expression of a mission, built here and nowhere else.

All keys live under ``tsotan/<mission>/`` (docs/protocol.md). Mission names
and robot ids become key chunks, so they are restricted to key-safe
characters: a wildcard (``*``), a verbatim marker (``$``), a separator (``/``)
or a selector character (``?``, ``#``) in an id would make one robot's key
match another's.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "tsotan"
MAX_CHUNK_LENGTH = 64
_CHUNK = re.compile(r"[A-Za-z0-9_-]+")


class KeyNameError(ValueError):
    """A mission name or robot id that cannot be a key chunk."""


def check_chunk(value: object, what: str = "name") -> str:
    """``value`` if it is a key-safe chunk (letters, digits, ``-``, ``_``; 1..64 characters), else `KeyNameError`."""
    if not isinstance(value, str) or not value:
        raise KeyNameError(f"{what} must be a non-empty string, got {value!r}")
    if len(value) > MAX_CHUNK_LENGTH:
        raise KeyNameError(f"{what} is longer than {MAX_CHUNK_LENGTH} characters")
    if not _CHUNK.fullmatch(value):
        raise KeyNameError(f"{what} {value!r} may only contain letters, digits, '-' and '_'")
    return value


def is_chunk(value: object) -> bool:
    try:
        check_chunk(value)
    except KeyNameError:
        return False
    return True


@dataclass(frozen=True)
class MissionKeys:
    """The keys of one mission, ``tsotan/<mission>/...``."""

    mission: str

    def __post_init__(self) -> None:
        check_chunk(self.mission, "mission name")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.mission}"

    # -- coordinator-written -----------------------------------------------------
    @property
    def tasks_submit(self) -> str:
        return f"{self.prefix}/tasks/submit"

    @property
    def mission_events(self) -> str:
        return f"{self.prefix}/events"

    @property
    def snapshot(self) -> str:
        return f"{self.prefix}/snapshot"

    @property
    def tasks_cancel(self) -> str:
        return f"{self.prefix}/tasks/cancel"

    @property
    def tasks_events(self) -> str:
        return f"{self.prefix}/tasks/events"

    @property
    def occupied(self) -> str:
        return f"{self.prefix}/occupied"

    @property
    def clock(self) -> str:
        return f"{self.prefix}/clock"

    @property
    def status(self) -> str:
        return f"{self.prefix}/status"

    @property
    def control(self) -> str:
        return f"{self.prefix}/control"

    @property
    def mission_info(self) -> str:
        return f"{self.prefix}/mission"

    # -- per robot ---------------------------------------------------------------
    def _agent(self, robot_id: str, leaf: str) -> str:
        return f"{self.prefix}/agents/{check_chunk(robot_id, 'robot id')}/{leaf}"

    def agent_cost(self, robot_id: str) -> str:
        return self._agent(robot_id, "cost")

    def agent_plan(self, robot_id: str) -> str:
        return self._agent(robot_id, "plan")

    def agent_state(self, robot_id: str) -> str:
        return self._agent(robot_id, "state")

    def agent_hello(self, robot_id: str) -> str:
        return self._agent(robot_id, "hello")

    def alive(self, robot_id: str) -> str:
        return f"{self.prefix}/alive/{check_chunk(robot_id, 'robot id')}"

    # -- every robot at once (wildcards: one chunk per robot id) ----------------------
    @property
    def all_costs(self) -> str:
        return f"{self.prefix}/agents/*/cost"

    @property
    def all_states(self) -> str:
        return f"{self.prefix}/agents/*/state"

    @property
    def all_plans(self) -> str:
        return f"{self.prefix}/agents/*/plan"

    @property
    def all_hellos(self) -> str:
        return f"{self.prefix}/agents/*/hello"

    @property
    def all_alive(self) -> str:
        return f"{self.prefix}/alive/*"

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"

    # -- parsing -----------------------------------------------------------------
    def robot_of(self, key: object) -> str | None:
        """The robot id in ``agents/<id>/<leaf>`` or ``alive/<id>`` of this mission, or None."""
        parts = str(key).split("/")
        if parts[:2] != [ROOT, self.mission]:
            return None
        rest = parts[2:]
        if len(rest) == 3 and rest[0] == "agents" and is_chunk(rest[1]):
            return rest[1]
        if len(rest) == 2 and rest[0] == "alive" and is_chunk(rest[1]):
            return rest[1]
        return None
