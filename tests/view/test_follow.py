"""The view follows a mission over a real hub, reads only, and serves what it saw to a page."""

import asyncio
import json

import aiohttp
import pytest
import zenoh

from tsotan_dist.protocol import MissionInfo, MissionStatus, Plan, RobotHello, RobotState, TaskEvent
from tsotan_dist.transport.mission_bus import CoordinatorBus
from tsotan_view.doors import Doors
from tsotan_view.follow import BusFollower
from tsotan_view.model import MissionView
from tsotan_view.server import LiveSource, bound_port, serve

pytestmark = [pytest.mark.zenoh, pytest.mark.timeout(60)]

INFO_ROWS = ("......", "..@@..", "......")
DOORS = Doors("read-token")
AUTH = {"Authorization": "Bearer read-token"}


async def _until(condition, timeout_s: float = 5.0) -> bool:
    deadline = asyncio.get_running_loop().time() + timeout_s
    while not condition() and asyncio.get_running_loop().time() < deadline:
        await asyncio.sleep(0.02)
    return condition()


def _publish_a_mission_step(bus: CoordinatorBus, hub: zenoh.Session, keys) -> None:
    hub.put(keys.agent_hello("r0"), RobotHello("r0", (0, 0), (0, 0), 0.45).encode())
    hub.put(keys.agent_state("r0"), RobotState("r0", 1, (1, 0)).encode())
    bus.publish_plan(Plan("r0", 1, 1, [(1, 0), (2, 0), (3, 0)]))
    bus.publish_event(TaskEvent("assigned", "t0", (3, 0), 1, robot="r0"))
    bus.publish_occupied(1, [(5, 2)])
    bus.tick(1)
    bus.publish_status(MissionStatus(1, 0, 1, 0, 3.0, 2.0))


async def test_the_follower_sees_every_key_and_a_late_one_still_gets_the_map(hub, viewer_session, keys):
    bus = CoordinatorBus(hub, keys)
    bus.serve_mission_info(MissionInfo(keys.mission, INFO_ROWS, 2.0, "tsotan", 10, 5, 0.1))   # before the viewer
    view = MissionView(keys.mission)
    follower = BusFollower(viewer_session, keys, view)
    await follower.start()
    try:
        assert view.info is not None and view.info.rows == INFO_ROWS and view.info.gamma == 2.0
        _publish_a_mission_step(bus, hub, keys)
        assert await _until(lambda: view.status is not None)
        frame = view.frame()
        assert frame["t"] == 1 and frame["occupied"] == [[5, 2]]
        assert frame["robots"] == [{"id": "r0", "cell": [1, 0], "radius": 0.45, "state": "moving",
                                    "plan": [[1, 0], [2, 0], [3, 0]]}]
        assert frame["tasks"] == [{"id": "t0", "cell": [3, 0], "state": "assigned", "robot": "r0", "released_at": 1,
                                   "ended_at": None, "reason": None}]
        assert view.history == [{"t": 1, "J": 3.0, "omega": 2.0}]
        hub.put(keys.agent_state("r0"), b"\xc1garbage")        # dropped, not a crash
        hub.put(keys.agent_state("r0"), RobotState("r9", 2, (0, 0)).encode())   # another robot's key: dropped
        bus.tick(2)
        assert await _until(lambda: view.t == 2)
        assert view.frame()["robots"][0]["cell"] == [1, 0] and set(view.robots) == {"r0"}
    finally:
        follower.close()
        bus.close()


async def test_the_view_writes_nothing_on_the_bus(hub, viewer_session, keys):
    seen = []
    hub.declare_subscriber(f"{keys.prefix}/**", lambda sample: seen.append(str(sample.key_expr)))
    queries = []
    hub.declare_queryable(f"{keys.prefix}/**", lambda query: (queries.append(str(query.key_expr)), query.drop()))
    bus = CoordinatorBus(hub, keys)
    source = LiveSource(MissionView(keys.mission))
    follower = BusFollower(viewer_session, keys, source.view, source.changed)
    await follower.start()
    runner = await serve(source, "127.0.0.1", 0, DOORS)
    try:
        async with aiohttp.ClientSession(headers=AUTH) as client:
            socket = await client.ws_connect(f"http://127.0.0.1:{bound_port(runner)}/ws")
            await socket.send_str(json.dumps({"x": 1, "y": 1}))   # a page cannot make the view act
            _publish_a_mission_step(bus, hub, keys)
            assert await _until(lambda: source.view.status is not None)
            await socket.close()
        await asyncio.sleep(0.3)
        expected = [keys.agent_hello("r0"), keys.agent_state("r0"), keys.agent_plan("r0"), keys.tasks_events,
                    keys.occupied, keys.clock, keys.status]
        assert sorted(seen) == sorted(expected)     # only what the test itself put
        # The three asks: the map, the hellos, the coordinator's snapshot.
        assert sorted(queries) == sorted([keys.mission_info, f"{keys.prefix}/agents/*/hello", keys.snapshot])
    finally:
        follower.close()
        await runner.cleanup()
        bus.close()


async def test_a_page_gets_the_map_then_frames_with_new_chart_points(hub, viewer_session, keys):
    bus = CoordinatorBus(hub, keys)
    source = LiveSource(MissionView(keys.mission))
    follower = BusFollower(viewer_session, keys, source.view, source.changed)
    await follower.start()
    runner = await serve(source, "127.0.0.1", 0, DOORS)
    base = f"http://127.0.0.1:{bound_port(runner)}"
    try:
        async with aiohttp.ClientSession(headers=AUTH) as client:
            socket = await client.ws_connect(f"{base}/ws")
            bus.serve_mission_info(MissionInfo(keys.mission, INFO_ROWS, 1.5, "tsotan", 10, 5))
            first = json.loads((await socket.receive(timeout=5)).data)
            while "info" not in first:
                first = json.loads((await socket.receive(timeout=5)).data)
            assert first["info"]["rows"] == list(INFO_ROWS) and first["info"]["mode"] == "live"
            _publish_a_mission_step(bus, hub, keys)
            points = []
            while not points:
                message = json.loads((await socket.receive(timeout=5)).data)
                points = message.get("history", [])
            assert points == [{"t": 1, "J": 3.0, "omega": 2.0}]
            bus.publish_status(MissionStatus(6, 1, 0, 0, 1.0, 1.0))
            message = {}
            while message.get("frame", {}).get("t") != 6:
                message = json.loads((await socket.receive(timeout=5)).data)
            assert message["history_from"] == 0 and [p["t"] for p in message["history"]] == [1, 6]
            await socket.close()
            async with client.get(f"{base}/api/state") as response:
                state = await response.json()
            assert state["frame"]["t"] == 6 and len(state["history"]) == 2
            async with client.get(f"{base}/") as response:
                assert response.status == 200 and "view.js" in await response.text()
            async with client.get(f"{base}/static/view.js") as response:
                assert response.status == 200 and "WebSocket" in await response.text()
            async with client.get(f"{base}/static/../server.py") as response:
                assert response.status == 404
    finally:
        follower.close()
        await runner.cleanup()
        bus.close()
