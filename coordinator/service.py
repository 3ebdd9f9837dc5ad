"""The coordinator: a router-mode Zenoh session (the mission's hub) running the same
mission loop and policy as the simulator, with `ZenohWorld` as its world.

With a journal (`coordinator.journal`), everything the mission learns and
decides is written down as it goes; after a crash, ``resume`` opens the hub
again on the same endpoint, waits for the agents (their client sessions
reconnect by themselves), restores the policy from the journal, reads where
the robots stand from their hellos and continues the mission from the
journaled timestep. The clock is the coordinator's: while it is down no tick
is sent, so the robots stand still.

SIGTERM and SIGINT always end with the result of the mission so far written
(`StopSignals`, installed before anything else): during the mission the loop
stops at the next timestep; before it starts (waiting for the robots) the
result says nothing moved and no task was done.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import secrets
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import zenoh

from tsotan_dist import fields
from tsotan_dist.coords import Coord
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.keys import MissionKeys
from tsotan_dist.mission import MissionSetup
from tsotan_dist.policy import TsotanPolicy
from tsotan_dist.protocol import MissionInfo, Plan
from tsotan_dist.realtime import ThreadedDecisions
from tsotan_dist.runner import ResumePoint, mission_result, progress_line, run_mission, unstarted_outcome
from tsotan_dist.transport import (DEFAULT_ENDPOINT, CancelService, CoordinatorBus, GatherBudget, Presence,
                                   SessionOptions, SnapshotService, SubmissionService, ZenohCostSource, close_session,
                                   hub_config, open_guarded)
from tsotan_dist.transport.fleet_scale import fleet_step_timeout_s, hub_limits
from tsotan_dist.transport.sessions import local_endpoint, zenoh_reason
from tsotan_dist.transport.submissions import DEFAULT_RATE, RateLimit

from .journal import Journal, JournalError, Restored
from .rejected import DEFAULT_KEEP, RejectedLog
from .reports import ReportCheck
from .world import ZenohWorld, cancel_outcome

log = logging.getLogger("coordinator")
PROGRESS_S = 1.0   # seconds between "robots up" lines while the fleet comes up
STOP_POLL_S = 0.1  # how often a wait for robots looks whether it was told to stop

HUB_READY = "waiting for"   # in the line announcing that the hub listens (a launcher starts its agents then)


class CoordinatorError(RuntimeError):
    """The mission could not start or run (e.g. agents never showed up)."""


class StopSignals:
    """SIGTERM and SIGINT from the moment it is entered until the result is written.

    A signal is remembered as the reason to stop and handed to the mission's
    world once there is one (`attach`); nothing is cut off halfway, so the
    result of the mission so far is always written. Outside the main thread
    it does nothing (Python delivers signals to the main thread only)."""

    def __init__(self) -> None:
        self.reason: str | None = None
        self._world: ZenohWorld | None = None
        self._previous: dict = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous[signum] = signal.signal(signum, self._received)
        return self

    def __exit__(self, *_exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _received(self, signum, _frame) -> None:
        self.reason = self.reason or (f"interrupted by {signal.Signals(signum).name}"
                                      f"{' (Ctrl-C)' if signum == signal.SIGINT else ''}")
        if self._world is not None:
            self._world.request_stop(self.reason)

    def attach(self, world: ZenohWorld) -> None:
        self._world = world
        if self.reason is not None:
            world.request_stop(self.reason)


@dataclass(frozen=True)
class CoordinatorOptions:
    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    session: SessionOptions = field(default_factory=SessionOptions)
    agent_wait_s: float = 60.0          # how long to wait for every robot's liveliness token
    gather_timeout_s: float = 1.0       # one cost gather's base wait; it grows with the work asked (GatherBudget)
    step_timeout_s: float = 5.0         # one timestep's state reports
    progress: bool = True               # progress lines on stderr
    journal: Path | None = None         # journal the mission here (SQLite), for --resume after a crash
    resume: bool = False                # continue the interrupted mission journaled at `journal`
    hello_timeout_s: float = 2.0        # asking the agents where they stand, on resume
    instance: str | None = None         # this mission run's id (default: a new random one; a resume keeps its own)
    keep_rejected: int = DEFAULT_KEEP   # refused submissions kept (all are counted): memory, journal, result
    submit_rate: float | None = DEFAULT_RATE   # submissions answered per second before "too many" (None: no limit)

    def __post_init__(self) -> None:
        if self.resume and self.journal is None:
            raise ValueError("resuming a mission needs its journal")
        if self.instance is not None:
            MissionKeys(self.instance)   # a key chunk, as on the wire
        RejectedLog(self.keep_rejected)  # validates it
        if self.submit_rate is not None:
            RateLimit(self.submit_rate)


def new_instance() -> str:
    """A fresh mission-run id: random, so no two runs share one."""
    return secrets.token_hex(8)


class StaticReach:
    """Whether some robot can reach a cell on the static map (for accepting submissions).

    Decided once, at start: a mask of the cells some robot reaches from its start on its own graph
    (never marked occupied), one distance field per connected part of each graph. A submission is then
    one look-up, not a field of its own (up to one per robot for a cell nobody reaches) computed on
    Zenoh's thread, under the GIL the ticking mission loop also needs.
    """

    def __init__(self, setup: MissionSetup) -> None:
        grid = setup.grid
        self._width, self._height = grid.width, grid.height
        reach = np.zeros(grid.width * grid.height, dtype=bool)
        by_topology: dict[int, tuple[RobotGraph, np.ndarray]] = {}
        for robot in setup.robots:
            graph = RobotGraph.for_robot(grid, robot)
            topology = graph.topology
            seen = by_topology.setdefault(id(topology), (graph, np.zeros_like(reach)))[1]
            start = topology.flat(robot.start)
            if start < 0 or seen[start]:
                continue   # off the map, or in a part of this graph already walked from another robot
            field = graph.compact_fields([robot.start])[0]
            seen |= (field != graph.unreachable) & topology.mask.ravel()
        for _graph, seen in by_topology.values():
            reach |= seen
        self._reach = reach

    def __call__(self, cell: Coord) -> bool:
        x, y = cell
        return 0 <= x < self._width and 0 <= y < self._height and bool(self._reach[y * self._width + x])


def mission_info(setup: MissionSetup) -> MissionInfo:
    """The map and parameters a live display needs, as the coordinator puts them on the bus."""
    params = setup.params
    return MissionInfo(setup.name, setup.grid.rows, params.gamma, params.method, params.planning_window,
                       params.execution_horizon, setup.mission.tick_s)


def _wait_for_robots(presence: Presence, robot_ids: list[str], timeout_s: float,
                     announce: Callable[[str], None] | None, stopped: Callable[[], bool] = lambda: False) -> bool:
    """Wait for every robot, with a progress line each second while a large fleet comes up (until
    ``stopped()``, which a stop (Ctrl-C, SIGTERM) makes true: then False within `STOP_POLL_S`)."""
    deadline = time.monotonic() + timeout_s
    wanted = set(robot_ids)
    shown, last_line = -1, float("-inf")
    while not presence.wait_for(robot_ids, min(STOP_POLL_S, max(0.0, deadline - time.monotonic()))):
        if time.monotonic() >= deadline or stopped():
            return False
        up = len(wanted & presence.alive)
        if announce is not None and up != shown and time.monotonic() - last_line >= PROGRESS_S:
            announce(f"robots up: {up}/{len(wanted)}")
            shown, last_line = up, time.monotonic()
    return True


def decisions_ahead(setup: MissionSetup) -> ThreadedDecisions | None:
    """Decisions beside execution when the clock is a wall clock (mission.decisions, docs/realtime.md)."""
    mission = setup.mission
    if mission.decisions == "lockstep" or (mission.decisions == "auto" and mission.tick_s == 0):
        return None
    if mission.tick_s == 0:
        raise CoordinatorError('mission.decisions = "ahead" needs mission.tick_s > 0 in a launched mission')
    return ThreadedDecisions(mission.tick_s)


def run_coordinator(setup: MissionSetup, options: CoordinatorOptions = CoordinatorOptions(),
                    out: Path | None = None, announce: Callable[[str], None] | None = None,
                    stops: StopSignals | None = None) -> dict:
    """Run one mission to its end over Zenoh (or resume it) and return the result (also written to `out`).

    ``stops``: signal handling a caller entered earlier (e.g. before building the mission); by default
    it starts here."""
    with contextlib.ExitStack() as stack:
        stops = stops or stack.enter_context(StopSignals())
        return _run_coordinator(setup, options, out, announce, stops)


def _run_coordinator(setup: MissionSetup, options: CoordinatorOptions, out: Path | None,
                     announce: Callable[[str], None] | None, stops: StopSignals) -> dict:
    announce = announce or (lambda line: print(line, flush=True))
    if options.instance is None:
        options = dataclasses.replace(options, instance=new_instance())
    journal = None
    carried: tuple = ()   # tasks accepted by a run killed before its first checkpoint
    if options.journal is not None:
        # No journal to resume is an error: a user asking to continue must not get a new mission silently
        # (a launcher restarting a coordinator killed before it journaled anything restarts it afresh).
        resume = options.resume
        try:
            journal = Journal.open(options.journal, setup) if resume else \
                Journal.create(options.journal, setup, options.instance)
        except JournalError as error:
            raise CoordinatorError(str(error)) from None
        if resume:
            # The agents of the run being resumed only listen to its instance id.
            options = dataclasses.replace(options, instance=journal.instance or options.instance)
        if resume and not journal.has_checkpoint():
            carried = journal.submissions()
            log.warning("the journal holds no checkpoint yet (no robot has moved): starting the mission over, "
                        "with the %d submitted tasks it had accepted", len(carried))
            journal.close()
            journal = Journal.create(options.journal, setup, options.instance)
            for task in carried:
                journal.record_submission(task)
            options = dataclasses.replace(options, resume=False)
    try:
        result = _serve(setup, options, journal, announce, carried, stops)
    finally:
        if journal is not None:
            journal.close()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result) + "\n", encoding="utf-8")
    return result


def _serve(setup: MissionSetup, options: CoordinatorOptions, journal: Journal | None,
           announce: Callable[[str], None], carried: tuple = (), stops: StopSignals | None = None) -> dict:
    keys = MissionKeys(setup.name)
    fields.set_budget(setup.params.field_cache_mib)
    robots = len(setup.robots)
    with _hub(options, robots) as session:
        presence = Presence(session, keys)
        reports = ReportCheck(setup.grid, setup.robots)
        bus = CoordinatorBus(session, keys, instance=options.instance, check=reports)
        bus.serve_mission_info(mission_info(setup))
        clock = {"t": 0}
        budget = GatherBudget(base_s=options.gather_timeout_s, cells=setup.grid.width * setup.grid.height)
        policy = TsotanPolicy(setup.params, setup.grid, setup.robots,
                              ZenohCostSource(session, keys, presence, budget=budget, instance=options.instance))
        restored = journal.restore(policy) if options.resume else None
        if restored is not None:
            for robot in policy.robots.values():
                reports.anchor(robot.id, restored.last_t, robot.cell)
        submissions = SubmissionService(setup.grid, StaticReach(setup), clock=lambda: clock["t"],
                                        on_accept=journal.record_submission if journal is not None else None,
                                        rate=None if options.submit_rate is None else RateLimit(options.submit_rate))
        for release in setup.releases:
            submissions.reserve(release.id, release.cell, release.errands)
        if restored is not None:
            for task in policy.tasks.values():
                submissions.reserve(task.id, task.cell, task.errands if task.chained else ())
        for task in (restored.pending if restored is not None else carried):
            submissions.reserve(task.task_id, task.cell, task.errands)
            submissions.accepted.put(task)
        submissions.serve(session, keys)
        cancels = CancelService().serve(session, keys)
        snapshots = SnapshotService().serve(session, keys)
        rejected = RejectedLog(options.keep_rejected)
        if journal is not None and options.resume:
            rejected.restore(*journal.refused())
        world = ZenohWorld(setup, bus, presence, submissions, tick_s=setup.mission.tick_s,
                           step_timeout_s=max(options.step_timeout_s, fleet_step_timeout_s(robots)), cancels=cancels, snapshots=snapshots,
                           rejected=rejected)
        if journal is not None and rejected.keep:
            world.save_rejected = lambda count, entries: journal.record_refused(rejected.keep, count, entries)
        if restored is not None:
            # Plans published after the last journaled step may have taken up to one round per robot,
            # and the resume step publishes one more per robot.
            world.resume(policy, restored.plan_round + 2 * len(setup.robots))
        if journal is not None:
            journal.plan_round = lambda: world.plan_round
        stops = stops or StopSignals()
        stops.attach(world)
        try:
            announce(f"mission {setup.name} on {', '.join(options.listen)} (run {options.instance}): {HUB_READY} "
                     f"{len(setup.robots)} robots (submit tasks with: {submit_hint(setup.name, options)})")
            resume = None
            if restored is None:
                robot_ids = [robot.id for robot in setup.robots]
                if not _wait_for_robots(presence, robot_ids, options.agent_wait_s, announce,
                                        lambda: stops.reason is not None):
                    if stops.reason is not None:
                        return _not_started(setup, policy, world, bus, stops.reason)
                    missing = sorted(set(robot_ids) - presence.alive)
                    raise CoordinatorError(f"robots {', '.join(missing)} did not connect within "
                                           f"{options.agent_wait_s:g} s")
                announce(f"all {len(robot_ids)} robots are up; mission {setup.name} starts")
            else:
                resume = _resume_point(policy, restored, presence, bus, options,
                                       first_round=restored.plan_round + len(setup.robots) + 1,
                                       interrupted=world.interrupted)
                clock["t"] = resume.t
                journal.record_resume(resume.t)
                announce(f"mission {setup.name} resumes at t={resume.t} (journaled up to t={restored.last_t}; "
                         f"{len(resume.cells)} robots back, {len(restored.pending)} submitted tasks to take in)")

            def on_progress(snapshot: dict) -> None:
                clock["t"] = snapshot["t"]
                world.publish_status(policy, snapshot["t"])
                if options.progress:
                    print(progress_line(snapshot), file=sys.stderr, flush=True)

            outcome = run_mission(setup, policy, world, on_progress, journal=journal, resume=resume,
                                  ahead=decisions_ahead(setup))
            world.sync(policy, outcome.end_t)
            cancels.finish(lambda task_id: cancel_outcome(policy, task_id, over=True))
            world.publish_status(policy, outcome.end_t)
            snapshots.finish(lambda: world.snapshot(policy, outcome.end_t))
            bus.shutdown("mission over" if outcome.stopped is None else outcome.stopped)
            result = {**mission_result(outcome), "transport": "zenoh"}
            # Refused submissions: all counted, the last ones listed as rejected tasks.
            if rejected.count:
                kept = rejected.entries
                result["tasks"] += kept
                result["events"] = sorted(result["events"] + [
                    {"t": entry["released_at"], "type": "task_rejected", "task": entry["id"],
                     "reason": entry["reason"]} for entry in kept], key=lambda event: event["t"])
                result["rejected_submissions"] = rejected.to_json()
            if world.alerts:
                result["alerts"] = list(world.alerts)
                result["events"] = sorted(result["events"] + [{"type": "alert", **alert} for alert in world.alerts],
                                          key=lambda event: event["t"])
            if journal is not None:
                if outcome.stopped is None:
                    journal.record_finished(f"completed at t={outcome.end_t}")
                log.info("journal %s: %s", journal.path, journal.costs.to_json())
                if journal.resumed_at():
                    result["recovery"] = {"journal": str(journal.path), "resumed_at": journal.resumed_at(),
                                          "journal_costs_since_resume": journal.costs.to_json()}
        finally:
            cancels.close()
            snapshots.close()
            submissions.close()
            bus.close()
            presence.close()
    return result


def submit_hint(mission: str, options: CoordinatorOptions) -> str:
    """The `tsotan submit` line that reaches this hub: on a secure hub it needs the submitter's client config
    (`tsotan launch` writes it beside the secrets as NAME.submitter.json5)."""
    if options.session.credentials is None:
        return f"tsotan submit --mission {mission} --connect {local_endpoint(options.listen[0])} X Y"
    secrets = Path(options.session.credentials)
    submitter = secrets.with_name(secrets.name.removesuffix(".secrets.json") + ".submitter.json5")
    shown = submitter if secrets.name.endswith(".secrets.json") and submitter.is_file() else "SUBMITTER.json5"
    return f"tsotan submit --mission {mission} --config {shown} X Y"


@contextlib.contextmanager
def _hub(options: CoordinatorOptions, robots: int = 0):
    """The mission's hub session, admitting a fleet of `robots` (`fleet_scale.hub_limits`, unless the
    options set limits); an endpoint it cannot listen on is a one-line `CoordinatorError`."""
    session_options = options.session
    if session_options.config_file is None and session_options.max_sessions is None and \
            session_options.accept_pending is None:   # a Zenoh config file decides them itself
        session_options = dataclasses.replace(session_options, **hub_limits(robots))
    try:
        session = open_guarded(hub_config(options.listen, session_options))
    except zenoh.ZError as error:
        where = f"cannot listen on {', '.join(options.listen)}"
        if options.session.config_file is not None:    # the file may be the culprit as much as the endpoint
            where += f" with the Zenoh config {options.session.config_file}"
        raise CoordinatorError(f"{where}: {zenoh_reason(error)}") from None
    try:
        yield session
    finally:
        close_session(session)


def _resume_point(policy: TsotanPolicy, restored: Restored, presence: Presence, bus: CoordinatorBus,
                  options: CoordinatorOptions, first_round: int,
                  interrupted: Callable[[], str | None] = lambda: None) -> ResumePoint:
    """Wait for the robots that were alive, ask every agent where it stands now, and bring every
    agent's clock to the resume timestep.

    The journal ends at `restored.last_t`; the killed coordinator may or may not have sent the
    next tick. Every robot is told to stand where it is at ``last_t + 1`` and that tick is sent:
    an agent that had it already ignores it, the others stand still, and from then on no agent
    sees a gap in the ticks (an agent drops its plan after a gap, as after a hang).
    """
    expected = [robot.id for robot in policy.live_robots()]
    if not _wait_for_robots(presence, expected, options.agent_wait_s, None, interrupted):
        log.warning("robots %s did not come back within %g s: they count as failed",
                    ", ".join(sorted(set(expected) - presence.alive)), options.agent_wait_s)
    hellos = bus.fetch_hellos(options.hello_timeout_s)
    alive = presence.alive
    t = restored.last_t + 1
    cells, back = {}, {}
    for robot in policy.robots.values():
        if robot.id not in alive:
            continue
        cell = hellos[robot.id].cell if robot.id in hellos else robot.cell
        if robot.alive:
            cells[robot.id] = cell
        elif robot.id in hellos:
            back[robot.id] = cell
    for offset, (robot_id, cell) in enumerate(sorted({**cells, **back}.items())):
        bus.publish_plan(Plan(robot_id, first_round + offset, t, (cell,)))
    bus.tick(t)
    return ResumePoint(t, cells, back)


def with_mission_name(setup: MissionSetup, name: str | None) -> MissionSetup:
    if name is None:
        return setup
    MissionKeys(name)   # validates the name as a key chunk
    return dataclasses.replace(setup, name=name)


def _not_started(setup: MissionSetup, policy: TsotanPolicy, world: ZenohWorld, bus: CoordinatorBus,
                 reason: str) -> dict:
    """The result of a mission stopped before it started: every robot at its start, the tasks known at
    timestep 0 listed as not done, and the agents that came up told to shut down."""
    for release in world.releases(0):
        policy.add_task(release.id, release.cell, 0, release.errands)
    bus.shutdown(reason)
    outcome = unstarted_outcome(policy, setup, f"{reason} before the mission started")
    return {**mission_result(outcome), "transport": "zenoh"}
