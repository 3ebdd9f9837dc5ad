"""One robot as its own process: it holds its graph Gⁱ and answers the coordinator.

`RobotAgent` is the robot's state and decisions, with no transport: where it
stands, its plan, the occupied cells it knows of, and its answer to a cost
request (`robot_matrix` on its own graph, exactly what the one-process
simulator computes; sent as a delta against the matrix the coordinator holds
when it can, `tsotan_dist.cost_delta`). `run_agent` puts it on the bus:

* a liveliness token ``alive/<id>`` while its session is up;
* a hello on ``agents/<id>/hello`` at start, and as a queryable for a
  coordinator that (re)starts later;
* a queryable on ``agents/<id>/cost`` answering cost requests it is part of;
* plans on ``agents/<id>/plan``; on each ``clock`` tick it moves, through its driver (`tsotan_dist.drivers`), to its planned
  cell for that timestep and reports ``agents/<id>/state``;
* ``occupied`` broadcasts change its graph; ``control`` shutdown ends it;
* tasks accepted on ``tasks/events`` have their distance fields computed while
  it is idle (`tsotan_dist.prefetch`; off with ``prefetch_fields=False``), so
  the next cost gather finds them cached; so do new tasks a cost answer met
  uncached: it answers them without their fields (`cost_delta.delta_for`) and
  leaves those to the idle time after the gather (once its plan comes, or
  `OWED_HOLD_S` after the answer).

Whatever the transport lets through, the robot only acts on what can be true
(`RobotAgent`): messages of its own mission run (``instance``), a clock that
moves forward by at most `MAX_CLOCK_JUMP` ticks (a bigger jump, as after a
hang, is taken only once the next tick confirms it; a tick that goes back is
ignored), a plan round at most `MAX_ROUNDS_PER_TICK` per elapsed tick ahead of
the last one, and a shutdown that names its instance.

It exits cleanly on shutdown, SIGTERM or SIGINT. Its session is a client that
reconnects by itself when the hub goes away; if the hub is not up when it
starts, it keeps trying to open the session until it is stopped.

Run it with ``tsotan agent ...`` or ``python -m agents.robot ...`` (same
arguments), always in a process of its own: started with ``subprocess``,
never forked from a process that has opened Zenoh.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import signal
import sys
from dataclasses import dataclass
from typing import Mapping, Sequence

import zenoh

from tsotan_dist.config import ExecutionConfig
from tsotan_dist.coords import Coord
from tsotan_dist.cost_delta import AnswerMemory, CostDelta
from tsotan_dist.cost_source import CostRequest
from tsotan_dist.drivers import PerfectDriver, RobotDriver, make_driver
from tsotan_dist.graphs import RobotGraph, RobotSpec
from tsotan_dist.keys import MissionKeys
from tsotan_dist.maps import GridMap
from tsotan_dist.prefetch import FieldPrefetch
from tsotan_dist.protocol import (COST_REPLY_VERSION, MAX_ROBOTS, MSGPACK, ClockTick, CostQuery, CostReply,
                                  OccupiedCells, Plan, ProtocolError, RobotHello, RobotState, Shutdown,
                                  TaskEvent)
from tsotan_dist.transport.aio import AioBridge
from tsotan_dist.transport.delivery import Delivery, Request, tag_options
from tsotan_dist.transport.liveliness import declare_presence
from tsotan_dist.transport.diagnosis import HubUnreachable, LoginRefused, open_client
from tsotan_dist.transport.sessions import SessionOptions, client_config, close_session

from . import field_budget
from .field_budget import FieldBudget

log = logging.getLogger("agents.robot")

OPEN_RETRY_S = 0.5
REFUSALS_FATAL = 3   # refused logins in a row before an agent gives up (see _open)
MAX_CLOCK_JUMP = 10          # ticks the clock may skip at once without being confirmed by the next tick
# The coordinator publishes at most one plan per robot per timestep (plus one or two per robot on a
# resume), and a fleet has at most MAX_ROBOTS robots: rounds cannot grow faster than this.
MAX_ROUNDS_PER_TICK = MAX_ROBOTS
ROUND_SLACK_TICKS = 4
# A field is computed ahead only once no tick, plan or cost request came for this long: on a lockstep
# clock (tick_s = 0) the fleet is never idle, and searching between ticks only delays the next ones.
PREFETCH_QUIET_S = 0.05
# Fields a cost answer did without are searched once the decision's plan comes (the gather is over)
# or, for a robot whose plan does not change, this long after the answer.
OWED_HOLD_S = 0.25


class RobotAgent:
    """A robot's own view: its graph, its cell, its plan, the occupied cells it was told about."""

    def __init__(self, spec: RobotSpec, grid: GridMap, instance: str | None = None,
                 fields_when_idle: bool = False, driver: RobotDriver | None = None,
                 field_budget: FieldBudget | None = None) -> None:
        self.spec = spec
        self.driver = driver or PerfectDriver(spec.start)   # how the robot moves (tsotan_dist/drivers.py)
        self.graph = RobotGraph.for_robot(grid, spec)
        if not self.graph.is_traversable(spec.start):
            raise ValueError(f"robot {spec.id}: start {list(spec.start)} is not a free cell for it")
        self.cell: Coord = spec.start
        self.t = -1
        self.plan: Plan | None = None
        self.round = 0                          # the round of the last plan taken (kept when a plan is dropped)
        self.round_t = -1                       # the clock when it was taken
        self.occupied: frozenset[Coord] = frozenset()
        self.instance = instance                # None: bound to the first run it hears from (see `ours`)
        self._jump: int | None = None           # a far-ahead tick waiting for the next one to confirm it
        # The last cost answer: what the next one may be a delta against. With fields_when_idle, new
        # tasks' fields are left to `prefetch` (computed while idle) rather than searched in the answer.
        self.answers = AnswerMemory(defer_fields=fields_when_idle)
        self.prefetch = FieldPrefetch(lambda: self.graph)   # announced and owed fields, computed while idle
        self.field_budget = field_budget        # the process's field cache follows the answers' needs (agents)

    def hello(self) -> RobotHello:
        return RobotHello.from_spec(self.spec, self.cell, self.instance)

    def ours(self, instance: str | None, bind: bool = True) -> bool:
        """Whether a message of mission run ``instance`` is for this robot.

        An agent started without an instance id binds itself to the first run
        that sends it a plan, a tick or a cost request (``bind``; never to a
        shutdown); from then on, as an agent started with one, it ignores
        every other run and every message that names none."""
        if instance is None:
            return False
        if self.instance is None and bind:
            self.instance = instance
            log.info("robot %s: bound to mission run %s", self.spec.id, instance)
        return instance == self.instance

    def clock_ok(self, t: int) -> bool:
        """Whether tick ``t`` is believable: forward, and either close to the last tick or confirmed.

        A tick far ahead (a hung robot that missed ticks, or a forged one) is
        held; it is taken when the next tick follows it closely, and dropped
        when a tick close to the last one comes first."""
        if t <= self.t:
            return False
        reference = max(self.t, 0)
        if t <= reference + MAX_CLOCK_JUMP:
            self._jump = None
            return True
        if self._jump is not None and self._jump < t <= self._jump + MAX_CLOCK_JUMP:
            self._jump = None
            return True
        log.warning("robot %s: tick %d is %d ahead of the last (%d): held until the next tick confirms it",
                    self.spec.id, t, t - reference, self.t)
        self._jump = t
        return False

    def answer(self, request: CostRequest, base: int | None = None, reply_version: int = 1) -> CostReply | None:
        """This robot's matrix for ``request``, or None if it was not asked.

        The request's occupied cells and the broadcast ones both block: a
        coordinator that sends neither still gets matrices on the graph the
        robot was last told about. A coordinator that reads reply layout 2
        gets integer arrays, and a delta against round ``base`` when the
        robot's last answer was that round and a delta is smaller
        (`AnswerMemory`).
        """
        if self.spec.id not in request.starts:
            return None
        if not self.occupied <= set(request.occupied):
            request = dataclasses.replace(request, occupied=tuple(set(request.occupied) | self.occupied))
        layout = min(reply_version, COST_REPLY_VERSION)
        answer = self.answers.answer(self.graph, request, self.spec.id, base if layout >= 2 else None)
        if self.field_budget is not None:
            topology = self.graph.topology
            self.field_budget.needed(self.spec.id, id(topology), topology.width * topology.height *
                                     topology.dtype.itemsize,
                                     len(set(request.tasks)) + sum(map(len, request.tails)))
        for cell in self.answers.owed:
            self.prefetch.owe(cell)
        if isinstance(answer, CostDelta):
            return CostReply(self.spec.id, request.round, delta=answer, compact=True)
        return CostReply(self.spec.id, request.round, answer, compact=layout >= 2)

    def take_plan(self, plan: Plan) -> bool:
        """Adopt ``plan`` unless it is older than the current one (plans may be re-sent) or its round is
        further ahead than the clock allows (one forged round far ahead would lock out every real plan)."""
        if plan.robot_id != self.spec.id:
            return False
        if plan.round < self.round:
            return False
        elapsed = max(self.t, 0) - max(self.round_t, 0)
        limit = self.round + MAX_ROUNDS_PER_TICK * (elapsed + ROUND_SLACK_TICKS)
        if plan.round > limit:
            log.warning("robot %s: plan round %d is beyond %d (last %d at t=%d): ignored", self.spec.id,
                        plan.round, limit, self.round, self.round_t)
            return False
        self.plan = plan
        self.round, self.round_t = plan.round, self.t
        return True

    def take_occupied(self, message: OccupiedCells) -> None:
        self.occupied = frozenset(message.cells)
        self.graph.set_occupied(c for c in self.occupied if c != self.cell)

    def step(self, t: int, told: Coord | None = None) -> RobotState | None:
        """Move to the planned cell for timestep ``t`` — or to ``told``, the cell the tick names for this
        robot (execution by the plan's order of passage) — through the driver; stay without a plan.
        None for a tick already done or one not believed (`clock_ok`). The report says how many ticks
        from t + 1 on the driver cannot move.

        After a gap in the ticks the plan is dropped and the robot stays until it gets a new one."""
        if not self.clock_ok(t):
            return None
        if self.t >= 0 and t > self.t + 1:
            # Ticks were missed (the process hung, or its link was down): the coordinator has
            # counted it as failed and will send a new plan when it rejoins; the old one is stale.
            self.plan = None
        planned = told if told is not None else self.plan.cell_at(t) if self.plan is not None else None
        if planned is not None and planned != self.cell:
            if self.graph.grid.in_bounds(planned) and self.graph.grid.is_free(planned, self.spec.terrain):
                self.driver.start_move(t, planned)
                self.cell = self.driver.cell()
            else:
                log.warning("robot %s: planned cell %s at t=%d is not free for it; staying", self.spec.id,
                            list(planned), t)
        else:
            self.driver.start_move(t, self.cell)
        self.t = t
        return RobotState(self.spec.id, t, self.cell, self.instance, self.driver.stalled(t + 1))


