"""The robot agent: its decisions without a bus, then the real process on one."""

import signal
import time

import numpy as np
import pytest
import zenoh

from agents.robot import MAX_CLOCK_JUMP, MAX_ROUNDS_PER_TICK, ROUND_SLACK_TICKS, RobotAgent
from tsotan_dist.cost_source import CostRequest, RouteStart, robot_matrix
from tsotan_dist.graphs import RobotGraph, RobotSpec
from tsotan_dist.maps import GridMap
from tsotan_dist.protocol import JSON, MSGPACK, OccupiedCells, Plan, RobotHello, RobotState, Shutdown, TaskEvent
from tsotan_dist.transport.liveliness import Presence
from tsotan_dist.transport.gather import ZenohCostSource
from tsotan_dist.transport.mission_bus import CoordinatorBus
from tsotan_dist.transport.sessions import hub_config, open_session

from transport_support import TINY, TSOTAN

TASKS = [(9, 0), (0, 4), (5, 2)]


def _agent(start=(0, 0)) -> RobotAgent:
    return RobotAgent(RobotSpec("r0", start), TINY)


def test_answer_is_robot_matrix_on_its_own_graph():
    request = CostRequest(1, TASKS, {"r0": RouteStart((0, 0)), "r1": RouteStart((9, 4))})
    reply = _agent().answer(request)
    expected = robot_matrix(RobotGraph.for_robot(TINY, RobotSpec("r0", (0, 0))), request, "r0")
    assert reply.robot_id == "r0" and reply.round == 1
    assert np.array_equal(reply.matrix, expected)


def test_a_coordinator_reading_layout_2_gets_a_delta_against_the_round_it_holds():
    agent = _agent()
    tasks = [(x, y) for x in range(0, 10, 3) for y in range(0, 5, 2)]
    first = agent.answer(CostRequest(1, tasks, {"r0": RouteStart((0, 0))}), reply_version=2)
    assert first.delta is None and first.compact
    later = CostRequest(2, [*tasks[1:], (9, 4)], {"r0": RouteStart((1, 0))})
    reply = agent.answer(later, base=1, reply_version=2)
    assert reply.delta is not None and reply.delta.base == 1
    expected = robot_matrix(RobotGraph.for_robot(TINY, RobotSpec("r0", (0, 0))), later, "r0")
    assert np.array_equal(reply.delta.apply(first.matrix), expected)
    # A layout 1 coordinator (it names no base) gets whole float matrices, as before.
    whole = agent.answer(CostRequest(3, tasks, {"r0": RouteStart((1, 0))}), base=2)
    assert whole.delta is None and not whole.compact


def test_computing_fields_while_idle_an_agent_answers_a_new_task_without_its_field_and_queues_it_first():
    # A map of its own: fields are shared in the process, and other tests search TINY's.
    grid = GridMap.from_ascii("..........\n.@@@.@@@@.\n..........\n.@@.@@@.@.\n..........")
    agent = RobotAgent(RobotSpec("r0", (0, 0)), grid, fields_when_idle=True)
    tasks = [(x, y) for x in range(0, 10, 3) for y in range(0, 5, 2)]
    first = agent.answer(CostRequest(1, tasks, {"r0": RouteStart((0, 0))}), reply_version=2)
    agent.prefetch.heard((2, 2))   # announced earlier: waits behind the owed field
    later = CostRequest(2, [*tasks[1:], (8, 4)], {"r0": RouteStart((1, 0))})
    reply = agent.answer(later, base=1, reply_version=2)
    assert agent.answers.owed == [(8, 4)] and agent.prefetch.held == 1 and agent.prefetch.pending == 1
    topology = agent.graph.topology
    assert topology.uncached([topology.flat((8, 4))]) == [topology.flat((8, 4))]
    assert agent.prefetch.release() and agent.prefetch.pending == 2 and agent.prefetch.held == 0
    agent.prefetch.step()
    assert topology.uncached([topology.flat((8, 4)), topology.flat((2, 2))]) == [topology.flat((2, 2))]
    expected = robot_matrix(RobotGraph.for_robot(grid, RobotSpec("r0", (0, 0))), later, "r0")
    assert np.array_equal(reply.delta.apply(first.matrix), expected)


def test_a_robot_not_asked_does_not_answer():
    assert _agent().answer(CostRequest(1, TASKS, {"r1": RouteStart((9, 4))})) is None


