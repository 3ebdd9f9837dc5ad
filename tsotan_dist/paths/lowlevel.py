"""The low level: space-time A* for one agent on its own graph.

States are (cell, goals visited, t). Waiting is a move. Restrictions from the
high level (CBS constraints or PBS reservations) only exist before the search
horizon T = max(window, last restriction + 1), so the search stops at T and
finishes the remaining goal sequence with exact distance-field paths: the
heuristic (the goal sequence's leg times ceil(moves / speed) summed from
cached distance fields) is exact there.

Cost of a path: the timestep at which the agent arrives at its last target
for good (it then waits there forever). A parked agent's only target is its
own cell, which it visits at t = 0, so its cost is 0 if it can stay and
otherwise the time at which it is back after stepping aside; the high level
weighs that time by `PARKED_WEIGHT`.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Protocol, Sequence

from ..coords import Coord
from .agent import PlanningAgent
from .geometry import step_conflict
from .motion import MoveTable, chain_between, move_table


class Restrictions(Protocol):
    """What the high level forbids one agent; nothing is forbidden from ``horizon`` on."""

    horizon: int

    def allows(self, t: int, source: int, target: int, chain: tuple[Coord, ...], chain_cells: tuple[int, ...]) -> bool:
        ...


class MoveConstraints:
    """CBS constraints on one agent: specific moves (cell index -> cell index) forbidden during specific
    steps, and cells it may not stand on at specific timesteps."""

    def __init__(self, moves: dict[int, frozenset[tuple[int, int]]] | None = None,
                 cells: dict[int, frozenset[int]] | None = None) -> None:
        self.moves = moves or {}
        self.cells = cells or {}
        self.horizon = max(max(self.moves, default=-1) + 1, max(self.cells, default=0))

    def without_move(self, t: int, source: int, target: int) -> MoveConstraints:
        moves = dict(self.moves)
        moves[t] = moves.get(t, frozenset()) | {(source, target)}
        return MoveConstraints(moves, self.cells)

    def without_cell(self, t: int, cell: int) -> MoveConstraints:
        cells = dict(self.cells)
        cells[t] = cells.get(t, frozenset()) | {cell}
        return MoveConstraints(self.moves, cells)

    def allows(self, t, source, target, chain, chain_cells) -> bool:
        moves = self.moves.get(t)
        if moves is not None and (source, target) in moves:
            return False
        cells = self.cells.get(t + 1)
        return cells is None or target not in cells


class Reservations:
    """Trajectories of higher-priority agents (PBS) that one agent must not touch before ``horizon``."""

    def __init__(self, radius: float, width: int, others: Sequence[tuple[Sequence[Coord], float, MoveTable]],
                 horizon: int) -> None:
        self.radius = radius
        self.horizon = horizon
        self._by_time: list[dict[int, list[tuple[tuple[Coord, ...], float]]]] = [{} for _ in range(horizon)]
        widest = 0.0
        for path, other_radius, table in others:
            widest = max(widest, other_radius)
            last = len(path) - 1
            for t in range(horizon):
                a, b = path[min(t, last)], path[min(t + 1, last)]
                chain = chain_between(table, a, b)
                entry = (chain, other_radius)
                slot = self._by_time[t]
                for cell in chain:
                    slot.setdefault(cell[1] * width + cell[0], []).append(entry)
        # Two chains can only come within r + r' if some of their cells are within
        # Chebyshev distance < r + r' + 1 (every point of a chain is within 1/2 of a cell).
        reach = math.ceil(radius + widest + 1) - 1
        self._offsets = [dy * width + dx for dy in range(-reach, reach + 1) for dx in range(-reach, reach + 1)]

    def allows(self, t, source, target, chain, chain_cells) -> bool:
        if t >= self.horizon:
            return True
        slot = self._by_time[t]
        if not slot:
            return True
        radius = self.radius
        for cell in chain_cells:
            for offset in self._offsets:
                entries = slot.get(cell + offset)
                if entries:
                    for other_chain, other_radius in entries:
                        if step_conflict(chain, radius, other_chain, other_radius):
                            return False
        return True


# A parked robot's time away from its cell weighs half a working robot's time, so that
# the high level prefers moving a parked robot aside to delaying one that has goals.
PARKED_WEIGHT = 0.5


@dataclass(frozen=True)
class SinglePath:
    cells: list[Coord]
    cost: int          # timestep of the last arrival at the last target
    weight: float      # what this path adds to the high level's sum of costs


class UnreachableGoal(ValueError):
    """An agent's goal sequence cannot be completed on its own graph (``agent_id`` names the agent)."""

    def __init__(self, message: str, agent_id: str | None = None) -> None:
        super().__init__(message)
        self.agent_id = agent_id