@dataclass(frozen=True)
class AgentConfig:
    """Everything an agent process needs: its mission, its robot and map, where the hub is."""

    mission: str
    spec: RobotSpec
    grid: GridMap
    connect: tuple[str, ...]
    options: SessionOptions = SessionOptions()
    instance: str | None = None        # the mission run to serve; None: the first one heard from
    prefetch_fields: bool = True       # compute announced tasks' fields before the gather asks
    execution: ExecutionConfig = ExecutionConfig()   # its driver (tsotan_dist/drivers.py)
    team_size: int = 1                 # the mission's robots, and this one's place among them (delay schedule)
    team_index: int = 0

    def __post_init__(self) -> None:
        MissionKeys(self.mission).alive(self.spec.id)   # validates both names as key chunks
        if not self.connect and self.options.config_file is None:
            raise ValueError("an agent needs at least one endpoint to connect to (or a --config file naming it)")


async def _open(config: AgentConfig, stop: asyncio.Event) -> zenoh.Session | None:
    """The agent's session; an unreachable hub is tried again (it may be starting), a refused login is
    fatal once it is seen `REFUSALS_FATAL` times in a row (`LoginRefused`: a hub that turned this
    credential away will do so again; a single one may be a hub that began listening between the
    failed open and the diagnosis' probe, or a handshake that timed out on a starved machine)."""
    zenoh_config = client_config(config.connect, config.options)
    refused = 0
    while not stop.is_set():
        try:
            return await asyncio.to_thread(open_client, zenoh_config)
        except HubUnreachable as error:
            refused = 0
            log.warning("robot %s: %s; retrying", config.spec.id, error)
        except LoginRefused:
            refused += 1
            if refused >= REFUSALS_FATAL:
                raise
        try:
            await asyncio.wait_for(stop.wait(), OPEN_RETRY_S)
        except asyncio.TimeoutError:
            pass
    return None


