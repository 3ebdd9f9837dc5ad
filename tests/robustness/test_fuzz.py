"""Hypothesis fuzzing of every key the coordinator and the agents listen on, during a real launched mission.

The fuzzer is an admitted submitter of a default (authenticated, access-controlled) mission: what it may not
write is dropped by the hub, what it may (queries on ``tasks/submit``) reaches the coordinator.
Payloads are random bytes, random msgpack and JSON maps, and mutated valid messages. A payload the receiver
would accept as valid is a legitimate command (a valid ``clock`` tick moves the robots, a valid ``shutdown``
stops them), not bad input, so those are not sent, except task submissions: valid ones are real tasks
(at most `MAX_VALID_SUBMISSIONS`), and every one accepted must be completed.
"""

import json
import math
import time

import msgpack
import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tsotan_dist.cost_source import CostRequest, RouteStart
from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import (JSON, MSGPACK, ClockTick, CostQuery, OccupiedCells, Plan, ProtocolError,
                                  RobotHello, RobotState, Shutdown, TaskEvent, TaskReply, TaskSubmit)

from launching import mission_processes
from robustness_support import check_result, mission_toml, refused_submission, running_mission

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]

PAYLOADS = int(__import__("os").environ.get("FUZZ_PAYLOADS", 1000))
MAX_VALID_SUBMISSIONS = 25
ROBOTS = ("r0", "r1", "r2", "ghost")

# key kind -> (the message its receiver decodes, a valid example, how it is sent)
TARGETS = {
    "submit-put": (TaskSubmit, TaskSubmit(3, 4), "put"),
    "submit-query": (TaskSubmit, TaskSubmit(3, 4), "get"),
    "plan": (Plan, Plan("r0", 9, 3, ((1, 1), (1, 2))), "put"),
    "clock": (ClockTick, ClockTick(7), "put"),
    "occupied": (OccupiedCells, OccupiedCells(3, ((2, 2),)), "put"),
    "control": (Shutdown, Shutdown("fuzz"), "put"),
    "state": (RobotState, RobotState("r0", 4, (1, 1)), "put"),
    "hello": (RobotHello, RobotHello("r0", (1, 1), (1, 1)), "put"),
    "cost": (CostQuery, CostQuery(CostRequest(1, ((1, 1), (2, 3)), {"r0": RouteStart((1, 1))}, ())), "get"),
}

scalars = (st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True, allow_infinity=True)
           | st.text(max_size=20) | st.binary(max_size=20))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                                            max_size=4), max_leaves=12)
field_names = st.sampled_from(["v", "type", "x", "y", "id", "t", "cells", "cell", "round", "start_t", "start",
                               "tasks", "starts", "occupied", "reason", "radius", "speed", "connectivity"])


def key_of(keys: MissionKeys, kind: str, robot: str) -> str:
    return {"submit-put": keys.tasks_submit, "submit-query": keys.tasks_submit, "clock": keys.clock,
            "occupied": keys.occupied, "control": keys.control, "plan": keys.agent_plan(robot),
            "state": keys.agent_state(robot), "hello": keys.agent_hello(robot), "cost": keys.agent_cost(robot)}[kind]


def json_safe(value):
    if isinstance(value, bytes):
        return value.hex()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, list):
        return [json_safe(v) for v in value]
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    return value


def packable(value):
    """msgpack has no integers beyond 64 bits: those become floats."""
    if isinstance(value, int) and not isinstance(value, bool) and not -2**63 <= value < 2**64:
        return float(value)
    if isinstance(value, list):
        return [packable(v) for v in value]
    if isinstance(value, dict):
        return {k: packable(v) for k, v in value.items()}
    return value


@st.composite
def payloads(draw, kind: str) -> tuple[bytes, str]:
    message_type, example, _ = TARGETS[kind]
    style = draw(st.sampled_from(["bytes", "msgpack", "json", "mutated"]))
    if style == "bytes":
        return draw(st.binary(max_size=200)), draw(st.sampled_from([MSGPACK, JSON]))
    if style == "msgpack":
        body = draw(st.dictionaries(st.text(max_size=8) | field_names, values, max_size=6))
        return msgpack.packb(packable(body)), MSGPACK
    if style == "json":
        body = draw(st.dictionaries(st.text(max_size=8) | field_names, values, max_size=6))
        return json.dumps(json_safe(body)).encode(), JSON
    body = msgpack.unpackb(example.encode())
    for _ in range(draw(st.integers(1, 3))):
        change = draw(st.sampled_from(["drop", "set", "add"]))
        if change == "drop" and body:
            body.pop(draw(st.sampled_from(sorted(body))))
        elif change == "set" and body:
            body[draw(st.sampled_from(sorted(body)))] = draw(values)
        else:
            body[draw(field_names)] = draw(values)
    if draw(st.booleans()):
        return msgpack.packb(packable(body)), MSGPACK
    return json.dumps(json_safe(body)).encode(), JSON


