"""PIBT (priority inheritance with backtracking; Okumura et al., AIJ 2022) for our motion model.

One call of `PIBTStep.run` gives every agent one move for the next timestep,
collision-free in the continuous model (`step_conflict` on canonical chains,
each robot on its own graph with its own radius and speed). Agents are taken
in decreasing priority; an agent tries its moves in increasing distance to its
target. A move is *blocked* by every undecided agent whose standing still would
collide with it; those agents are pushed (called recursively with the move held
as a tentative reservation), so priority is inherited down the push chain.

Generalising the vertex model: with radii and chains of several moves a move
can be blocked by several agents. When a later blocker fails after earlier ones
moved, the attempt is rolled back (a journal of decisions) and the failed agent
stays where it is for good in this step, as in PIBT; so every agent fails at most
once per step and the decided moves are always collision-free with each other
and with every undecided agent standing still. An agent nobody pushed can
therefore always wait: a step from a collision-free configuration always
succeeds (unless moves are forced, see ``forced``, as LaCAM's constraints do).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..coords import Coord
from .agent import PlanningAgent, refuse_headings
from .geometry import step_conflict
from .lowlevel import complete_path, lower_bound
from .motion import move_table


@dataclass(frozen=True)
class Move:
    """One agent's step: destination cell index and the canonical chain (cells and indices)."""

    dest: int
    chain: tuple[Coord, ...]
    cells: tuple[int, ...]


class Crowd:
    """The fixed part of a set of agents: graphs, radii, targets and their distance fields (flat)."""

    def __init__(self, agents: Sequence[PlanningAgent]) -> None:
        by_graph: dict[int, tuple] = {}
        for agent in agents:
            by_graph.setdefault(id(agent.graph), (agent.graph, []))[1].extend(agent.targets)
        for graph, targets in by_graph.values():
            graph.distance_fields(targets)   # one batched breadth-first search per graph, then cached
        for agent in agents:
            lower_bound(agent)   # raises UnreachableGoal, as the searches' low level does
        self.agents = list(agents)
        self.tables = [move_table(agent.graph) for agent in agents]
        self.radii = [float(agent.radius) for agent in agents]
        self.width = agents[0].graph.grid.width if agents else 1
        widest = max(self.radii, default=0.0)
        # Two chains come within r + r' only if some of their cells are within Chebyshev
        # distance < r + r' + 1 (every point of a chain is within 1/2 of one of its cells).
        self.offsets = []
        for radius in self.radii:
            reach = math.ceil(radius + widest + 1) - 1
            self.offsets.append(tuple(dy * self.width + dx for dy in range(-reach, reach + 1)
                                      for dx in range(-reach, reach + 1)))
        self.targets = [tuple(self.tables[i].index(c) for c in agent.targets) for i, agent in enumerate(agents)]
        self._fields = [[None] * len(t) for t in self.targets]
        self._moves: dict[tuple[int, int], list[Move]] = {}
        self._near: dict[tuple[int, int, int, int], tuple[int, ...]] = {}

    def field(self, i: int, goal: int) -> np.ndarray:
        """Moves to agent i's ``goal``-th target from every cell (flat, ``inf`` where unreachable)."""
        found = self._fields[i][goal]
        if found is None:
            found = self.tables[i].flat_field(self.agents[i].targets[goal])
            self._fields[i][goal] = found
        return found

    def moves(self, i: int, cell: int) -> list[Move]:
        """Agent i's one-step moves from ``cell`` (waiting first)."""
        table = self.tables[i]
        key = (id(table), cell)
        found = self._moves.get(key)
        if found is None:
            found = [Move(dest, chain, cells) for dest, chain, cells in table.moves_from(cell)]
            self._moves[key] = found
        return found

    def near(self, i: int, move: Move) -> tuple[int, ...]:
        """Cells within which another agent's chain could touch agent i making ``move``."""
        offsets = self.offsets[i]
        key = (id(self.tables[i]), len(offsets), move.cells[0], move.dest)
        found = self._near.get(key)
        if found is None:
            found = tuple(sorted({c + o for c in move.cells for o in offsets}))
            self._near[key] = found
        return found

    def advance(self, i: int, visited: int, cell: int) -> int:
        """Targets visited after standing on ``cell`` (goals count in order, several at once if equal)."""
        targets = self.targets[i]
        while visited < len(targets) and targets[visited] == cell:
            visited += 1
        return visited

    def goal_of(self, i: int, visited: int) -> int:
        """The target agent i heads for: its next one, or its last once all are visited."""
        return min(visited, len(self.targets[i]) - 1)