async def run_agent(config: AgentConfig, stop: asyncio.Event | None = None, handle_signals: bool = True) -> int:
    """Run one robot until shutdown, SIGTERM/SIGINT, or ``stop`` is set; returns the exit code.

    ``handle_signals=False``: the caller handles SIGTERM/SIGINT (a robot host, `agents.host`, runs
    several agents in one loop, which has one handler per signal)."""
    loop = asyncio.get_running_loop()
    stop = stop or asyncio.Event()
    driver = make_driver(config.execution, config.team_size, config.team_index, config.spec.start)
    robot = RobotAgent(config.spec, config.grid, config.instance, fields_when_idle=config.prefetch_fields,
                       driver=driver, field_budget=field_budget.PROCESS)
    keys = MissionKeys(config.mission)
    robot_id = config.spec.id
    signals = []
    for signum in (signal.SIGTERM, signal.SIGINT) if handle_signals else ():
        try:
            loop.add_signal_handler(signum, stop.set)
            signals.append(signum)
        except (NotImplementedError, RuntimeError, ValueError):   # not the main thread
            pass
    session = await _open(config, stop)
    if session is None:
        return 0
    bridge = AioBridge(session, loop)
    prefetching: list[asyncio.Task] = []   # the one task computing announced fields, while it runs
    last_busy = [loop.time()]              # when the last tick, plan or cost request was handled
    try:
        publish = dict(encoding=zenoh.Encoding(MSGPACK), congestion_control=zenoh.CongestionControl.BLOCK)
        state_out = session.declare_publisher(keys.agent_state(robot_id), **publish)
        hello_out = session.declare_publisher(keys.agent_hello(robot_id), **publish)
        state_tag = tag_options(keys.agent_state(robot_id))   # the receiver checks it (`delivery`)

        def on_cost(query: Request) -> None:
            last_busy[0] = loop.time()
            try:
                query_message = CostQuery.decode_for(query.payload or b"", robot_id)
                if not robot.ours(query_message.instance):
                    return   # another mission run's coordinator: not ours to answer
                reply = robot.answer(query_message.request, query_message.bases.get(robot_id),
                                     query_message.reply_version)
            except ProtocolError as error:
                log.warning("robot %s: bad cost request: %s", robot_id, error.reason)
                query.reply_err(error.reason.encode())
                return
            except Exception as error:   # noqa: BLE001 - e.g. a route start outside the map
                log.exception("robot %s: cannot answer cost round", robot_id)
                query.reply_err(f"robot {robot_id}: {type(error).__name__}: {error}".encode()[:500])
                return
            if reply is not None:
                query.reply(keys.agent_cost(robot_id), reply.encode(), encoding=zenoh.Encoding(MSGPACK))
            if robot.prefetch.held:
                loop.call_later(OWED_HOLD_S, release_owed)

        def on_hello_query(query: Request) -> None:
            query.reply(keys.agent_hello(robot_id), robot.hello().encode(), encoding=zenoh.Encoding(MSGPACK))

        def decoded(sample: Delivery, kind):
            if not sample.is_put:
                return None
            try:
                return kind.decode(sample.payload, sample.encoding)
            except ProtocolError as error:
                log.warning("robot %s: dropped a message on %s: %s", robot_id, sample.key_expr, error.reason)
                return None

        def on_plan(sample: Delivery) -> None:
            last_busy[0] = loop.time()
            plan = decoded(sample, Plan)
            if plan is not None and robot.ours(plan.instance):
                robot.take_plan(plan)
                release_owed()

        def on_tick(sample: Delivery) -> None:
            last_busy[0] = loop.time()
            tick = decoded(sample, ClockTick)
            state = robot.step(tick.t, tick.cell_for(robot_id)) if tick is not None and robot.ours(tick.instance) \
                else None
            if state is not None:
                state_out.put(state.encode(), **state_tag)

        def on_occupied(sample: Delivery) -> None:
            message = decoded(sample, OccupiedCells)
            if message is not None and robot.ours(message.instance):
                robot.take_occupied(message)

        async def prefetch() -> None:
            # One search at a time, each once the robot has been quiet for PREFETCH_QUIET_S: a tick,
            # plan or cost request that arrives meanwhile waits for at most one search.
            while robot.prefetch.pending:
                wait = last_busy[0] + PREFETCH_QUIET_S - loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)
                    continue
                robot.prefetch.step()
                await asyncio.sleep(0)
            log.debug("robot %s: %d fields computed while idle so far (announced tasks, and new tasks a cost "
                      "answer did without)", robot_id, robot.prefetch.searched)

        def compute_when_idle() -> None:
            if not prefetching or prefetching[0].done():
                prefetching[:] = [loop.create_task(prefetch())]

        def release_owed() -> None:
            if robot.prefetch.held and robot.prefetch.release():
                compute_when_idle()

        def on_task_event(sample: Delivery) -> None:
            event = decoded(sample, TaskEvent)
            # A task of several errands: every errand's field is read for its chain and its entries.
            if event is not None and event.event == "accepted" and \
                    [robot.prefetch.heard(cell) for cell in (event.errands or (event.cell,))][-1]:
                compute_when_idle()

        def on_control(sample: Delivery) -> None:
            message = decoded(sample, Shutdown)
            if message is not None and not robot.ours(message.instance, bind=False):
                log.warning("robot %s: ignored a shutdown for mission run %s", robot_id, message.instance)
            elif message is not None:
                log.info("robot %s: shutdown (%s)", robot_id, message.reason)
                stop.set()

        bridge.queryable(keys.agent_cost(robot_id), on_cost)
        bridge.queryable(keys.agent_hello(robot_id), on_hello_query)
        bridge.subscribe(keys.agent_plan(robot_id), on_plan)
        bridge.subscribe(keys.clock, on_tick)
        bridge.subscribe(keys.occupied, on_occupied)
        bridge.subscribe(keys.control, on_control)
        if config.prefetch_fields:
            bridge.subscribe(keys.tasks_events, on_task_event)
        # The token goes last: once the coordinator sees it, everything it may ask is already declared.
        token = declare_presence(session, keys, robot_id)
        hello_out.put(robot.hello().encode(), **tag_options(keys.agent_hello(robot_id)))
        log.info("robot %s ready on mission %s", robot_id, config.mission)
        await stop.wait()
        token.undeclare()
    finally:
        bridge.close()
        for task in prefetching:
            task.cancel()
        close_session(session)
        for signum in signals:
            loop.remove_signal_handler(signum)
    return 0


