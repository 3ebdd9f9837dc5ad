"""Rolling-horizon collision resolution (RHCR): plan a window, execute part of it, repeat.

Every ``horizon`` (T_e) steps the planner is called from where the agents stand
with their remaining goals and a window of ``window`` (h >= T_e) steps. Goals
count when an agent stands on them at an integer timestep, in order.

Classic MAPF goal semantics: an agent that has visited its whole goal sequence
keeps its last goal as its target (it may be pushed off and then comes back);
the run succeeds at the first timestep at which every agent that has goals
stands on its last goal having visited all of them. Its cost is the timestep
from which it stays there (its last arrival); makespan and sum of costs are the
largest and the sum of these. Agents without goals are parked: they may step
aside and come back, and count in neither figure.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Sequence

from ..coords import Coord
from .agent import PlanningAgent
from .deadlock import DeadlockDetector
from .planner import Planner


@dataclass
class PathsResult:
    paths: list[list[Coord]]          # executed, from t = 0, each ending when the agent last moved
    makespan: int                     # the timestep from which every agent stands on its last goal
    sum_of_costs: int                 # per agent: the timestep from which it stands on its last goal (classic);
    #                                   an agent not there when the run stopped counts the stopping time
    runtime_s: float
    window_times_s: list[float] = field(default_factory=list)
    deadlocked: tuple[str, ...] = ()  # agents still judged deadlocked when an incomplete run stopped
    #                                   (sorted; () for a completed run)
    completed: bool = False           # every agent visited all its goals and stands on its last one
    methods: dict[str, int] = field(default_factory=dict)   # plans per method (fallbacks show here)
    first_visit_makespan: int = 0     # the timestep of the last first visit of a last goal
    first_visit_sum_of_costs: int = 0  # per agent: when it first completed its goal sequence (0 if it did not)
    headings: list[list[int]] | None = None   # motion "rotate": the heading at each timestep of ``paths``


def _visit(goals: list[Coord], cell: Coord) -> bool:
    visited = False
    while goals and goals[0] == cell:
        goals.pop(0)
        visited = True
    return visited


def run_windowed(agents: Sequence[PlanningAgent], planner: Planner, window: int = 10, horizon: int = 5,
                 max_timesteps: int = 10_000, deadlock: DeadlockDetector | None = None) -> PathsResult:
    """Plan and execute until every agent stands on its last goal having visited all its goals,
    ``max_timesteps`` passed, or every agent not yet there is judged deadlocked by ``deadlock``
    (None: no detection) while the planner's latest plan is not a complete solution (a planner
    says so with a true ``plan_is_complete``)."""
    if not 1 <= horizon <= window:
        raise ValueError(f"need 1 <= horizon <= window, got horizon {horizon} and window {window}")
    began = time.perf_counter()
    remaining = [list(agent.goals) for agent in agents]
    finals = [agent.goals[-1] if agent.goals else None for agent in agents]
    first_finish = [0] * len(agents)
    for goals, agent in zip(remaining, agents):
        _visit(goals, agent.start)
    # settled[i]: since when agent i stands on its last goal with all goals visited (None: it does not).
    settled: list[int | None] = [0 if final is not None and not goals and agent.start == final else None
                                 for agent, goals, final in zip(agents, remaining, finals)]
    executed = [[agent.start] for agent in agents]
    # Motion "rotate" (agents with a heading): the planner's `last_headings` are executed beside the cells.
    rotate = any(agent.heading is not None for agent in agents)
    facing = [[agent.heading] for agent in agents] if rotate else None
    window_times: list[float] = []
    now = 0

    def unsettled() -> list[int]:
        return [i for i, final in enumerate(finals) if final is not None and settled[i] is None]

    while unsettled() and now < max_timesteps:
        current = [PlanningAgent(a.id, a.graph, path[-1], tuple(goals) if goals or final is None else (final,),
                                 a.radius, facing[i][-1] if rotate else None)
                   for i, (a, path, goals, final) in enumerate(zip(agents, executed, remaining, finals))]
        tic = time.perf_counter()
        plan = planner.plan(current, window)
        window_times.append(time.perf_counter() - tic)
        steps = min(horizon, max_timesteps - now)
        for t in range(1, steps + 1):
            for i, path in enumerate(plan):
                cell = path[min(t, len(path) - 1)]
                executed[i].append(cell)
                if rotate:
                    heads = planner.last_headings[i]
                    facing[i].append(heads[min(t, len(heads) - 1)])
                if _visit(remaining[i], cell) and not remaining[i]:
                    first_finish[i] = now + t
                if finals[i] is not None:
                    home = not remaining[i] and cell == finals[i]
                    settled[i] = (settled[i] if settled[i] is not None else now + t) if home else None
            if not unsettled():
                steps = t
                break
        now += steps
        if deadlock is not None:
            # Distances read from the goal's cached compact field (the graph is undirected; a float
            # view of a large map's field per robot and window cost more than the planning).
            progress = {}
            for i in unsettled():
                target = remaining[i][0] if remaining[i] else finals[i]
                progress[agents[i].id] = (len(remaining[i]), agents[i].graph.moves_between(executed[i][-1], target))
            for i, final in enumerate(finals):
                if final is not None and settled[i] is not None:
                    deadlock.forget(agents[i].id)   # home: its next displacement starts a fresh record
            deadlock.update(progress)
            # A planner following a complete solution (LaCAM) gets there even through long waits.
            if progress and set(progress) <= deadlock.deadlocked and not getattr(planner, "plan_is_complete", False):
                break
    for i, path in enumerate(executed):
        while len(path) > 1 and path[-1] == path[-2] and (not rotate or facing[i][-1] == facing[i][-2]):
            path.pop()
            if rotate:
                facing[i].pop()
    methods = dict(getattr(planner, "counts", {}))
    costs = [now if settled[i] is None else settled[i] for i, final in enumerate(finals) if final is not None]
    # Judged agents that got going again (or home) are no longer deadlocked: what is left names the
    # robots a stopped run left stuck.
    stuck = () if deadlock is None or not unsettled() else tuple(
        sorted(agents[i].id for i in unsettled() if agents[i].id in deadlock.deadlocked))
    return PathsResult(executed, max(costs, default=0), sum(costs), time.perf_counter() - began,
                       window_times, stuck, not unsettled(), methods,
                       max(first_finish, default=0), sum(first_finish), facing)
