"""The `Planner` seam and the fallback chain every planner ends in (the planners by name: `registry.py`).

A planner never raises on a hard instance and never runs unbounded: when its
search runs out of budget (or, for PBS, which is incomplete, finds no
priority order) it hands over to the next method of its chain: CBS -> PBS ->
prioritized planning -> PIBT, or PBS -> CBS -> prioritized -> PIBT. PIBT
(`pibt.py`) always answers, in time linear in the agents, with a window that is
collision-free whenever the starts are and in which agents keep moving towards
their targets, so no window is planned by "everybody waits". Each
search method gets the planner's whole time budget; one that ran out of it sits
out the next 1, 2, 4 ... 8 windows (`BackOff`). ``planner.counts`` says how many
plans each method produced, ``planner.last_method`` which one produced the latest.
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Callable, Protocol, Sequence

import numpy as np

from ..coords import Coord
from .agent import PlanningAgent, refuse_headings
from .conflicts import ConflictFinder
from .lowlevel import Reservations, lower_bound, plan_single
from .motion import move_table
from .pibt import PIBTPlanner


class Planner(Protocol):
    def plan(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        """One path per agent, collision-free for steps 0 .. window-1, each visiting its goals in order."""
        ...


def reservations_for(agents: Sequence[PlanningAgent], paths: Sequence[Sequence[Coord] | None], agent: int,
                     above, window: int) -> Reservations:
    """The trajectories of agents ``above`` that ``agent`` must avoid in the window."""
    others = [(paths[j], agents[j].radius, move_table(agents[j].graph)) for j in above if paths[j] is not None]
    return Reservations(agents[agent].radius, agents[agent].graph.grid.width, others, window)


def prioritized(agents: Sequence[PlanningAgent], window: int, order: Sequence[int],
                deadline: float) -> list[list[Coord]] | None:
    """Plan agents one by one in ``order``, each avoiding all planned before it; None if one fails."""
    paths: list[list[Coord] | None] = [None] * len(agents)
    for rank, i in enumerate(order):
        if time.perf_counter() > deadline:
            return None
        found = plan_single(agents[i], window, reservations_for(agents, paths, i, order[:rank], window))
        if found is None:
            return None
        paths[i] = found.cells
    return paths


class BackOff:
    """When a search that keeps failing sits out: 1, 2, 4, ... (at most ``max_skip``) calls after
    consecutive failures, every call again after a success."""

    def __init__(self, max_skip: int = 8) -> None:
        self.max_skip = max_skip
        self.skip = 0        # calls still to sit out
        self.next_skip = 1   # how many after the next failure

    def ready(self) -> bool:
        """Whether to try the search in this call (counts a call sat out)."""
        if self.skip:
            self.skip -= 1
            return False
        return True

    def failed(self) -> None:
        self.skip = self.next_skip
        self.next_skip = min(2 * self.next_skip, self.max_skip)

    def succeeded(self) -> None:
        self.next_skip = 1


class FallbackChain:
    """What every planner shares: its searches tried in order, each with the full budget, then
    prioritized planning (a few orders), then PIBT. Subclasses name their `searches`.

    No wasted budgets: a search that ran out of time in a window sits out the next windows
    (`BackOff`), so in a crowd where, say, CBS cannot finish, PBS or PIBT plan directly instead of
    after a lost second every window. Failures within the budget (PBS finding no order) do not
    back off: they are cheap, and planning stays deterministic for a seed.
    """

    def __init__(self, time_limit_s: float, rng: np.random.Generator | None, node_limit: int,
                 attempts: int = 3) -> None:
        self.time_limit_s = time_limit_s
        self.node_limit = node_limit
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.attempts = attempts
        self.counts: Counter[str] = Counter()
        self.last_method: str | None = None
        self.pibt = PIBTPlanner(self.rng)
        self.backoff: dict[str, BackOff] = {}

    def searches(self) -> tuple[tuple[str, Callable], ...]:
        """``(name, search(agents, window, deadline, node_limit) -> paths | None)`` in the order to try."""
        raise NotImplementedError

    def plan(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        if not agents:
            return []
        refuse_headings(agents, type(self).__name__.removesuffix("Planner").lower())
        for name, search in self.searches():
            backoff = self.backoff.setdefault(name, BackOff())
            if not backoff.ready():
                continue
            deadline = time.perf_counter() + self.time_limit_s
            paths = search(agents, window, deadline, self.node_limit)
            if paths is not None:
                backoff.succeeded()
                return self.record(name, paths)
            if time.perf_counter() >= deadline:
                backoff.failed()
        return self.fallback(agents, window)

    def record(self, method: str, paths: list[list[Coord]]) -> list[list[Coord]]:
        self.counts[method] += 1
        self.last_method = method
        return paths

    def fallback(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        """Prioritized planning in a few orders (backing off like the searches), then PIBT (which
        always answers)."""
        backoff = self.backoff.setdefault("prioritized", BackOff())
        if backoff.ready():
            deadline = time.perf_counter() + self.time_limit_s
            # Agents with the longest way to go first: they are the hardest to fit in later.
            order = sorted(range(len(agents)), key=lambda i: (-lower_bound(agents[i]), i))
            for attempt in range(self.attempts):
                paths = prioritized(agents, window, order, deadline)
                if paths is not None and not ConflictFinder(agents, window).all(paths, first_only=True):
                    backoff.succeeded()
                    return self.record("prioritized", paths)
                order = [int(i) for i in self.rng.permutation(len(agents))]
            if time.perf_counter() >= deadline:
                backoff.failed()
        return self.record("pibt", self.pibt.plan(agents, window))