def agent_command(mission: str, spec: RobotSpec, connect: Sequence[str], *, map_file: str | None = None,
                  generator: Mapping[str, object] | None = None, instance: str | None = None,
                  extra: Sequence[str] = ()) -> list[str]:
    """The command line that starts one agent process (for ``subprocess``; never fork once Zenoh is loaded).

    Give the map as ``map_file`` (a ``.map`` path) or as ``generator``:
    ``{"family": "random", "width": 50, "height": 50, "obstacle_density": 0.2, "seed": 1}``.
    """
    if (map_file is None) == (generator is None):
        raise ValueError("give exactly one of map_file and generator")
    if map_file is not None:
        map_args = ["--map", str(map_file)]
    else:
        map_args = ["--generator", str(generator["family"]), "--width", str(generator["width"]),
                    "--height", str(generator["height"]),
                    "--density", str(generator.get("obstacle_density", 0.2)), "--map-seed", str(generator.get("seed", 0))]
    command = [sys.executable, "-m", "agents.robot", "--mission", mission, "--id", spec.id, *map_args,
               "--start", str(spec.start[0]), str(spec.start[1]), "--radius", repr(float(spec.radius)),
               "--speed", str(spec.speed), "--connectivity", str(spec.connectivity)]
    if spec.terrain:
        command += ["--terrain", "".join(sorted(spec.terrain))]
    for endpoint in connect:
        command += ["--connect", endpoint]
    if instance is not None:
        command += ["--instance", instance]
    return [*command, *extra]


def driver_arguments(execution: ExecutionConfig, team_size: int, index: int) -> list[str]:
    """The agent command-line options that give robot `index` of `team_size` its driver (none for the
    perfect one); its delayed driver then draws the same delays as the simulator's for that robot."""
    if execution.driver == "perfect":
        return []
    low, high = execution.delay_ticks
    return ["--driver", execution.driver, "--delay-probability", repr(float(execution.delay_probability)),
            "--delay-ticks", str(low), str(high), "--delay-model", execution.delay_model,
            "--delay-seed", str(execution.seed), "--team-size", str(team_size), "--team-index", str(index)]


if __name__ == "__main__":     # `python -m agents.robot ARGS` is `tsotan agent ARGS` (the CLI, run as a program)
    from tsotan_dist.cli import main

    sys.exit(main(["agent", *sys.argv[1:]]))
