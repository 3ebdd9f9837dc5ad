"""The default planner: chosen from the crowd's size and density (``--planner auto``).

The rule (docs/paths.md, "Which planner by default"): PBS when the crowd is small and sparse
(at most `PBS_MAX_AGENTS` agents on at most `PBS_MAX_DENSITY` of the free cells of their
graph), LaCAM otherwise. PBS plans near-optimal windows where it finds a priority order, but it
is incomplete and its search grows with the crowd: measured, it jams from K = 200 on
random-32-32-20 and where it still solves large crowds it is several times slower than LaCAM
and no better. LaCAM is complete (given its budget) and falls back on PIBT, so wherever a
shipped planner succeeds the default succeeds too.
"""

from __future__ import annotations

from typing import Callable, Sequence

from ..coords import Coord
from .agent import PlanningAgent

PBS_MAX_AGENTS = 32
PBS_MAX_DENSITY = 0.05


def choose_planner(agents: Sequence[PlanningAgent]) -> str:
    """``"pbs"`` or ``"lacam"`` for these agents, by the rule above."""
    if not agents:
        return "pbs"
    free = int(agents[0].graph.mask.sum())
    density = len(agents) / max(1, free)
    return "pbs" if len(agents) <= PBS_MAX_AGENTS and density <= PBS_MAX_DENSITY else "lacam"


class AutoPlanner:
    """The planner `choose_planner` names for the first non-empty call, then that one for good
    (a mission keeps one planner: switching would drop LaCAM's cached solution or PBS's history)."""

    def __init__(self, factory: Callable[..., object], **params) -> None:
        self.factory = factory      # `planner.make_planner`
        self.params = params
        self.chosen = None
        self.progress = None

    def plan(self, agents: Sequence[PlanningAgent], window: int) -> list[list[Coord]]:
        if not agents:
            return []
        if self.chosen is None:
            # Only LaCAM plans headings (motion "rotate") so far.
            self.name = "lacam" if any(agent.heading is not None for agent in agents) else choose_planner(agents)
            params = dict(self.params)
            if self.name != "lacam":
                params.pop("node_limit", None)
                params.pop("refine_trials", None)
            self.chosen = self.factory(self.name, **params)
            if self.name == "lacam":
                self.chosen.progress = self.progress
        return self.chosen.plan(agents, window)

    @property
    def counts(self) -> dict[str, int]:
        return dict(getattr(self.chosen, "counts", {}))

    @property
    def last_method(self) -> str | None:
        return getattr(self.chosen, "last_method", None)

    @property
    def last_headings(self) -> list[list[int]] | None:
        return getattr(self.chosen, "last_headings", None)

    @property
    def plan_is_complete(self) -> bool:
        return bool(getattr(self.chosen, "plan_is_complete", False))
