"""LaCAM (Okumura, AAAI 2023): a complete search over configurations with PIBT as its successor generator.

The high level is a depth-first search over configurations (every agent's cell
and how many of its targets it has visited, at one timestep). Each
configuration node carries a lazily grown tree of *constraints* — "agent i goes
to cell v", added one agent at a time in the node's priority order, every move
of that agent (waiting included) in a seeded shuffled order. Expanding a node
takes its next constraint, lets PIBT (`pibt.PIBTStep` with ``forced``) fill in
every other agent's move, and pushes the resulting configuration (or, if it was
seen before, the node that holds it). A node is dropped once its constraint
tree is exhausted, that is once every combination of moves has been tried, so
on a finite graph the search finds a solution whenever one exists (LaCAM's
completeness), while PIBT's greedy steps make the first ones cheap.

The goal: every agent with goals has visited them in order and stands on its
last one; parked agents (no goals) head for their own cell but may end anywhere. Paths are collision-free at
every step: each successor is one PIBT step (continuous-space checks).
"""

from __future__ import annotations

import gc
import math
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..coords import Coord
from .agent import PlanningAgent
from .flat import FlatSearch, fits_classic
from .rotation import add_turns
from .pibt import Crowd, PIBTPlanner, PIBTStep, initial_priorities, next_priorities, priority_order
from .refine import refine


# The default refinement's work budget: neighbourhoods tried per agent (see `LaCAMPlanner`).
# Measured (docs/paths.md): on random-32-32-20 K = 100 half a trial per agent takes the sum of
# costs from 1.37 to 1.19 times its bound in 0.27 s; more buys little for its time in dense crowds.
REFINE_TRIALS_PER_AGENT = 0.5
# ... and at most this many agent-timesteps of solution per trial in all: a trial's conflict query
# scans every agent's whole path, so on a large map with a long solution (warehouse 200x120
# K = 1000: 290 steps) half a trial per agent would cost more than the search.
REFINE_WORK = 30_000_000
# Motion "rotate": agent-configurations (configurations times agents) for the search over
# (cell, heading) states before the search on cells with the turns added afterwards takes over
# (random-32-32-20 K 50: solved in 1,147 configurations; K 100 and more: none in 45,000, the
# search gets lost among headings).
ROTATE_STATE_WORK = 100_000