class PIBTStep:
    """One PIBT timestep from configuration ``here`` (cell index per agent)."""

    def __init__(self, crowd: Crowd, here: Sequence[int], visited: Sequence[int], rng: np.random.Generator) -> None:
        self.crowd = crowd
        self.here = list(here)
        self.fields = [crowd.field(i, crowd.goal_of(i, v)) for i, v in enumerate(visited)]
        self.rng = rng
        n = len(here)
        self.decided: list[Move | None] = [None] * n
        self.busy = [False] * n              # on the push stack: holding a tentative move
        self.failed = [False] * n
        self.standing: dict[int, list[int]] = {}
        for i, cell in enumerate(self.here):
            self.standing.setdefault(cell, []).append(i)
        self.claimed: dict[int, list[tuple[int, Move]]] = {}    # decided and tentative chains by cell
        self.journal: list[int] = []

    # -- bookkeeping ---------------------------------------------------------------
    def _claim(self, i: int, move: Move) -> None:
        for cell in move.cells:
            self.claimed.setdefault(cell, []).append((i, move))

    def _release(self, i: int, move: Move) -> None:
        for cell in move.cells:
            entries = self.claimed[cell]
            entries.remove((i, move))

    def _decide(self, i: int, move: Move) -> None:
        self.decided[i] = move
        self._claim(i, move)
        self.journal.append(i)

    def _undo(self, mark: int) -> None:
        while len(self.journal) > mark:
            i = self.journal.pop()
            self._release(i, self.decided[i])
            self.decided[i] = None

    def _wait(self, i: int) -> Move:
        return self.crowd.moves(i, self.here[i])[0]

    # -- geometry ------------------------------------------------------------------
    def _free(self, i: int, move: Move) -> bool:
        """No decided or tentative chain collides with agent i making ``move``."""
        radius = self.crowd.radii[i]
        radii = self.crowd.radii
        seen = set()    # an agent holds one chain at a time, listed under each of its cells
        for cell in self.crowd.near(i, move):
            for j, other in self.claimed.get(cell, ()):
                if j != i and j not in seen:
                    seen.add(j)
                    if step_conflict(move.chain, radius, other.chain, radii[j]):
                        return False
        return True

    def _blockers(self, i: int, move: Move) -> list[int]:
        """Undecided agents, not on the push stack, whose standing still collides with ``move``."""
        radius = self.crowd.radii[i]
        found = []
        for cell in self.crowd.near(i, move):
            for j in self.standing.get(cell, ()):
                if j != i and self.decided[j] is None and not self.busy[j] and j not in found \
                        and step_conflict(move.chain, radius, self._wait(j).chain, self.crowd.radii[j]):
                    found.append(j)
        return found

    def _candidates(self, i: int, pusher: int | None):
        moves = self.crowd.moves(i, self.here[i])
        field = self.fields[i]
        noise = self.rng.random(len(moves))
        if pusher is None and field[self.here[i]] == 0:
            # On its target and not pushed: waiting is the nearest move by far (every other is at
            # least one away), so the rest is only ordered if waiting fails. Most of a crowd that
            # has arrived takes this path at every step.
            yield moves[0]
            moves, noise = moves[1:], noise[1:]
        away = self.fields[pusher] if pusher is not None else None
        # Nearest to the target first; among equals, cells nobody stands on, then (when pushed) out
        # of the pusher's way, i.e. farther from its target, so that it is not pushed again next
        # step; then a seeded coin.
        keys = [(float(field[m.dest]), bool(self.standing.get(m.dest)) and m.dest != self.here[i],
                 -float(away[m.dest]) if away is not None else 0.0, float(noise[k]))
                for k, m in enumerate(moves)]
        for k in sorted(range(len(moves)), key=keys.__getitem__):
            yield moves[k]

    # -- the search ----------------------------------------------------------------
    def push(self, i: int, pusher: int | None = None) -> bool:
        """Give agent i a move that avoids every decided and tentative chain; False if none exists."""
        self.busy[i] = True
        try:
            for move in self._candidates(i, pusher):
                if not self._free(i, move):
                    continue
                mark = len(self.journal)
                blockers = self._blockers(i, move)
                if not blockers:
                    self._decide(i, move)
                    return True
                self._claim(i, move)
                blocked = None
                for j in blockers:
                    # A blocker decided meanwhile (pushed by an earlier one) is checked by `_free` below.
                    if self.decided[j] is None and (self.failed[j] or not self.push(j, i)):
                        blocked = j
                        break
                self._release(i, move)
                if blocked is None and self._free(i, move):
                    self._decide(i, move)
                    return True
                self._undo(mark)
                if blocked is not None and self.decided[blocked] is None:
                    self._stay(blocked)
            return False
        finally:
            self.busy[i] = False

    def _stay(self, j: int) -> None:
        """A pushed agent that found no move stands still for good in this step (if that is free)."""
        self.failed[j] = True
        wait = self._wait(j)
        if self._free(j, wait):
            self._decide(j, wait)

    def run(self, order: Sequence[int], forced: Mapping[int, int] | None = None) -> list[Move] | None:
        """Moves for everyone, agents taken in ``order``; ``forced`` fixes some agents' destinations
        (LaCAM's constraints), and None is returned when they cannot be honoured. Without ``forced``
        it always answers (collision-free whenever ``here`` is)."""
        # A push chain is one Python frame per agent: a crowd in one long corridor may need them all.
        sys.setrecursionlimit(max(sys.getrecursionlimit(), 2 * len(self.here) + 200))
        if forced:
            for i, dest in forced.items():
                move = next((m for m in self.crowd.moves(i, self.here[i]) if m.dest == dest), None)
                if move is None or not self._free(i, move):
                    return None
                self._decide(i, move)
            # Agents whose standing still collides with a forced move must move first.
            first = sorted({j for i in forced for j in self._blockers(i, self.decided[i])})
            for j in first:
                if self.decided[j] is None and not self.push(j):
                    return None
        for i in order:
            if self.decided[i] is None and not self.push(i):
                # Only reachable when the configuration itself is in collision: nothing better than waiting.
                self._decide(i, self._wait(i))
        return list(self.decided)


