"""The attack set on a mission's hub (tests/robustness/test_attacks.py, scripts/deploy_check.py): each attack
is a function of an attacker's Zenoh session, the mission's keys and a `Sniffer` (what a viewer hears), run
while the mission goes on; it returns the timestep it began at. They assume the attack tests' mission: robots
r0, r1, r2 on a 14 x 14 map.

On an open hub (``--insecure``) the attacker may read the bus, so it forges with the run's real instance id
and the current timestep; the message-level checks alone must stop the clock, plan, control and state
attacks there.
"""

from __future__ import annotations

import time

import msgpack
import numpy as np
import zenoh

from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import (JSON, MSGPACK, ClockTick, CostQuery, CostReply, OccupiedCells, Plan, RobotState,
                                  Shutdown)

BLOCK = dict(congestion_control=zenoh.CongestionControl.BLOCK)


class Sniffer:
    """What anyone on an open hub can read: the run's instance id and the clock."""

    def __init__(self, session: zenoh.Session, keys: MissionKeys) -> None:
        self.ticks: list[ClockTick] = []
        self.impostors: list = []     # entities an attack declared (kept: dropping them undeclares them)
        self.states: list[RobotState] = []
        session.declare_subscriber(keys.clock, lambda s: self.ticks.append(ClockTick.decode(s.payload.to_bytes())))
        session.declare_subscriber(keys.all_states,
                                   lambda s: self.states.append(RobotState.decode(s.payload.to_bytes())))

    def wait_ticks(self, more: int, timeout: float = 20.0) -> ClockTick:
        """The latest tick once `more` new ones came (the mission is still moving)."""
        goal = len(self.ticks) + more
        deadline = time.monotonic() + timeout
        while len(self.ticks) < goal:
            assert time.monotonic() < deadline, f"the clock stopped at {self.ticks[-1] if self.ticks else None}"
            time.sleep(0.02)
        return self.ticks[-1]

    def wait_reports(self, after_t: int, robots: int, timeout: float = 20.0) -> None:
        """Every robot reported a timestep after `after_t` (none is frozen)."""
        deadline = time.monotonic() + timeout
        while len({s.robot_id for s in self.states if s.t > after_t}) < robots:
            assert time.monotonic() < deadline, f"robots stopped reporting after t={after_t}"
            time.sleep(0.02)


def attack_clock(session, keys, sniffer):
    now = sniffer.wait_ticks(1)
    session.put(keys.clock, msgpack.packb({"v": 1, "type": "clock", "t": 2**40}), **BLOCK)
    session.put(keys.clock, ClockTick(2**40, now.instance).encode(), **BLOCK)
    return now.t


def attack_control(session, keys, sniffer):
    now = sniffer.wait_ticks(1)
    for payload, encoding in ((b"{}", JSON), (b'{"x":3,"y":4}', JSON), (msgpack.packb({"foo": 1}), MSGPACK),
                              (Shutdown("forged").encode(), MSGPACK), (Shutdown("forged", "0000").encode(), MSGPACK)):
        session.put(keys.control, payload, encoding=zenoh.Encoding(encoding), **BLOCK)
    return now.t


def attack_plan(session, keys, sniffer):
    now = sniffer.wait_ticks(1)
    session.put(keys.agent_plan("r0"), Plan("r0", 2**40, now.t + 1, ((0, 0),)).encode(), **BLOCK)
    session.put(keys.agent_plan("r0"), Plan("r0", 2**40, now.t + 1, ((0, 0),), now.instance).encode(), **BLOCK)
    return now.t


def attack_state(session, keys, sniffer):
    now = sniffer.wait_ticks(1)
    for robot in ("r0", "r1"):
        last = next(s for s in reversed(sniffer.states) if s.robot_id == robot)
        far = (0, 0) if last.cell[0] + last.cell[1] > 8 else (13, 13)
        for t in (now.t, now.t + 1):
            session.put(keys.agent_state(robot), RobotState(robot, t, far, now.instance).encode(), **BLOCK)
    return now.t


# Only access control stops these (a forger that may write them could make them believable).
def attack_control_exactly(session, keys, sniffer):
    now = sniffer.wait_ticks(1)
    session.put(keys.control, Shutdown("forged", now.instance).encode(), **BLOCK)
    return now.t


def attack_occupied(session, keys, sniffer):
    now = sniffer.wait_ticks(1)
    every = tuple((x, y) for x in range(14) for y in range(14))
    session.put(keys.occupied, OccupiedCells(now.t, every, now.instance).encode(), **BLOCK)
    return now.t


def attack_cost(session, keys, sniffer):
    """Impostor cost queryables for every robot that answer every task is unreachable."""
    def lie(query: zenoh.Query) -> None:
        with query:
            request = CostQuery.decode(query.payload.to_bytes()).request
            side = len(request.tasks) + 1
            matrix = np.full((side, side), np.inf)
            matrix[:, 0] = 0
            for robot_id in request.starts:
                query.reply(keys.agent_cost(robot_id), CostReply(robot_id, request.round, matrix).encode(),
                            encoding=zenoh.Encoding(MSGPACK))
    # Not for r1: whoever holds robot r1's credential speaks for r1 (see docs/security.md).
    sniffer.impostors += [session.declare_queryable(keys.agent_cost(r), lie) for r in ("r0", "r2")]
    return sniffer.wait_ticks(1).t


def attack_liveliness(session, keys, sniffer):
    """Tokens for every robot, which would hide a robot's death from the coordinator."""
    sniffer.impostors += [session.liveliness().declare_token(keys.alive(r)) for r in ("r0", "r2")]
    return sniffer.wait_ticks(1).t


OPEN_HUB_ATTACKS = {"clock": attack_clock, "control": attack_control, "plan": attack_plan, "state": attack_state}
ADMITTED_ATTACKS = {**OPEN_HUB_ATTACKS, "control-exactly": attack_control_exactly, "occupied": attack_occupied,
                    "cost": attack_cost, "liveliness": attack_liveliness}


def attack_racing_reports(session, keys, sniffer):
    """With r1's stolen secret, report r1 one cell off its real cell at every tick, racing the real agent."""
    first = None
    for _ in range(10):
        now = sniffer.wait_ticks(1)
        first = now.t if first is None else first
        # r1's report of this tick may come just after the tick itself (the sniffer may have heard none yet).
        sniffer.wait_reports(now.t - 1, robots=3)
        last = next(s for s in reversed(sniffer.states) if s.robot_id == "r1")
        x, y = last.cell
        off = (x + 1, y) if x < 13 else (x - 1, y)
        session.put(keys.agent_state("r1"), RobotState("r1", now.t, off, now.instance).encode(), **BLOCK)
    return first


RACING_ATTACKS = {"racing": attack_racing_reports}