@contextmanager
def _without_cyclic_gc():
    """Pauses Python's cyclic garbage collector (if it runs) while a search and its refinement
    allocate: they make millions of small acyclic tuples, lists and nodes, and the collector's
    passes over the growing young generations took ~20 % of ost003d K = 100's search and ~25 % of
    its refinement (same results). Reference counting still frees everything; the collector
    resumes afterwards."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


@dataclass(eq=False)
class _Node:
    cells: tuple[int, ...]
    visited: tuple[int, ...]
    parent: _Node | None
    priority: list[float]
    order: list[int]
    # Constraints still to try: (agents, their destinations), grown breadth-first.
    tree: deque = field(default_factory=lambda: deque([((), ())]))


def _is_goal(crowd: Crowd, cells: Sequence[int], visited: Sequence[int]) -> bool:
    # Parked agents head home but may end anywhere: a robot parked on another's goal cell must not
    # make the instance unsolvable.
    return all(v == len(t) and c == t[-1] or not a.goals
               for c, v, t, a in zip(cells, visited, crowd.targets, crowd.agents))


def lacam_search(crowd: Crowd, starts: Sequence[int], rng: np.random.Generator, deadline: float,
                 node_limit: int) -> list[tuple[int, ...]] | None:
    """Configurations from ``starts`` to the goal (one per timestep), or None out of budget."""
    visited = tuple(crowd.advance(i, 0, cell) for i, cell in enumerate(starts))
    fractions = initial_priorities(crowd, starts)
    root = _Node(tuple(starts), visited, None, list(fractions), priority_order(fractions))
    explored = {(root.cells, root.visited): root}
    stack = [root]
    while stack:
        if time.perf_counter() > deadline or len(explored) > node_limit:
            return None
        node = stack[-1]
        if _is_goal(crowd, node.cells, node.visited):
            return _backtrack(node)
        if not node.tree:
            stack.pop()
            continue
        who, where = node.tree.popleft()
        if len(who) < len(starts):
            agent = node.order[len(who)]
            moves = crowd.moves(agent, node.cells[agent])
            for k in rng.permutation(len(moves)):
                node.tree.append((who + (agent,), where + (moves[int(k)].dest,)))
        step = PIBTStep(crowd, node.cells, node.visited, rng).run(node.order, dict(zip(who, where)))
        if step is None:
            continue
        cells = tuple(move.dest for move in step)
        seen = tuple(crowd.advance(i, node.visited[i], cell) for i, cell in enumerate(cells))
        known = explored.get((cells, seen))
        if known is not None:
            stack.append(known)
            continue
        priority = next_priorities(crowd, node.visited, seen, cells, node.priority, fractions)
        child = _Node(cells, seen, node, priority, priority_order(priority))
        explored[(cells, seen)] = child
        stack.append(child)
    return None   # every configuration reachable from the start was exhausted: no solution


def _backtrack(node: _Node) -> list[tuple[int, ...]]:
    configurations = []
    while node is not None:
        configurations.append(node.cells)
        node = node.parent
    return configurations[::-1]


class LaCAMPlanner:
    """One-shot LaCAM from the current configuration to every agent's last target, reused while the
    agents follow it; a window it cannot solve within its budget is planned by PIBT, which always
    answers.

    Budgets are counted in work, so that the same agents and seed give the same paths on any
    machine: ``node_limit`` configurations per search, then ``refine_trials`` neighbourhoods of
    refinement (`refine`: robots PIBT pushed off goals they had reached; default None: none
    after the flat core, whose PIBT follows guide paths (`scatter`), else
    `REFINE_TRIALS_PER_AGENT` per agent within `REFINE_WORK`; 0 for none). Wall clock is only an outer cap:
    ``time_limit_s`` for the search and its refinement together, ``refine_s`` (None: no cap of its
    own) for the refinement. Agents in the classic model (`flat.fits_classic`: one 4-connected
    graph, speed 1, small radii) are searched by the flat-array core (`flatcore`), the others by
    `lacam_search` on the general motion model.

    Windowed callers execute a prefix of each plan and call again: when the agents stand where the
    cached solution says they should, with the same remaining targets, its continuation is returned.
    """

    def __init__(self, time_limit_s: float = 60.0, rng: np.random.Generator | None = None,
                 node_limit: int = 2_000_000, refine_s: float | None = None,
                 refine_trials: int | None = None) -> None:
        if not time_limit_s > 0:
            raise ValueError(f"time_limit_s must be positive, got {time_limit_s!r}")
        if refine_s is not None and not refine_s >= 0:
            raise ValueError(f"refine_s must be >= 0 or None (no cap of its own), got {refine_s!r}")
        if refine_trials is not None and (isinstance(refine_trials, bool) or not isinstance(refine_trials, int)
                                          or refine_trials < 0):
            raise ValueError(f"refine_trials must be a non-negative integer or None, got {refine_trials!r}")
        self.time_limit_s = time_limit_s
        self.refine_s = refine_s
        self.refine_trials = refine_trials
        self.node_limit = node_limit
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.pibt = PIBTPlanner(self.rng)
        self.counts: dict[str, int] = {}
        self.last_method: str | None = None
        # (agents and their graph masks, paths, per agent and timestep the targets still to visit)
        self._solution: tuple[list[tuple], list[list[Coord]], list[list[tuple[Coord, ...]]]] | None = None
        self._offset = 0     # where the latest continuation started
        # Called with the running `flat.FlatSearch` between chunks of a long search (None: silent).
        self.progress = None
        # Motion "rotate": the headings of the latest plan's paths (None for "grid"), and of the cached
        # solution's.
        self.last_headings: list[list[int]] | None = None
        self._headings: list[list[int]] = []

    def plan(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        if not agents:
            return []
        if any(agent.heading is not None for agent in agents):
            return self._plan_rotate(agents, window)
        self.last_headings = None
        paths = self._continuation(agents, window)
        if paths is None:
            classic = fits_classic(agents)
            width = agents[0].graph.grid.width
            if classic:
                # The flat core works on cell indices y * width + x and needs none of `Crowd`'s
                # per-agent tables (whose float fields cost more than the search on large maps).
                starts = [agent.start[1] * width + agent.start[0] for agent in agents]
            else:
                crowd = Crowd(agents)
                starts = [crowd.tables[i].index(agent.start) for i, agent in enumerate(agents)]
            with _without_cyclic_gc():
                began = time.perf_counter()
                deadline = began + self.time_limit_s
                if classic:
                    search = FlatSearch(agents, starts, int(self.rng.integers(1 << 32)))
                    if search.unreachable:
                        Crowd(agents)   # raises `UnreachableGoal` naming the agent
                    found = search.run(self.node_limit, deadline, self.progress)
                else:
                    found = lacam_search(crowd, starts, self.rng, deadline, self.node_limit)
                if found is None:
                    self._solution = None
                    return self._record("pibt", self.pibt.plan(agents, window))
                if classic:
                    cells = np.asarray(found, dtype=np.int64).T
                    paths = [list(zip((column % width).tolist(), (column // width).tolist())) for column in cells]
                else:
                    paths = [[crowd.tables[i].cell(config[i]) for config in found] for i in range(len(agents))]
                trials = self.refine_trials
                if trials is None:
                    # The flat core's guided first solutions are already about as good as lacam3's
                    # (docs/paths-measurements.md): refining them cost more than the search for
                    # a few per mille.
                    trials = 0 if classic else min(math.ceil(REFINE_TRIALS_PER_AGENT * len(agents)),
                                                   REFINE_WORK // (len(agents) * len(found)))
                if trials and self.refine_s != 0:
                    cap = deadline if self.refine_s is None else min(deadline, time.perf_counter() + self.refine_s)
                    paths = refine(agents, paths, cap, trials)
            self._remember(agents, paths)
            paths = self._pad(paths, 0, window)
        return self._record("lacam", paths)

    def _plan_rotate(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        """Motion ``"rotate"`` (agents with a heading): the flat core over (cell, heading) states
        (`states.HeadingStates`) within `ROTATE_STATE_WORK` agent-configurations, then (``"lacam+turns"``)
        the core on cells with the turns added by `rotation.add_turns`; `last_headings` holds the
        returned paths' headings. Neither the refinement nor PIBT's fallback knows headings yet: when
        both searches end without a solution, "everybody waits, facing as they do" (``"wait"``,
        collision-free since the starts are)."""
        if any(agent.heading is None for agent in agents) or not fits_classic(agents):
            raise ValueError("motion 'rotate' needs a heading for every agent, one 4-connected graph of speed 1 "
                             "and radii in the classic model")
        # Windowed callers: the cached solution's continuation when the agents stand (and face) as it says.
        paths = self._continuation(agents, window)
        if paths is not None:
            t = self._offset
            self.last_headings = [h[t:] + [h[-1]] * (window + 1 - len(h[t:])) for h in self._headings]
            return self._record(self.last_method or "lacam", paths)
        width = agents[0].graph.grid.width
        starts = [agent.start[1] * width + agent.start[0] for agent in agents]
        start_headings = [agent.heading for agent in agents]
        deadline = time.perf_counter() + self.time_limit_s
        method = "lacam"
        with _without_cyclic_gc():
            search = FlatSearch(agents, starts, int(self.rng.integers(1 << 32)), "rotate", start_headings)
            found = search.run(min(self.node_limit, max(1, ROTATE_STATE_WORK // len(agents))), deadline,
                               self.progress)
            if found is not None:
                paths = [[divmod(config[i], width)[::-1] for config in found] for i in range(len(agents))]
                headings = [[config[i] for config in search.heading_configs] for i in range(len(agents))]
            else:
                # Past its budget: a plan on cells, its turns added by executing it (`rotation`).
                search = FlatSearch(agents, starts, int(self.rng.integers(1 << 32)))
                found = search.run(self.node_limit, deadline, self.progress)
                if found is not None:
                    cells = [[divmod(config[i], width)[::-1] for config in found] for i in range(len(agents))]
                    paths, headings = add_turns(cells, start_headings)
                    method = "lacam+turns"
        self._solution = None
        if found is None:
            paths = [[agent.start] for agent in agents]
            headings = [[agent.heading] for agent in agents]
            method = "wait"
        else:
            self._remember(agents, paths)
            self._headings = headings
        self.last_headings = [h + [h[-1]] * (window + 1 - len(h)) for h in headings]
        return self._record(method, self._pad(paths, 0, window))

    @property
    def plan_is_complete(self) -> bool:
        """Whether the latest plan is a LaCAM solution: collision-free all the way to every last target."""
        return self.last_method in ("lacam", "lacam+turns")

    def _record(self, method: str, paths: list[list[Coord]]) -> list[list[Coord]]:
        self.counts[method] = self.counts.get(method, 0) + 1
        self.last_method = method
        return paths

    @staticmethod
    def _setup(agents: Sequence[PlanningAgent]) -> list[tuple]:
        # The mask is replaced whenever a graph's occupied cells change: the solution is then stale.
        return [(a.id, a.graph, a.graph.mask, a.radius) for a in agents]

    @staticmethod
    def _same_setup(cached: list[tuple], agents: Sequence[PlanningAgent]) -> bool:
        return len(cached) == len(agents) and all(
            name == a.id and graph is a.graph and mask is a.graph.mask and radius == a.radius
            for (name, graph, mask, radius), a in zip(cached, agents))

    def _remember(self, agents: Sequence[PlanningAgent], paths: list[list[Coord]]) -> None:
        # Per agent and timestep: the targets it still has to visit after standing there.
        remaining = []
        for agent, path in zip(agents, paths):
            pending, per_step = list(agent.goals), []
            for cell in path:
                while pending and pending[0] == cell:
                    pending.pop(0)
                per_step.append(tuple(pending))
            remaining.append(per_step)
        self._solution = (self._setup(agents), paths, remaining)
        self._offset = 0

    def _continuation(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]] | None:
        """The cached solution from the timestep at which the agents stand as it says, if any."""
        if self._solution is None:
            return None
        setup, paths, remaining = self._solution
        if not self._same_setup(setup, agents):
            return None
        length = len(paths[0])
        # Windowed callers move forward along the solution: look after the latest match first. (A
        # configuration may recur in a refined solution; matching the earlier time again would replay
        # the same stretch forever.)
        for t in [*range(self._offset + 1, length), *range(self._offset + 1)]:
            if all(path[t] == agent.start and self._same_targets(agent, pending[t], path[-1])
                   and (agent.heading is None or (bool(self._headings) and self._headings[i][t] == agent.heading))
                   for i, (agent, path, pending) in enumerate(zip(agents, paths, remaining))):
                self._offset = t
                return self._pad(paths, t, window)
        return None

    @staticmethod
    def _same_targets(agent: PlanningAgent, pending: tuple[Coord, ...], final: Coord) -> bool:
        # A windowed caller hands a finished agent its last goal again, and a parked one no goals.
        return agent.goals == pending or (not pending and agent.goals == (final,))

    @staticmethod
    def _pad(paths: list[list[Coord]], t: int, window: int) -> list[list[Coord]]:
        out = []
        for path in paths:
            rest = list(path[t:])
            rest.extend([rest[-1]] * (window + 1 - len(rest)))
            out.append(rest)
        return out