def test_occupied_broadcast_changes_the_next_answer_but_never_blocks_its_own_cell():
    agent = _agent()
    request = CostRequest(1, [(9, 0)], {"r0": RouteStart((0, 0))})
    before = agent.answer(request).matrix[0, 1]
    agent.take_occupied(OccupiedCells(3, [(5, 0), (0, 0)]))   # the top corridor's gap at x=5
    after = agent.answer(request).matrix[0, 1]
    assert before == 9 and after == 17
    assert agent.graph.is_traversable((0, 0))


def test_step_follows_the_plan_and_ignores_older_plans_and_repeated_ticks():
    agent = _agent()
    assert agent.take_plan(Plan("r0", 2, 1, [(1, 0), (2, 0)]))
    assert not agent.take_plan(Plan("r0", 1, 1, [(0, 1)]))
    assert agent.step(1) == RobotState("r0", 1, (1, 0))
    assert agent.step(1) is None
    assert agent.step(2).cell == (2, 0)
    assert agent.step(5).cell == (2, 0)   # past the plan's end: stays on its last cell


def test_a_tick_far_ahead_is_held_until_the_next_tick_confirms_it():
    agent = _agent()
    assert agent.step(1).t == 1
    assert agent.step(2**40) is None and agent.t == 1          # a forged jump freezes nothing
    assert agent.step(2).t == 2                                 # the real clock goes on and drops it
    assert agent.step(2**40 + 1) is None and agent.t == 2       # a single far tick again: still held
    jump = 2 + MAX_CLOCK_JUMP
    assert agent.step(jump).t == jump                           # close enough: taken at once
    # A robot that missed many ticks (it hung): the far tick is taken once the next one follows it.
    assert agent.step(jump + 100) is None
    assert agent.step(jump + 101).t == jump + 101


def test_a_tick_that_goes_back_is_ignored():
    agent = _agent()
    agent.step(1)
    agent.step(2)
    assert agent.step(1) is None and agent.t == 2


def test_a_plan_round_far_ahead_of_the_last_is_ignored_and_real_plans_still_count():
    agent = _agent()
    assert not agent.take_plan(Plan("r0", 2**40, 1, [(0, 1)]))
    assert agent.take_plan(Plan("r0", 3, 1, [(1, 0), (2, 0)]))
    agent.step(1)
    assert not agent.take_plan(Plan("r0", 3 + MAX_ROUNDS_PER_TICK * (1 + ROUND_SLACK_TICKS) + 1, 1, [(0, 1)]))
    assert agent.take_plan(Plan("r0", 3 + MAX_ROUNDS_PER_TICK * (1 + ROUND_SLACK_TICKS), 1, [(1, 0), (2, 0)]))
    assert agent.step(2).cell == (2, 0)


def test_an_agent_binds_to_the_first_run_and_ignores_others_and_unnamed_ones():
    agent = _agent()
    assert not agent.ours(None)
    assert not agent.ours("run-b", bind=False) and agent.instance is None   # a shutdown never binds
    assert agent.ours("run-a") and agent.instance == "run-a"
    assert not agent.ours("run-b") and not agent.ours(None) and agent.ours("run-a")
    assert RobotAgent(RobotSpec("r0", (0, 0)), TINY, "run-c").ours("run-c", bind=False)


def test_a_planned_obstacle_is_not_entered():
    agent = _agent()
    agent.take_plan(Plan("r0", 1, 1, [(1, 1)]))
    assert agent.step(1).cell == (0, 0)


def test_an_agent_cannot_start_on_an_obstacle():
    with pytest.raises(ValueError):
        _agent((1, 1))


