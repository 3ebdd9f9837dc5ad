"""Turning a valid plan on cells into a valid plan with headings (motion "rotate").

A collision-free plan on cells (one move per timestep, vertex and swap conflicts only) fixes, for
every cell, the order in which robots visit it. `add_turns` executes that plan under the rotate
motion the way an action-dependency graph does (Hönig et al., "Persistent and robust execution of
MAPF schedules in warehouses", RA-L 2019): each robot goes through its own cells in order, turning
on the spot (a quarter turn per timestep, the shorter way) until it faces the next cell, and moves
into a cell only once every robot that visits that cell before it in the plan has left it, in an
earlier timestep. Turns are only delays, and delays cannot deadlock such an execution: the visit
orders come from one plan, so the dependencies have no cycle, and at every timestep the robot whose
next move is earliest in the plan can turn or move. Two robots are never on one cell at once, and
never exchange cells (that would be two robots each entering before the other left, which the cell
plan excludes). The result arrives later
than the cell plan by at most the turns and the waits they cause; it is a fallback where the
search over (cell, heading) states runs out of budget (`lacam.LaCAMPlanner`).
"""

from __future__ import annotations

from typing import Sequence

from ..coords import Coord

HEADING_OF = {(1, 0): 0, (0, 1): 1, (-1, 0): 2, (0, -1): 3}


def add_turns(paths: Sequence[Sequence[Coord]], headings: Sequence[int],
              max_steps: int | None = None) -> tuple[list[list[Coord]], list[list[int]]]:
    """Cells and headings per timestep for every robot, from a collision-free cell plan
    (``paths[i][t]``, single 4-connected moves) and the start headings."""
    n = len(paths)
    visits: list[list[Coord]] = []       # each robot's cells without its waits
    order: dict[Coord, list[tuple[int, int]]] = {}   # cell -> (robot, visit index), in plan order
    events = []
    for i, path in enumerate(paths):
        mine = [tuple(path[0])]
        events.append((0, i, 0, mine[0]))
        for t in range(1, len(path)):
            if tuple(path[t]) != mine[-1]:
                mine.append(tuple(path[t]))
                events.append((t, i, len(mine) - 1, mine[-1]))
        visits.append(mine)
    for _, i, k, cell in sorted(events):
        order.setdefault(cell, []).append((i, k))
    rank = {(i, k): r for cell, queue in order.items() for r, (i, k) in enumerate(queue)}
    at = [0] * n                              # visit index each robot stands at
    left_at = [dict() for _ in range(n)]      # visit index -> timestep at which the robot left it
    heading = [int(h) for h in headings]
    out_cells = [[visits[i][0]] for i in range(n)]
    out_heads = [[heading[i]] for i in range(n)]
    limit = max_steps if max_steps is not None else 4 * sum(len(v) for v in visits) + 8
    t = 0
    while any(at[i] < len(visits[i]) - 1 for i in range(n)):
        if t >= limit:
            raise RuntimeError("add_turns made no progress: the cell plan is not collision-free")
        ready = {}   # robot -> (the previous visitor of its next cell, that visit's index) or None
        for i in range(n):
            k = at[i]
            if k < len(visits[i]) - 1:
                here, there = visits[i][k], visits[i][k + 1]
                want = HEADING_OF[(there[0] - here[0], there[1] - here[1])]
                if heading[i] != want:
                    heading[i] = (heading[i] + (1 if (want - heading[i]) % 4 <= 2 else 3)) % 4
                else:
                    r = rank[(i, k + 1)]
                    before = order[there][r - 1] if r else None
                    if before is None or left_at[before[0]].get(before[1], t) < t:
                        ready[i] = None
                    else:
                        ready[i] = before
        # Robots whose next cell's previous visitor leaves it in this very step move too (a robot
        # following another, or a ring of them, as in the cell plan): the largest such set.
        changed = True
        while changed:
            changed = False
            for i, before in list(ready.items()):
                if before is not None and not (before[0] in ready and at[before[0]] == before[1]):
                    del ready[i]
                    changed = True
        for i in ready:
            left_at[i][at[i]] = t
            at[i] += 1
        for i in range(n):
            out_cells[i].append(visits[i][at[i]])
            out_heads[i].append(heading[i])
        t += 1
    return out_cells, out_heads
