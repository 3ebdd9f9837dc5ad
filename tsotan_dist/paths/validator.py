"""An independent check of planned or executed paths.

It shares no code with the planners: only `RobotGraph` (traversability and
single moves) and `swept_conflict` (the pure geometry). The motion model it
checks: a step from a to b at speed s is the canonical chain of d = dist(a, b)
<= s moves (from each cell, the first neighbour in ``graph.moves()`` order one
move closer to b), each move taking 1/d of the timestep; a finished path waits
at its last cell forever.

With headings (motion ``"rotate"``, `validate_headings`), each step is also one action of the MAPF_T
model: forward one cell in the heading, a 90-degree turn on the spot, or a wait; a turn sweeps no new
space (the disc stays where it is), so collisions are the cells' swept discs as above.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..coords import Coord
from .agent import PlanningAgent
from .geometry import swept_conflict

KINDS = ("empty", "start", "obstacle", "move", "collision", "goal_order", "heading")
# Motion "rotate": the cell one forward move reaches, per heading (0 E, 1 S, 2 W, 3 N; y grows southwards).
FORWARD = ((1, 0), (0, 1), (-1, 0), (0, -1))


@dataclass(frozen=True)
class Violation:
    kind: str
    agents: tuple[str, ...]
    t: int
    detail: str

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown violation kind {self.kind!r}; kinds are {KINDS}")


def _ordered_neighbours(graph, cell: Coord) -> list[Coord]:
    allowed = set(graph.neighbors(cell))
    return [(cell[0] + dx, cell[1] + dy) for dx, dy in graph.moves() if (cell[0] + dx, cell[1] + dy) in allowed]


def _chain(graph, a: Coord, b: Coord) -> list[Coord] | None:
    """The canonical chain from a to b within graph.speed moves, or None."""
    if a == b:
        return [a]
    depth = {b: 0}
    frontier = deque([b])
    while frontier:
        cell = frontier.popleft()
        if depth[cell] < graph.speed:
            for nxt in _ordered_neighbours(graph, cell):
                if nxt not in depth:
                    depth[nxt] = depth[cell] + 1
                    frontier.append(nxt)
    if a not in depth:
        return None
    chain = [a]
    while chain[-1] != b:
        chain.append(next(n for n in _ordered_neighbours(graph, chain[-1]) if depth.get(n) == depth[chain[-1]] - 1))
    return chain


def _at(chain: list[Coord], tau: float) -> tuple[float, float]:
    moves = len(chain) - 1
    if moves == 0:
        return chain[0]
    k = min(int(tau * moves), moves - 1)
    frac = tau * moves - k
    return (chain[k][0] + frac * (chain[k + 1][0] - chain[k][0]), chain[k][1] + frac * (chain[k + 1][1] - chain[k][1]))


def _chains_collide(chain_a, ra, chain_b, rb) -> bool:
    ka, kb = len(chain_a) - 1, len(chain_b) - 1
    cuts = sorted({0.0, 1.0} | {i / ka for i in range(1, ka)} | {j / kb for j in range(1, kb)})
    return any(swept_conflict(_at(chain_a, lo), _at(chain_a, hi), ra, _at(chain_b, lo), _at(chain_b, hi), rb)
               for lo, hi in zip(cuts, cuts[1:]))


def validate_paths(agents: Sequence[PlanningAgent], paths, *, upto: int | None = None,
                   check_goals: bool = True) -> list[Violation]:
    """Every violation of the motion model, the obstacles, the collision model and the goal order."""
    violations: list[Violation] = []
    if len(paths) != len(agents):
        return [Violation("empty", (), 0, f"{len(paths)} paths for {len(agents)} agents")]
    paths = [[(int(c[0]), int(c[1])) for c in path] for path in paths]
    chains: list[list[list[Coord]] | None] = []
    for agent, path in zip(agents, paths):
        if not path:
            violations.append(Violation("empty", (agent.id,), 0, "no cells"))
            chains.append(None)
            continue
        if path[0] != agent.start:
            violations.append(Violation("start", (agent.id,), 0, f"starts at {path[0]}, not {agent.start}"))
        steps: list[list[Coord]] | None = []
        for t, cell in enumerate(path):
            if not agent.graph.is_traversable(cell):
                violations.append(Violation("obstacle", (agent.id,), t, f"{cell} is not traversable"))
                steps = None
        if steps is not None:
            for t in range(len(path) - 1):
                chain = _chain(agent.graph, path[t], path[t + 1])
                if chain is None:
                    violations.append(Violation("move", (agent.id,), t,
                                                f"{path[t]} -> {path[t + 1]} is more than {agent.graph.speed} moves"))
                    steps = None
                    break
                steps.append(chain)
        chains.append(steps)
        if check_goals:
            pending = list(agent.goals)
            for cell in path:
                while pending and pending[0] == cell:
                    pending.pop(0)
            if pending:
                violations.append(Violation("goal_order", (agent.id,), len(path) - 1,
                                            f"goals {pending} not visited in order"))
    violations.extend(_collisions(agents, paths, chains, upto))
    return violations


def _collisions(agents, paths, chains, upto) -> list[Violation]:
    usable = [i for i, steps in enumerate(chains) if steps is not None]
    if len(usable) < 2:
        return []
    end = max(len(paths[i]) for i in usable) - 1 if upto is None else upto
    if end < 1:
        return []
    positions = np.array([[paths[i][min(t, len(paths[i]) - 1)] for t in range(end)] for i in usable])
    radii = np.array([agents[i].radius for i in usable])
    speeds = np.array([agents[i].graph.speed for i in usable])
    # Exact filter: cells at Chebyshev distance >= s_a + s_b + r_a + r_b cannot touch within the step.
    reach = radii[:, None] + radii[None, :] + speeds[:, None] + speeds[None, :]
    found = []
    for t in range(end):
        gap = np.abs(positions[:, None, t, :] - positions[None, :, t, :]).max(axis=2)
        ii, jj = np.nonzero(np.triu(gap < reach, k=1))
        for a, b in zip(ii.tolist(), jj.tolist()):
            i, j = usable[a], usable[b]
            step_i = chains[i][t] if t < len(chains[i]) else [paths[i][-1]]
            step_j = chains[j][t] if t < len(chains[j]) else [paths[j][-1]]
            if _chains_collide(step_i, agents[i].radius, step_j, agents[j].radius):
                found.append(Violation("collision", (agents[i].id, agents[j].id), t,
                                       f"during step {t}->{t + 1}: {step_i} vs {step_j}"))
    return found


def validate_headings(agents: Sequence[PlanningAgent], paths, headings, start_headings: Sequence[int], *,
                      upto: int | None = None, check_goals: bool = True) -> list[Violation]:
    """`validate_paths` on the cells, plus the rotate motion: ``headings[i][t]`` (0..3) is agent i's
    heading at timestep t, it starts at ``start_headings[i]``, and every step moves one cell forward
    in the heading it keeps, or turns 90 degrees on the spot, or waits."""
    violations = validate_paths(agents, paths, upto=upto, check_goals=check_goals)
    if len(paths) != len(agents) or len(headings) != len(agents):
        return violations + [Violation("empty", (), 0, f"{len(headings)} heading lists for {len(agents)} agents")]
    for agent, path, heads, first in zip(agents, paths, headings, start_headings):
        heads = [int(h) for h in heads]
        if len(heads) != len(path):
            violations.append(Violation("heading", (agent.id,), 0, f"{len(heads)} headings for {len(path)} cells"))
            continue
        if any(h not in (0, 1, 2, 3) for h in heads):
            violations.append(Violation("heading", (agent.id,), 0, f"headings must be 0..3, got {sorted(set(heads))}"))
            continue
        if heads and heads[0] != first:
            violations.append(Violation("start", (agent.id,), 0, f"starts facing {heads[0]}, not {first}"))
        for t in range(len(path) - 1):
            (x, y), (nx, ny) = path[t], path[t + 1]
            h, nh = heads[t], heads[t + 1]
            if (x, y) == (nx, ny):
                ok = (nh - h) % 4 in (0, 1, 3)
                what = f"turns from {h} to {nh} in one step"
            else:
                dx, dy = FORWARD[h]
                ok = nh == h and (nx, ny) == (x + dx, y + dy)
                what = f"{(x, y)} facing {h} -> {(nx, ny)} facing {nh} is not a forward move"
            if not ok:
                violations.append(Violation("heading", (agent.id,), t, what))
                break
    return violations