def initial_priorities(crowd: Crowd, here: Sequence[int]) -> list[float]:
    """PIBT's tie-breaking fractions in [0, 1): agents with the longer way to their first target first."""
    distances = [float(crowd.field(i, 0)[cell]) for i, cell in enumerate(here)]
    finite = [d for d in distances if math.isfinite(d)]
    scale = max(finite, default=0.0) + 1.0
    return [(d if math.isfinite(d) else 0.0) / scale for d in distances]


class PIBTPlanner:
    """Windowed PIBT: ``window`` PIBT steps, then each agent's remaining targets along shortest paths.

    It never fails from a collision-free start and takes time linear in the agents per step.
    Priorities follow the paper: an agent's priority grows by one per step until it reaches its
    next target, then drops back to its fraction; they are remembered by agent id between calls
    while its remaining targets are unchanged, so that a crowd replanned every few steps keeps
    raising the agents that have waited longest.
    """

    def __init__(self, rng: np.random.Generator | None = None) -> None:
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.counts: dict[str, int] = {}
        self.last_method: str | None = None
        self._priority: dict[str, tuple[tuple[Coord, ...], float]] = {}

    def plan(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        if not agents:
            return []
        refuse_headings(agents, "pibt")
        crowd = Crowd(agents)
        here = [crowd.tables[i].index(agent.start) for i, agent in enumerate(agents)]
        visited = [crowd.advance(i, 0, cell) for i, cell in enumerate(here)]
        fractions = initial_priorities(crowd, here)
        priority = []
        for i, agent in enumerate(agents):
            remembered = self._priority.get(agent.id)
            keep = remembered is not None and remembered[0] == agent.targets[visited[i]:]
            priority.append(remembered[1] if keep else fractions[i])
        cells = [[agent.start] for agent in agents]
        for _ in range(window):
            here, visited, priority = pibt_step(crowd, here, visited, priority, fractions, self.rng)
            for i, cell in enumerate(here):
                cells[i].append(crowd.tables[i].cell(cell))
        for i, agent in enumerate(agents):
            self._priority[agent.id] = (agent.targets[visited[i]:], priority[i])
        self.counts["pibt"] = self.counts.get("pibt", 0) + 1
        self.last_method = "pibt"
        return [complete_path(agent, path, visited[i], window) for i, (agent, path) in enumerate(zip(agents, cells))]


def pibt_step(crowd: Crowd, here: Sequence[int], visited: Sequence[int], priority: Sequence[float],
              fractions: Sequence[float], rng: np.random.Generator):
    """One timestep for everyone: new cells, targets visited and priorities."""
    moves = PIBTStep(crowd, here, visited, rng).run(priority_order(priority))
    new_here = [move.dest for move in moves]
    new_visited = [crowd.advance(i, visited[i], cell) for i, cell in enumerate(new_here)]
    return new_here, new_visited, next_priorities(crowd, visited, new_visited, new_here, priority, fractions)


def priority_order(priority: Sequence[float]) -> list[int]:
    """Agents by decreasing priority (ties by index)."""
    return sorted(range(len(priority)), key=lambda i: (-priority[i], i))


def next_priorities(crowd: Crowd, visited: Sequence[int], new_visited: Sequence[int], new_here: Sequence[int],
                    priority: Sequence[float], fractions: Sequence[float]) -> list[float]:
    """Priority + 1 for an agent still on its way; back to its fraction once it reached its next target
    or stands on its last one."""
    updated = []
    for i, cell in enumerate(new_here):
        targets = crowd.targets[i]
        arrived = new_visited[i] > visited[i] or (new_visited[i] == len(targets) and cell == targets[-1])
        updated.append(fractions[i] if arrived else priority[i] + 1.0)
    return updated
