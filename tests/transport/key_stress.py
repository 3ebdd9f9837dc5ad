"""The two processes of the wrong-key stress test (tests/transport/test_wrong_key.py).

``hub ENDPOINT MISSION ROBOTS SECONDS OUT``: the coordinator's side. A router
session publishes through `CoordinatorBus`, as fast as BLOCK lets it, a plan
for every robot, a clock tick, the occupied cells and a task event per round
(each message names its round, so no two payloads on one key are alike); it
writes the digest of every (key, payload) it sent to OUT.

``receive ENDPOINT MISSION ROBOTS SECONDS OUT INDEX``: an agent's side. A
client session subscribes through `AioBridge` (the agents' one adapter) to
a quarter of the robots' plan keys (by INDEX), the clock, occupied cells and task events; it writes
every (key, payload digest) its handlers were given to OUT, with the number
of samples the bridge dropped for a key tag of another key.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import sys
import time

from tsotan_dist.keys import MissionKeys
from tsotan_dist.protocol import Plan, TaskEvent
from tsotan_dist.transport.aio import AioBridge
from tsotan_dist.transport.mission_bus import CoordinatorBus
from tsotan_dist.transport.sessions import SessionOptions, client_config, hub_config, open_session


def digest(key: str, payload: bytes) -> str:
    return hashlib.blake2b(key.encode() + b"\0" + payload, digest_size=12).hexdigest()


def robot_ids(robots: int) -> list[str]:
    return [f"r{i}" for i in range(robots)]


def hub(endpoint: str, mission: str, robots: int, seconds: float, out: str) -> None:
    keys = MissionKeys(mission)
    sent: list[str] = []
    with open_session(hub_config([endpoint], SessionOptions())) as session:
        bus = CoordinatorBus(session, keys, instance="stress")
        original = bus._put

        def put(key, message):   # the bus's one way out: remember what went out on which key
            sent.append(digest(key, message.encode()))
            original(key, message)
        bus._put = put
        print("ready", flush=True)
        end = time.monotonic() + seconds
        round_ = 0
        while time.monotonic() < end:
            round_ += 1
            for robot in robot_ids(robots):
                bus.publish_plan(Plan(robot, round_, round_, ((round_ % 50, 1), (round_ % 50, 2))))
            bus.tick(round_)
            bus.publish_occupied(round_, [(round_ % 50, 3)])
            bus.publish_event(TaskEvent("accepted", f"t{round_}", (round_ % 50, 4), round_))
            time.sleep(0.002)
        bus.close()
    with open(out, "w") as file:
        json.dump({"rounds": round_, "sent": sent}, file)


async def receive(endpoint: str, mission: str, robots: int, seconds: float, out: str, index: int) -> None:
    keys = MissionKeys(mission)
    got: list[tuple[str, str]] = []
    with open_session(client_config([endpoint], SessionOptions())) as session:
        bridge = AioBridge(session)

        def handler(delivery) -> None:
            got.append((delivery.key_expr, digest(delivery.key_expr, delivery.payload)))
        for robot in robot_ids(robots)[index % 4::4]:   # each its own share of the plans, as agents do
            bridge.subscribe(keys.agent_plan(robot), handler)
        for key in (keys.clock, keys.occupied, keys.tasks_events):
            bridge.subscribe(key, handler)
        print("ready", flush=True)
        await asyncio.sleep(seconds)
        bridge.close()
    with open(out, "w") as file:
        json.dump({"got": got, "dropped": bridge.misdelivered.count}, file)


if __name__ == "__main__":
    role, endpoint, mission, robots, seconds, out = sys.argv[1:7]
    if role == "hub":
        hub(endpoint, mission, int(robots), float(seconds), out)
    else:
        asyncio.run(receive(endpoint, mission, int(robots), float(seconds), out, int(sys.argv[7])))
