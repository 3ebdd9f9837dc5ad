"""Attacks from a plain Zenoh client on a launched mission's hub: each fails, the mission completes with every
accepted task done and no robot lost.

On an open hub (``--insecure``) the attacker may read the bus, so it forges with the run's real instance id
and the current timestep; the message-level checks alone must stop the clock, plan, control and state
attacks there.
"""

from __future__ import annotations

import contextlib
import json
import time

import msgpack
import numpy as np
import pytest
import zenoh

from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import (JSON, MSGPACK, ClockTick, CostQuery, CostReply, OccupiedCells, Plan, RobotState,
                                  Shutdown)
from tsotan_dist.transport.sessions import SessionOptions, client_config, open_session

from launching import client_file, finish, mission_processes, wait_for_line
from robustness_support import check_result, mission_toml, role_options

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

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


def attacker_options(out, who: str, *flags: str) -> SessionOptions:
    if who == "anyone":
        return SessionOptions()
    if who.startswith("robot-"):   # a robot's own credential, used by someone else
        return SessionOptions(credentials=str(out.with_name(f"{out.stem}.{who}.json")), user=who)   # its own file
    return SessionOptions(config_file=str(client_file(out, who)))


def run_attacked_mission(launcher, tmp_path, endpoint, mission, attacks, *flags, attackers=("anyone",),
                         taken_out=()):
    """Launch a mission, let each attacker (a role's credential, or ``anyone`` on an open hub) run every
    attack in turn, checking after each that the clock goes on and every robot still reports. The robots
    of `taken_out` are those a second stream of reports speaks for: each must be out, with an alert."""
    config = tmp_path / "mission.toml"
    # Late queued tasks keep the mission going while it is attacked.
    config.write_text(mission_toml(robots=3, initial=4, queued=3, probability=0.02, tick_s=0.05, seed=4))
    out = tmp_path / "result.json"
    process = launcher("launch", str(config), "--listen", endpoint, "--mission", mission, "--out", str(out), *flags,
                       stderr_to_file=True)
    wait_for_line(process.stdout, "robots are up")
    keys = MissionKeys(mission)
    with contextlib.ExitStack() as stack:
        sniffer = Sniffer(stack.enter_context(open_session(client_config([endpoint], role_options(out, "viewer", *flags)))),
                          keys)
        for who in attackers:
            session = stack.enter_context(open_session(client_config([endpoint], attacker_options(out, who, *flags))))
            for name, attack in attacks.items():
                t = attack(session, keys, sniffer)
                sniffer.wait_ticks(5)
                sniffer.wait_reports(t + 2, robots=3)
                assert process.poll() is None, f"the mission ended after the {name} attack by {who}"
    _, stderr = finish(process, 120)
    assert process.returncode == 0, stderr[-3000:]
    result = json.loads(out.read_text())
    assert result["completed"], result["stopped_reason"]
    assert all(r["failed_at"] is None for r in result["robots"] if r["id"] not in taken_out), "a robot was lost"
    out_now = {r["id"] for r in result["robots"] if r["failed_at"] is not None}
    alerted = {a["robot"] for a in result.get("alerts", []) if a["alert"] == "taken out"}
    assert out_now == alerted == set(taken_out), (out_now, result.get("alerts"))
    assert all(t["status"] == "completed" for t in result["tasks"])
    # Nobody waited out a step timeout: the mission never stalled for a robot two streams spoke for.
    assert "no report from" not in stderr
    assert all(b["omega"] <= b["assignment_makespan"] + 1e-9 for b in result["bounds"]), "a broken bound"
    check_result(result)
    assert mission_processes(mission) == []
    return result, stderr


def test_an_open_hub_still_stops_forged_clock_plan_control_and_state(launcher, tmp_path, endpoint, mission):
    # Anyone on an open hub may write r0's and r1's reports: two streams then report for them, so both are
    # taken out (safely: the mission goes on with r2).
    _, stderr = run_attacked_mission(launcher, tmp_path, endpoint, mission, OPEN_HUB_ATTACKS, "--insecure",
                                     taken_out=("r0", "r1"))
    assert "two sessions speak for this robot" in stderr


def test_a_default_mission_admits_no_stranger_and_stops_every_attack_from_admitted_clients(
        launcher, tmp_path, endpoint, mission):
    out = tmp_path / "result.json"
    result, stderr = run_attacked_mission(launcher, tmp_path, endpoint, mission, ADMITTED_ATTACKS,
                                          attackers=("submitter", "viewer", "robot-r1"), taken_out=("r1",))
    # robot-r1 may write r1's reports: its far reports race the real ones, so r1 is taken out.
    assert "two sessions speak for this robot" in stderr
    # Without a credential, or with a wrong one, nobody gets in at all.
    for options in (SessionOptions(connect_timeout_ms=500),
                    SessionOptions(connect_timeout_ms=500, config_file=str(client_file(out, "submitter")))):
        if options.config_file:
            tampered = tmp_path / "tampered.json5"
            tampered.write_text(client_file(out, "submitter").read_text().replace('"password": "', '"password": "x'))
            options = SessionOptions(config_file=str(tampered))
        with pytest.raises(zenoh.ZError):
            with open_session(client_config([endpoint], options)):
                pass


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


def test_racing_reports_with_a_stolen_robot_secret_take_that_robot_out_safely(launcher, tmp_path, endpoint,
                                                                            mission):
    result, stderr = run_attacked_mission(launcher, tmp_path, endpoint, mission, {"racing": attack_racing_reports},
                                          attackers=("robot-r1",), taken_out=("r1",))
    [alert] = [a for a in result["alerts"] if a["robot"] == "r1"]
    assert "two reports for t=" in alert["reason"]
    assert any(e["type"] == "alert" and e["robot"] == "r1" for e in result["events"])
