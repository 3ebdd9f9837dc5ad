"""LaCAM's complete solution as the plan to fall back on, improved window by window by PBS.

Every window PBS gets ``time_limit_s`` first: when it finds a priority order, its
window plan (near-optimal, RHCR's quality) is taken. Otherwise the window follows
LaCAM's one-shot solution from where the robots stand (`LaCAMPlanner`: its cached
continuation while the robots follow it, a new search after PBS windows moved
them elsewhere, PIBT if the search runs out of budget). In a crowd where PBS keeps
failing its budget would be wasted every window, so after a failure PBS sits out
1, 2, 4, ... (at most ``max_skip``) windows, back to every window once it succeeds
(`planner.BackOff`).

PBS windows may also stop making progress (robots shuffling around a knot that
only LaCAM untangles): a PBS window after which the robots' remaining work (the
sum of their goal sequences' lower bounds, over the robots whose goals are what
is left of the previous call's, so that tasks assigned meanwhile in a mission do
not count) did not shrink counts as a failure that benches PBS for
``4 * max_skip`` windows, during which LaCAM's solution is followed. So the
planner always gets there as LaCAM does, and says so with ``plan_is_complete``
(a windowed run does not stop on its deadlock detector).
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from ..coords import Coord
from .agent import PlanningAgent, refuse_headings
from .lacam import LaCAMPlanner
from .lowlevel import lower_bound
from .pbs import priority_search
from .planner import BackOff


class LaCAMPBSPlanner:
    def __init__(self, time_limit_s: float = 1.0, rng: np.random.Generator | None = None,
                 lacam_time_limit_s: float = 30.0, node_limit: int = 10_000, max_skip: int = 8) -> None:
        if not time_limit_s > 0:
            raise ValueError(f"time_limit_s must be positive, got {time_limit_s!r}")
        self.time_limit_s = time_limit_s
        self.node_limit = node_limit
        self.max_skip = max_skip
        self.lacam = LaCAMPlanner(lacam_time_limit_s, rng)
        self.counts: dict[str, int] = {}
        self.last_method: str | None = None
        self._backoff = BackOff(max_skip)
        self._work: dict[str, tuple[tuple, int]] = {}   # per robot at the latest call: (goals, lower bound)

    @property
    def plan_is_complete(self) -> bool:
        return True

    def plan(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        if not agents:
            return []
        refuse_headings(agents, "lacam+pbs")
        work = {agent.id: (agent.goals, lower_bound(agent)) for agent in agents}
        if self.last_method == "pbs" and not self._progressed(work):
            self._backoff.skip = 4 * self.max_skip    # PBS stalled: follow LaCAM for a while
        self._work = work
        if self._backoff.ready():
            paths = priority_search(agents, window, time.perf_counter() + self.time_limit_s, self.node_limit)
            if paths is not None:
                self._backoff.succeeded()
                return self._record("pbs", paths)
            self._backoff.failed()
        paths = self.lacam.plan(agents, window)
        return self._record(self.lacam.last_method, paths)

    def _progressed(self, work: dict[str, tuple[tuple, int]]) -> bool:
        """Whether the remaining work of the robots still on the previous call's goals shrank."""
        before = after = 0
        for name, (goals, bound) in work.items():
            previous = self._work.get(name)
            # Comparable when no goal was added: the goals are a suffix of the previous ones.
            if previous is not None and (not goals or previous[0][len(previous[0]) - len(goals):] == goals):
                before += previous[1]
                after += bound
        return after < before or before == 0

    def _record(self, method: str, paths: list[list[Coord]]) -> list[list[Coord]]:
        self.counts[method] = self.counts.get(method, 0) + 1
        self.last_method = method
        return paths
