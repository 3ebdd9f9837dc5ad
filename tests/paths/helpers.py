from pathlib import Path

import numpy as np
import pytest

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap, read_map
from tsotan_dist.paths import PlanningAgent

MOVINGAI = Path("/work/shared/benchmarks/movingai")


def ascii_graph(text: str, connectivity: int = 4, speed: int = 1) -> RobotGraph:
    return RobotGraph(GridMap.from_ascii(text), connectivity, speed)


def agent(name, graph, start, *goals, radius=0.3) -> PlanningAgent:
    return PlanningAgent(name, graph, start, tuple(goals), radius)


def movingai_map(name: str) -> GridMap:
    path = MOVINGAI / name
    if not path.exists():
        pytest.skip(f"MovingAI map {path} is not available on this machine")
    return read_map(path)


def crowd_on(grid, count, rng, graphs, radii):
    """``count`` agents on distinct, mutually collision-free free cells, with distinct random goals."""
    free = grid.free_cells()
    picks = rng.permutation(len(free))
    agents, starts, goals = [], [], set()
    for k in picks:
        cell = free[int(k)]
        graph = graphs[len(agents) % len(graphs)]
        radius = radii[len(agents) % len(radii)]
        # Keep starts apart enough for every radius: standing discs must not overlap.
        if any(max(abs(cell[0] - s[0]), abs(cell[1] - s[1])) < 1 or
               np.hypot(cell[0] - s[0], cell[1] - s[1]) < radius + r for s, r in starts):
            continue
        goal = free[int(rng.integers(len(free)))]
        if graph.moves_between(cell, goal) == float("inf") or goal in goals:
            continue
        starts.append((cell, radius))
        goals.add(goal)
        agents.append(PlanningAgent(f"r{len(agents)}", graph, cell, (goal,), radius))
        if len(agents) == count:
            break
    return agents
