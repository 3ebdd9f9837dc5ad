"""What the policy tests share: a brute-force optimum and a cost source that records what it gathered."""

from __future__ import annotations

import itertools
import math


def brute_force_makespan(costs, idle=None):
    """Optimal open-route makespan by enumerating every assignment and order."""
    n, m = len(costs), costs[0].shape[0] - 1
    best = math.inf
    for owners in itertools.product(range(n), repeat=m):
        worst = 0.0
        for i in range(n):
            mine = [j + 1 for j in range(m) if owners[j] == i]
            if not mine:
                continue
            route_best = min(sum(costs[i][a, b] for a, b in zip((0,) + order, order))
                             for order in itertools.permutations(mine))
            worst = max(worst, route_best)
            if worst >= best:
                break
        best = min(best, worst)
    return best


class RecordingSource:
    """Wraps a cost source and keeps every gathered request and matrices."""

    def __init__(self, inner):
        self.inner, self.rounds = inner, []

    def gather(self, request):
        matrices = self.inner.gather(request)
        self.rounds.append((request, matrices))
        return matrices


def assert_sound(result: dict) -> None:
    """A finished mission kept every promise: all tasks done, safe paths, Ω ≤ J at every decision, no repair."""
    from tsotan_dist.result_validation import executed_path_violations

    assert result["completed"], result["stopped_reason"]
    assert all(task["status"] == "completed" for task in result["tasks"])
    assert executed_path_violations(result) == []
    assert not [e for e in result["events"] if e["type"] == "invariant_violated"]
    for bound in result["bounds"]:
        assert bound["omega"] <= bound["assignment_makespan"] + 1e-6, bound


def tiny_mission(seed: int, method: str, robots: int = 2, queued: int = 2, probability: float = 0.3):
    """A mission small enough for brute force (10x10 map, 3 initial tasks), and its robots' graphs."""
    from tsotan_dist.config import spec_from_dict
    from tsotan_dist.graphs import RobotGraph
    from tsotan_dist.mission import build_mission

    spec = spec_from_dict({"map": {"generator": "random", "width": 10, "height": 10, "seed": seed % 7},
                           "robots": {"count": robots},
                           "tasks": {"initial": 3, "queued": queued, "probability": probability},
                           "tsotan": {"method": method, "execution_horizon": 3, "planning_window": 6}})
    setup = build_mission(spec, seed)
    return setup, {r.id: RobotGraph.for_robot(setup.grid, r) for r in setup.robots}


def optimum_now(policy, grid, t: int):
    """Brute-force optimum of the policy's real state at t (every open task, every robot that can take
    tasks, from where it stands), or None with no robot or no task."""
    import numpy as np

    from tsotan_dist.cost_source import CostRequest, LocalCostSource, RouteStart
    from tsotan_dist.graphs import RobotGraph

    robots = [r for r in policy.live_robots() if r.parked_until <= t]
    tasks = [task.cell for task in policy.open_tasks]
    if not robots or not tasks:
        return None
    source = LocalCostSource({r.id: RobotGraph.for_robot(grid, r.spec) for r in robots})
    matrices = source.gather(CostRequest(0, tuple(tasks), {r.id: RouteStart(r.cell) for r in robots}, policy.occupied))
    return brute_force_makespan([np.asarray(matrices[r.id]) for r in robots])
