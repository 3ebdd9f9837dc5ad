"""Windowed conflict-based search (Sharon et al. 2015; RHCR, Li et al. 2021).

Best-first search over constraint trees. Only conflicts in the first
``window`` steps are resolved. A continuous conflict is a pair of moves made
during the same step (waits included). When the robots would overlap standing
where the step ends, each branch forbids one of them that cell at that time;
otherwise each branch forbids one agent's exact move during that step. Either
way every solution satisfies at least one branch.
Nodes are ordered by sum of costs (parked agents weighted, see `lowlevel`), ties
to the node with fewer conflicts.
"""

from __future__ import annotations

import heapq
import time
from typing import Sequence


from ..coords import Coord
from .agent import PlanningAgent
from .conflicts import ConflictFinder
from .geometry import swept_conflict
from .lowlevel import MoveConstraints, plan_single
from .motion import move_table


def conflict_search(agents: Sequence[PlanningAgent], window: int, deadline: float,
                    node_limit: int) -> list[list[Coord]] | None:
    finder = ConflictFinder(agents, window)
    roots = [plan_single(agent, window) for agent in agents]
    if any(found is None for found in roots):
        return None
    constraints = [MoveConstraints() for _ in agents]
    paths = [r.cells for r in roots]
    costs = [r.weight for r in roots]
    conflicts = finder.all(paths)
    sequence = 0
    heap = [(sum(costs), len(conflicts), sequence, paths, costs, constraints, conflicts, finder.positions(paths))]
    while heap:
        if time.perf_counter() > deadline or sequence >= node_limit:
            return None
        _, _, _, paths, costs, constraints, conflicts, positions = heapq.heappop(heap)
        if not conflicts:
            return paths
        conflict = conflicts[0]
        # Robots that would overlap standing still where the step ends: forbid being there
        # (stronger than forbidding the one move, and still every solution avoids one branch).
        ends_overlap = swept_conflict(conflict.move_a[1], conflict.move_a[1], agents[conflict.a].radius,
                                      conflict.move_b[1], conflict.move_b[1], agents[conflict.b].radius)
        for agent, (source, target) in ((conflict.a, conflict.move_a), (conflict.b, conflict.move_b)):
            table = move_table(agents[agent].graph)
            if ends_overlap:
                narrowed = constraints[agent].without_cell(conflict.t + 1, table.index(target))
            else:
                narrowed = constraints[agent].without_move(conflict.t, table.index(source), table.index(target))
            found = plan_single(agents[agent], window, narrowed)
            if found is None:
                continue
            child_paths, child_costs, child_constraints = list(paths), list(costs), list(constraints)
            child_paths[agent], child_costs[agent], child_constraints[agent] = found.cells, found.weight, narrowed
            child_positions = positions.copy()
            child_positions[agent] = finder.positions([found.cells])[0]
            # Only the replanned agent's conflicts change.
            child_conflicts = sorted([c for c in conflicts if agent not in (c.a, c.b)]
                                     + finder.involving(child_paths, agent, range(len(agents)),
                                                        positions=child_positions),
                                     key=lambda c: (c.t, c.a, c.b))
            sequence += 1
            heapq.heappush(heap, (sum(child_costs), len(child_conflicts), sequence, child_paths, child_costs,
                                  child_constraints, child_conflicts, child_positions))
    return None

