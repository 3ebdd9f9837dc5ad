"""Fault injection for a launched mission: robot processes killed, hung or resumed at given timesteps.

An `Injection` says what happens to which robot's agent process when the
mission clock reaches timestep ``t``: ``kill`` (SIGKILL: the process is gone),
``hang`` (SIGSTOP: the process is frozen with its connection open, the way a
stuck robot looks), ``resume`` (SIGCONT after a hang). The `FaultInjector`
applies them as clock ticks arrive; it knows nothing of Zenoh, so whoever
hears the clock feeds it (`tsotan launch`).

Precision: the signal is sent as soon as the tick for ``t`` is heard, while the
agent is handling the same tick. With ``mission.tick_s = 0`` the coordinator
only waits for the robots' reports, so the robot may finish timestep ``t`` (or
the next few) before the signal lands; each injection records the timestep
the injector heard (``injected_at``) and the result the failure timestep the
coordinator decided (``failed_at``). With ``tick_s`` well above the signal
latency (milliseconds) the fault lands at ``t``.
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping

ACTIONS = {"kill": signal.SIGKILL, "hang": signal.SIGSTOP, "resume": signal.SIGCONT}
FLAGS = {"kill": "--kill", "hang": "--hang", "resume": "--cont"}     # each action's `tsotan launch` option
_SPEC = re.compile(r"([A-Za-z0-9_-]+)@(\d+)")


class FaultSpecError(ValueError):
    """A fault that cannot be injected (bad syntax, unknown robot, resume without a hang)."""


@dataclass(frozen=True)
class Injection:
    robot: str
    t: int
    action: str = "kill"

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            raise FaultSpecError(f"fault action must be one of {', '.join(ACTIONS)}, got {self.action!r}")
        if not (isinstance(self.t, int) and self.t >= 0):
            raise FaultSpecError(f"fault timestep must be an integer >= 0, got {self.t!r}")


def parse_injection(text: str, action: str) -> Injection:
    """``ROBOT@T`` (e.g. ``r2@30``) as an injection of ``action``."""
    match = _SPEC.fullmatch(text.strip())
    if match is None:
        raise FaultSpecError(f"{FLAGS.get(action, action)} {text!r}: expected ROBOT@T, e.g. r2@30")
    return Injection(match.group(1), int(match.group(2)), action)


def check_injections(injections: Iterable[Injection], robot_ids: Iterable[str]) -> tuple[Injection, ...]:
    """The injections in timestep order, after checking each names a robot and each resume follows a hang."""
    known = list(robot_ids)
    ordered = tuple(sorted(injections, key=lambda i: (i.t, i.robot)))
    stopped: set[str] = set()
    gone: set[str] = set()
    for injection in ordered:
        where = f"{FLAGS[injection.action]} {injection.robot}@{injection.t}"
        if injection.robot not in known:
            raise FaultSpecError(f"{where}: unknown robot {injection.robot!r} (robots: {', '.join(known)})")
        if injection.robot in gone:
            raise FaultSpecError(f"{where}: robot {injection.robot} was already killed")
        if injection.action == "resume" and injection.robot not in stopped:
            raise FaultSpecError(f"{where}: robot {injection.robot} is not hung at that time")
        if injection.action == "hang" and injection.robot in stopped:
            raise FaultSpecError(f"{where}: robot {injection.robot} is already hung")
        if injection.action == "kill":
            gone.add(injection.robot)
            stopped.discard(injection.robot)
        elif injection.action == "hang":
            stopped.add(injection.robot)
        else:
            stopped.discard(injection.robot)
    return ordered


class FaultInjector:
    """Sends each injection's signal to its robot's process once the clock reaches its timestep.

    `on_tick` may be called from any thread; ticks may be skipped or repeated.
    """

    def __init__(self, injections: Iterable[Injection], pids: Mapping[str, int],
                 send: Callable[[int, int], None] = os.kill, wall: Callable[[], float] = time.time,
                 report: Callable[[str], None] | None = None) -> None:
        self._pending = list(injections)
        self._pids = dict(pids)   # more may come with `add_pids` before the first tick
        self._send = send
        self._wall = wall
        self._report = report
        self._lock = threading.Lock()
        self._hung: set[str] = set()
        self.records: list[dict] = []

    def add_pids(self, pids: Mapping[str, int]) -> None:
        with self._lock:
            self._pids.update(pids)

    def on_tick(self, t: int) -> list[dict]:
        """Apply every injection due by timestep ``t``; returns what was done now."""
        done = []
        with self._lock:
            while self._pending and self._pending[0].t <= t:
                injection = self._pending.pop(0)
                pid = self._pids[injection.robot]
                try:
                    self._send(pid, ACTIONS[injection.action])
                    outcome = "sent"
                except ProcessLookupError:
                    outcome = "process already gone"
                if injection.action == "hang":
                    self._hung.add(injection.robot)
                else:
                    self._hung.discard(injection.robot)
                record = {"robot": injection.robot, "kind": injection.action, "t": injection.t,
                          "injected_at": t, "wall_time": self._wall(), "pid": pid, "outcome": outcome}
                self.records.append(record)
                done.append(record)
        if self._report is not None:
            for record in done:
                self._report(f"t={record['injected_at']}: {record['kind']} {record['robot']} "
                             f"(pid {record['pid']}, {ACTIONS[record['kind']].name}, asked for t={record['t']}): "
                             f"{record['outcome']}")
        return done

    @property
    def pending(self) -> int:
        with self._lock:
            return len(self._pending)

    @property
    def hung(self) -> frozenset[str]:
        """Robots whose process is stopped now (to be killed at the end)."""
        with self._lock:
            return frozenset(self._hung)