def accepted_by_receiver(kind: str, payload: bytes, encoding: str) -> bool:
    message_type = TARGETS[kind][0]
    for how in (encoding, None):
        try:
            message_type.decode(payload, how)
            return True
        except ProtocolError:
            pass
    return False


@pytest.fixture
def running(launcher, tmp_path, endpoint, mission):
    config = tmp_path / "mission.toml"
    # Few, late queued tasks (the last at t=307, about 31 s) keep the mission going while the fuzzer runs.
    config.write_text(mission_toml(robots=3, initial=3, queued=3, probability=0.01, tick_s=0.1, seed=4))
    out = tmp_path / "result.json"
    with running_mission(launcher, endpoint, mission, config, out) as (session, keys, process):
        yield session, keys, process, out


def test_fuzzed_payloads_on_every_key_crash_nothing_and_lose_no_task(running):
    session, keys, process, out = running
    accepted: set[str] = set()
    queried: set[str] = set()       # accepted in a query's reply (ids "sub<n>" are given to submissions without one)
    outcomes = {"accepted": 0, "rejected": 0}
    sent = {kind: 0 for kind in TARGETS}
    skipped_valid = {kind: 0 for kind in TARGETS}
    valid_submissions = [0]

    def on_event(sample: zenoh.Sample) -> None:
        try:
            event = TaskEvent.decode(sample.payload.to_bytes())
        except ProtocolError:
            return
        if event.event == "accepted":
            accepted.add(event.task_id)

    events = session.declare_subscriber(keys.tasks_events, on_event)
    submissions = {"put": 0, "get": 0}

    @settings(max_examples=int(PAYLOADS * 1.3), derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(kind=st.sampled_from(sorted(TARGETS)), robot=st.sampled_from(ROBOTS), data=st.data())
    def send(kind, robot, data):
        if process.poll() is not None:   # stop at once: shrinking against a dead mission would take forever
            pytest.fail(f"the mission ended while it was being fuzzed: {process.stderr_path.read_text()[-2000:]}")
        payload, encoding = data.draw(payloads(kind))
        valid = accepted_by_receiver(kind, payload, encoding)
        if valid and (not kind.startswith("submit") or valid_submissions[0] >= MAX_VALID_SUBMISSIONS):
            skipped_valid[kind] += 1
            return
        valid_submissions[0] += valid
        key, how = key_of(keys, kind, robot), TARGETS[kind][2]
        if how == "put":
            session.put(key, payload, encoding=zenoh.Encoding(encoding),
                        congestion_control=zenoh.CongestionControl.BLOCK)
        else:
            replies = list(session.get(key, payload=payload, encoding=zenoh.Encoding(encoding), timeout=5))
            if kind == "submit-query":
                assert len(replies) == 1 and replies[0].ok is not None
                reply = TaskReply.decode(replies[0].ok.payload.to_bytes(), replies[0].ok.encoding)
                outcomes[reply.status] += 1
                if reply.accepted:
                    accepted.add(reply.task_id)
                    queried.add(reply.task_id)
        if kind.startswith("submit"):
            submissions[how] += 1
        sent[kind] += 1

    began = time.monotonic()
    send()
    fuzz_s = time.monotonic() - began
    assert process.poll() is None, "the mission ended (or crashed) while it was being fuzzed"
    assert sum(sent.values()) >= PAYLOADS, sent
    process.communicate(timeout=120)
    events.undeclare()
    assert process.returncode == 0
    result = json.loads(out.read_text())
    assert result["completed"], result["stopped_reason"]
    tasks = {task["id"]: task for task in result["tasks"]}
    assert all(tasks[task_id]["status"] == "completed" for task_id in accepted), sorted(accepted)
    # Every refused query is a rejected task of the result; a submitter may not put on tasks/submit, so
    # none of its puts reached the coordinator.
    refused = [task for task in tasks.values() if refused_submission(task)]
    assert {t for t in accepted if t.startswith("sub")} <= queried, "a put from the submitter was taken in"
    assert len(refused) == outcomes["rejected"] == submissions["get"] - outcomes["accepted"]
    check_result(result, accepted_ids=accepted)
    print(f"fuzzed for {fuzz_s:.1f} s: sent {sent}, valid commands not sent {skipped_valid}, submissions {submissions}, "
          f"accepted {len(accepted)}, refused {len(refused)}")
    assert mission_processes(keys.mission) == []