# -- the process ------------------------------------------------------------------------------
def _wait(condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_agent_process_says_hello_follows_ticks_and_exits_on_shutdown(hub, keys, spawn_agent):
    hellos = []
    bus = CoordinatorBus(hub, keys, instance="run-a", on_hello=hellos.append)
    presence = Presence(hub, keys)
    process = spawn_agent(RobotSpec("r0", (0, 0), speed=2))
    assert presence.wait_for(["r0"], 15), process.stderr.read() if process.poll() is not None else ""
    assert _wait(lambda: hellos)
    assert hellos[0] == RobotHello("r0", (0, 0), (0, 0), 0.3, 2, 4, frozenset())   # not bound to a run yet
    assert bus.fetch_hellos()["r0"] == hellos[0]
    bus.publish_plan(Plan("r0", 1, 1, [(2, 0), (4, 0)]))
    bus.tick(1)
    bus.tick(2)
    states = bus.wait_states(2, ["r0"], 5)
    assert states["r0"] == RobotState("r0", 2, (4, 0), "run-a")
    assert bus.fetch_hellos()["r0"].instance == "run-a"
    # Anything on control that is not exactly a shutdown of this run is ignored.
    for payload, encoding in ((b"{}", JSON), (b'{"x":3,"y":4}', JSON), (b"\x81\xa3foo\x01", MSGPACK),
                              (Shutdown("forged").encode(), MSGPACK), (Shutdown("forged", "run-b").encode(), MSGPACK),
                              (Shutdown("forged", "run-b").encode(JSON), JSON)):
        hub.put(keys.control, payload, encoding=zenoh.Encoding(encoding))
    bus.tick(3)
    assert bus.wait_states(3, ["r0"], 5)["r0"].t == 3 and process.poll() is None
    bus.shutdown("test over")
    assert process.wait(20) == 0      # it ends by itself, cleanly (how fast is load-dependent: not asserted)
    assert presence.wait_gone("r0", 2)


@pytest.mark.zenoh
@pytest.mark.timeout(30)
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_agent_process_exits_cleanly_on_a_signal(hub, keys, spawn_agent, signum):
    presence = Presence(hub, keys)
    process = spawn_agent(RobotSpec("r0", (0, 0)))
    assert presence.wait_for(["r0"], 15)
    process.send_signal(signum)
    assert process.wait(20) == 0      # cleanly, not killed (how fast is load-dependent: not asserted)


@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_agent_started_before_its_hub_connects_once_the_hub_is_up(endpoint, keys, spawn_agent):
    process = spawn_agent(RobotSpec("r0", (0, 0)))
    time.sleep(1.5)   # the agent is up and failing to reach the hub
    assert process.poll() is None
    with open_session(hub_config([endpoint])) as hub:
        presence = Presence(hub, keys)
        assert presence.wait_for(["r0"], 10)
        process.send_signal(signal.SIGTERM)
        assert process.wait(5) == 0


@pytest.mark.zenoh
@pytest.mark.timeout(40)
def test_agent_rejoins_a_restarted_hub(endpoint, keys, spawn_agent):
    process = spawn_agent(RobotSpec("r0", (0, 0)))
    with open_session(hub_config([endpoint])) as hub:
        assert Presence(hub, keys).wait_for(["r0"], 15)
    time.sleep(1.0)   # the hub is gone; the agent keeps retrying
    assert process.poll() is None
    with open_session(hub_config([endpoint])) as hub:
        assert Presence(hub, keys).wait_for(["r0"], 10)
        assert CoordinatorBus(hub, keys).fetch_hellos()["r0"].robot_id == "r0"


@pytest.mark.zenoh
@pytest.mark.timeout(30)
def test_tsotan_agent_command_rejects_bad_input_with_one_line(processes, tiny_map):
    bad = processes.start([*TSOTAN, "agent", "--mission", "m", "--id", "r*",
                           "--map", str(tiny_map), "--start", "0", "0"])
    _, err = bad.communicate(timeout=20)
    assert bad.returncode == 2
    assert len(err.strip().splitlines()) == 1 and "--id" in err


@pytest.mark.zenoh
@pytest.mark.timeout(40)
def test_a_hung_agent_leaves_after_one_lease_and_rejoins_when_it_resumes(hub, keys, spawn_agent):
    events = []
    presence = Presence(hub, keys, on_join=lambda r: events.append(("join", r)),
                        on_leave=lambda r: events.append(("leave", r)),
                        on_rejoin=lambda r: events.append(("rejoin", r)))
    process = spawn_agent(RobotSpec("r0", (0, 0)))
    assert presence.wait_for(["r0"], 15)
    process.send_signal(signal.SIGSTOP)
    try:
        assert presence.wait_gone("r0", 5)   # lease 1000 ms
    finally:
        process.send_signal(signal.SIGCONT)
    assert presence.wait_for(["r0"], 10)
    assert _wait(lambda: len(events) == 3)
    assert events == [("join", "r0"), ("leave", "r0"), ("rejoin", "r0")]
    assert CoordinatorBus(hub, keys).fetch_hellos()["r0"].cell == (0, 0)


def test_agent_command_hands_over_the_whole_spec_and_exactly_one_map_source():
    from agents.robot import agent_command
    spec = RobotSpec("r5", (3, 4), radius=0.45, speed=3, connectivity=8, terrain=frozenset("WS"))
    command = agent_command("m", spec, ["tcp/h:1", "tcp/h:2"], map_file="a.map", extra=["--log-level", "info"])
    joined = " ".join(command[1:])
    assert ("-m agents.robot --mission m --id r5 --map a.map --start 3 4 --radius 0.45 --speed 3 "
            "--connectivity 8 --terrain SW --connect tcp/h:1 --connect tcp/h:2 --log-level info") == joined
    generated = agent_command("m", spec, ["tcp/h:1"], generator={"family": "office", "width": 20, "height": 30})
    assert "--generator office --width 20 --height 30 --density 0.2 --map-seed 0" in " ".join(generated)
    with pytest.raises(ValueError):
        agent_command("m", spec, ["tcp/h:1"])


@pytest.mark.zenoh
@pytest.mark.timeout(60)
@pytest.mark.parametrize("prefetch", [True, False])
def test_an_agent_computes_announced_tasks_fields_ahead_and_keeps_following_ticks(hub, keys, spawn_agent, prefetch):
    bus = CoordinatorBus(hub, keys, instance="run-a")
    presence = Presence(hub, keys)
    process = spawn_agent(RobotSpec("r0", (0, 0)), "--log-level", "debug", *([] if prefetch else ["--no-prefetch"]))
    assert presence.wait_for(["r0"], 15)
    bus.tick(1)
    assert bus.wait_states(1, ["r0"], 5)["r0"].t == 1
    # Junk and events that are not acceptances are dropped; two acceptances on one cell search once.
    hub.put(keys.tasks_events, b"\x81\xa3foo\x01", encoding=zenoh.Encoding(MSGPACK))
    for event in (TaskEvent("accepted", "a", (3, 0), 1), TaskEvent("accepted", "b", (3, 0), 1),
                  TaskEvent("accepted", "c", (0, 2), 1), TaskEvent("completed", "d", (1, 1), 1, robot="r0")):
        bus.publish_event(event)
    time.sleep(0.5)
    bus.tick(2)
    assert bus.wait_states(2, ["r0"], 5)["r0"].t == 2
    # Two cost rounds, the second with a task never announced: with prefetch its field is computed
    # once the agent is idle after the gather; the answers are exact either way.
    source = ZenohCostSource(hub, keys, presence, timeout_s=5.0, instance="run-a")
    tasks = [(3, 0), (0, 2), (9, 0), (0, 4), (5, 0), (9, 2)]
    for number, round_tasks in enumerate((tasks, [*tasks[1:], (9, 4)]), start=1):
        request = CostRequest(number, round_tasks, {"r0": RouteStart((0, 0))})
        matrix = source.gather(request)["r0"]
        assert np.array_equal(matrix, robot_matrix(RobotGraph.for_robot(TINY, RobotSpec("r0", (0, 0))),
                                                   request, "r0"))
    time.sleep(0.5)
    bus.shutdown("test over")
    assert process.wait(5) == 0
    log = process.stderr.read()
    computed = [line for line in log.splitlines() if "computed while idle" in line]
    if prefetch:
        assert computed and computed[-1].split("robot r0: ")[1].startswith("3 fields"), log[-2000:]
    else:
        assert computed == []


def test_step_goes_where_the_tick_says_and_a_delayed_driver_keeps_it_still_and_says_so():
    from tsotan_dist.config import ExecutionConfig
    from tsotan_dist.drivers import make_driver
    agent = _agent()
    agent.take_plan(Plan("r0", 1, 0, ((0, 0), (1, 0), (2, 0))))
    assert agent.step(1, (0, 0)).cell == (0, 0)          # held back: told to stay
    assert agent.step(2, (1, 0)).cell == (1, 0)          # behind its plan: told its next cell
    config = ExecutionConfig(driver="delayed", delay_probability=1.0, delay_ticks=(3, 3), seed=1)
    late = RobotAgent(RobotSpec("r0", (0, 0)), TINY, driver=make_driver(config, 1, 0, (0, 0)))
    late.take_plan(Plan("r0", 1, 0, ((0, 0), (1, 0), (2, 0))))
    assert late.step(1).cell == (1, 0) and late.step(1) is None       # no delay at tick 1
    state = late.step(2)
    assert state.cell == (1, 0) and state.stalled == 2                # delayed at 2, 3 and 4
