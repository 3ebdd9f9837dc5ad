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