def _leg_fields(agent: PlanningAgent):
    targets = agent.targets
    table = move_table(agent.graph)
    fields = [table.flat_field(c) for c in targets]
    indices = [table.index(c) for c in targets]
    speed = agent.speed
    legs = []
    previous = table.index(agent.start)
    for field, index in zip(fields, [previous] + indices[:-1]):
        legs.append(field[index])
    if any(math.isinf(leg) for leg in legs):
        raise UnreachableGoal(f"agent {agent.id}: goal sequence unreachable on its graph", agent.id)
    suffix = [0] * (len(targets) + 1)
    for k in range(len(targets) - 2, -1, -1):
        suffix[k] = suffix[k + 1] + math.ceil(fields[k + 1][indices[k]] / speed)
    return table, fields, indices, suffix


def lower_bound(agent: PlanningAgent) -> int:
    """Timesteps the agent needs for its goal sequence alone (0 when parked)."""
    if not agent.goals:
        return 0
    table, fields, indices, suffix = _leg_fields(agent)
    return math.ceil(fields[0][table.index(agent.start)] / agent.speed) + suffix[0]


def plan_single(agent: PlanningAgent, window: int, restrictions: Restrictions | None = None,
                expansion_limit: int = 200_000, max_cost: float = math.inf) -> SinglePath | None:
    """The cheapest path visiting the agent's targets in order under ``restrictions``.

    Returns None when no path exists, none costs at most ``max_cost`` (a caller that only
    wants cheaper paths stops early: the heuristic is a lower bound, so states are popped in
    non-decreasing cost) or the expansion limit is hit. The path
    is padded with waits to at least ``window + 1`` cells and ends on the last target.
    """
    table, fields, indices, suffix = _leg_fields(agent)
    speed = agent.speed
    count = len(indices)
    last_field = fields[-1]
    last_index = indices[-1]
    horizon = max(window, restrictions.horizon if restrictions is not None else 0)

    def advance(visited: int, cell: int) -> int:
        while visited < count and indices[visited] == cell:
            visited += 1
        return visited

    def remaining(cell: int, visited: int) -> int:
        if visited >= count:
            return math.ceil(last_field[cell] / speed)
        return math.ceil(fields[visited][cell] / speed) + suffix[visited]

    def waits_freely(cell: int, t: int) -> bool:
        if restrictions is None:
            return True
        chain = (table.cell(cell),)
        chain_cells = (cell,)
        return all(restrictions.allows(u, cell, cell, chain, chain_cells) for u in range(t, horizon))

    start = table.index(agent.start)
    start_state = (start, advance(0, start), 0)
    parents: dict[tuple[int, int, int], tuple[int, int, int] | None] = {start_state: None}
    sequence = 0
    heap = [(remaining(start_state[0], start_state[1]), 0, sequence, start_state)]
    expansions = 0
    while heap:
        # Each state is pushed once (same t, same g), so nothing popped is stale.
        f, _, _, state = heapq.heappop(heap)
        cell, visited, t = state
        if f > max_cost:
            return None
        if t == horizon or (visited == count and cell == last_index and waits_freely(cell, t)):
            return _finish(agent, table, parents, state, f, window)
        expansions += 1
        if expansions > expansion_limit:
            return None
        for target, chain, chain_cells in table.moves_from(cell):
            nxt = (target, advance(visited, target), t + 1)
            if nxt in parents:
                # Reached before at the same t, hence with the same g: keep the first parent (and
                # skip the restriction check, the search's most costly part).
                continue
            if restrictions is not None and not restrictions.allows(t, cell, target, chain, chain_cells):
                continue
            parents[nxt] = state
            sequence += 1
            # Every cell reachable from the start reaches all targets (checked in _leg_fields): finite.
            heapq.heappush(heap, (t + 1 + remaining(target, nxt[1]), -(t + 1), sequence, nxt))
    return None


def _finish(agent: PlanningAgent, table: MoveTable, parents, state, cost: float, window: int) -> SinglePath:
    states = []
    while state is not None:
        states.append(state)
        state = parents[state]
    states.reverse()
    cells = [table.cell(s[0]) for s in states]
    weight = cost if agent.goals else PARKED_WEIGHT * cost
    return SinglePath(complete_path(agent, cells, states[-1][1], window), int(cost), weight)


def complete_path(agent: PlanningAgent, cells: list[Coord], visited: int, window: int) -> list[Coord]:
    """Extend ``cells`` (targets[:visited] already visited) with exact shortest legs through the remaining
    targets, ending on the last one, padded with waits to ``window + 1`` cells. Nothing is avoided."""
    targets = agent.targets
    speed = agent.speed
    pending = list(targets[visited:])
    if not pending and cells[-1] != targets[-1]:
        pending = [targets[-1]]
    table = move_table(agent.graph)
    for goal in pending:
        moves = table.shortest_path(cells[-1], goal)
        cells.extend(moves[speed::speed])
        if cells[-1] != goal:
            cells.append(goal)
    while len(cells) < window + 1:
        cells.append(cells[-1])
    return cells
