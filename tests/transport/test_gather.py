"""Cost gathering from real agent processes, compared with the one-process `LocalCostSource`."""

import asyncio
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from agents.robot import agent_command
from tsotan_dist.cost_source import CostRequest, LocalCostSource, RouteStart
from tsotan_dist.generators import generate
from tsotan_dist.graphs import RobotGraph, RobotSpec
from tsotan_dist.maps import read_map
from tsotan_dist.protocol import MSGPACK, CostQuery, CostReply
from tsotan_dist.transport.gather import ZenohCostSource
from tsotan_dist.transport.liveliness import Presence
from tsotan_dist.transport.mission_bus import CoordinatorBus

pytestmark = [pytest.mark.zenoh, pytest.mark.timeout(60)]

RUN = "run-a"   # the mission run the coordinator side names; the agents bind to it
GENERATOR = {"family": "random", "width": 30, "height": 30, "obstacle_density": 0.2, "seed": 3}

BUDGET_S = 60.0        # a gather's base wait where the tests time what it did not wait for


def _specs(grid):
    free = grid.free_cells()
    return [RobotSpec("r0", free[0]), RobotSpec("r1", free[len(free) // 2], speed=2),
            RobotSpec("r2", free[-1], connectivity=8)]


def _three_agents(hub, keys, spawn_agent):
    """Three agent processes of different kinds on GENERATOR's map, up: (grid, specs, presence)."""
    grid = generate("random", 30, 30, 3, 0.2)
    specs = _specs(grid)
    presence = Presence(hub, keys)
    for spec in specs:
        spawn_agent(spec, generator=GENERATOR)
    assert presence.wait_for([s.id for s in specs], 20)
    return grid, specs, presence


def test_three_agent_processes_answer_like_the_local_cost_source(hub, keys, spawn_agent, processes):
    grid, specs, presence = _three_agents(hub, keys, spawn_agent)
    rng = np.random.default_rng(5)
    free = grid.free_cells()
    tasks = [free[i] for i in rng.choice(len(free), 12, replace=False)]
    starts = {"r0": RouteStart(specs[0].start), "r1": RouteStart(tasks[0], 4.0, True, standing=specs[1].start),
              "r2": RouteStart(specs[2].start)}
    request = CostRequest(3, tasks[1:], starts, occupied=[free[5], free[6]])
    # A budget far beyond what the gathers need: "it did not wait for a dead robot" is then told apart from
    # "it waited out its budget" however busy the machine is.
    source = ZenohCostSource(hub, keys, presence, timeout_s=BUDGET_S, instance=RUN)
    local = LocalCostSource({s.id: RobotGraph.for_robot(grid, s) for s in specs}).gather(request)
    gathered = source.gather(request)
    assert sorted(gathered) == ["r0", "r1", "r2"]
    for robot_id in gathered:
        assert np.array_equal(gathered[robot_id], local[robot_id]), robot_id
    assert source.last_report.missing == frozenset() and not source.last_report.rejected

    # A robot that is asked nothing does not answer, and the gather does not wait for it.
    only_two = CostRequest(4, tasks[1:], {"r0": starts["r0"], "r2": starts["r2"]})
    assert sorted(source.gather(only_two)) == ["r0", "r2"]

    # SIGKILL one agent: the next gather returns without it, long before its timeout.
    victim = _process_of(processes, "r1")
    victim.kill()
    victim.wait(5)
    began = time.monotonic()
    gathered = source.gather(request)
    assert time.monotonic() - began < source.budget_s(request) / 2
    assert sorted(gathered) == ["r0", "r2"]
    assert presence.wait_gone("r1", 5)
    assert source.expected(request) == frozenset({"r0", "r2"})


def test_deltas_from_agent_processes_rebuild_the_matrices_of_the_local_cost_source(hub, keys, spawn_agent):
    grid, specs, presence = _three_agents(hub, keys, spawn_agent)
    # r3 is of r0's kind: one graph, so the coordinator rebuilds their deltas' rows 1..M once.
    specs.append(RobotSpec("r3", grid.free_cells()[1]))
    spawn_agent(specs[-1], generator=GENERATOR)
    assert presence.wait_for(["r3"], 20)
    local = LocalCostSource({s.id: RobotGraph.for_robot(grid, s) for s in specs})
    source = ZenohCostSource(hub, keys, presence, timeout_s=5.0, instance=RUN)
    whole = ZenohCostSource(hub, keys, presence, timeout_s=5.0, instance=RUN, reply_version=1)
    rng = np.random.default_rng(8)
    free = grid.free_cells()
    tasks = [free[i] for i in rng.choice(len(free), 16, replace=False)]
    cells = {s.id: s.start for s in specs}
    for round_ in range(1, 8):
        if round_ > 1:   # one task done, one new, the order shuffled, the robots moved on
            tasks = [tasks[i] for i in rng.permutation(len(tasks))[1:]] + [free[int(rng.integers(len(free)))]]
            cells = {r: free[int(rng.integers(len(free)))] for r in cells}
        occupied = [free[7]] if round_ >= 5 else []   # a robot failed: the next answers are whole again
        starts = {r: RouteStart(c) for r, c in cells.items()}
        starts["r1"] = RouteStart(tasks[0], 3.0, True, standing=cells["r1"])
        request = CostRequest(round_, tasks[1:], starts, occupied)
        expected = local.gather(request)
        for gathered in (source.gather(request), whole.gather(request)):
            assert sorted(gathered) == ["r0", "r1", "r2", "r3"]
            for robot_id, matrix in gathered.items():
                assert np.array_equal(matrix, expected[robot_id]), (round_, robot_id)
        assert not source.last_report.rejected and not whole.last_report.deltas
        # Round 1 and the round the occupied cells changed are whole; the others are deltas.
        assert source.last_report.deltas == (frozenset() if round_ in (1, 5) else {"r0", "r1", "r2", "r3"}), round_


def _process_of(processes, robot_id):
    return next(p for p in processes.started if p.args[p.args.index("--id") + 1] == robot_id)


def test_agent_applies_an_occupied_broadcast_to_its_next_matrix(hub, keys, spawn_agent):
    presence = Presence(hub, keys)
    spawn_agent(RobotSpec("r0", (0, 0)))
    assert presence.wait_for(["r0"], 15)
    source = ZenohCostSource(hub, keys, presence, timeout_s=5.0, instance=RUN)
    request = CostRequest(1, [(9, 0)], {"r0": RouteStart((0, 0))})
    assert source.gather(request)["r0"][0, 1] == 9
    CoordinatorBus(hub, keys, instance=RUN).publish_occupied(2, [(5, 0)])
    # Published before the query, on the same link: the agent has applied it when it answers.
    detour = source.gather(CostRequest(2, [(9, 0)], {"r0": RouteStart((0, 0))}))["r0"][0, 1]
    assert detour == 17   # down the left side, along the bottom, up the right side
    CoordinatorBus(hub, keys, instance=RUN).publish_occupied(3, [])
    assert source.gather(CostRequest(3, [(9, 0)], {"r0": RouteStart((0, 0))}))["r0"][0, 1] == 9


def _declared(hub, client, keys):
    """Wait until the hub knows the client's declarations: a token declared after them arrives after them."""
    token = client.liveliness().declare_token(keys.alive("fakes"))
    assert Presence(hub, keys).wait_for(["fakes"], 5)
    return token


def test_bad_replies_are_dropped_with_a_reason(hub, client, keys):
    def fake(robot_id, reply_key_id, round_shift=0, side=None):
        def answer(query):
            with query:
                request = CostQuery.decode(query.payload.to_bytes()).request
                n = side or len(request.tasks) + 1
                query.reply(keys.agent_cost(reply_key_id),
                            CostReply(robot_id, request.round + round_shift, np.zeros((n, n))).encode(),
                            encoding=zenoh.Encoding(MSGPACK))
        return client.declare_queryable(keys.agent_cost(reply_key_id), answer)

    entities = [fake("r0", "r0", side=5), fake("r1", "r1", round_shift=1), fake("r2", "r9"), fake("r3", "r3")]
    _declared(hub, client, keys)
    starts = {r: RouteStart((0, 0)) for r in ("r0", "r1", "r2", "r3")}
    source = ZenohCostSource(hub, keys, timeout_s=2.0, instance=RUN)
    gathered = source.gather(CostRequest(8, [(1, 0), (2, 0)], starts))
    assert sorted(gathered) == ["r3"]
    reasons = " | ".join(source.last_report.rejected)
    assert "shape" in reasons and "round 9" in reasons and "replied on" in reasons
    assert source.last_report.missing == frozenset({"r0", "r1", "r2"})
    for entity in entities:
        entity.undeclare()


async def test_gather_async_does_not_block_the_loop(hub, client, keys):
    def slow(query):
        with query:
            time.sleep(0.3)
            request = CostQuery.decode(query.payload.to_bytes()).request
            query.reply(keys.agent_cost("r0"), CostReply("r0", request.round, np.zeros((2, 2))).encode())
    client.declare_queryable(keys.agent_cost("r0"), slow)
    _declared(hub, client, keys)
    source = ZenohCostSource(hub, keys, timeout_s=3.0, instance=RUN)
    ticks = 0

    async def count():
        nonlocal ticks
        while True:
            await asyncio.sleep(0.01)
            ticks += 1

    counter = asyncio.create_task(count())
    gathered = await source.gather_async(CostRequest(1, [(1, 0)], {"r0": RouteStart((0, 0))}))
    counter.cancel()
    assert sorted(gathered) == ["r0"] and ticks >= 10


def test_no_live_robot_means_no_query(hub, keys):
    source = ZenohCostSource(hub, keys, Presence(hub, keys), timeout_s=BUDGET_S, instance=RUN)
    request = CostRequest(1, [(1, 0)], {"r0": RouteStart((0, 0))})
    began = time.monotonic()
    assert source.gather(request) == {}
    assert time.monotonic() - began < source.budget_s(request) / 2 and source.last_report.expected == frozenset()


MOVINGAI = Path("/work/shared/benchmarks/movingai/maze-32-32-2.map")


@pytest.mark.skipif(not MOVINGAI.is_file(), reason=f"MovingAI map {MOVINGAI} is not on this machine")
def test_agents_on_a_movingai_map_answer_like_the_local_cost_source(hub, keys, processes, endpoint):
    grid = read_map(MOVINGAI)
    free = grid.free_cells()
    specs = [RobotSpec("r0", free[0]), RobotSpec("r1", free[-1], connectivity=8, speed=2)]
    presence = Presence(hub, keys)
    for spec in specs:
        processes.start(agent_command(keys.mission, spec, [endpoint], map_file=str(MOVINGAI)))
    assert presence.wait_for(["r0", "r1"], 20)
    rng = np.random.default_rng(11)
    tasks = [free[i] for i in rng.choice(len(free), 20, replace=False)]
    request = CostRequest(1, tasks, {s.id: RouteStart(s.start) for s in specs})
    gathered = ZenohCostSource(hub, keys, presence, timeout_s=5.0, instance=RUN).gather(request)
    local = LocalCostSource({s.id: RobotGraph.for_robot(grid, s) for s in specs}).gather(request)
    assert gathered.keys() == local.keys() == {"r0", "r1"}
    assert all(np.array_equal(gathered[r], local[r]) for r in local)
