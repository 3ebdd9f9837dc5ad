"""The path-finding view of a robot: its graph, where it stands, what it must still visit."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..coords import Coord, as_coord
from ..graphs import RobotGraph


@dataclass(frozen=True)
class PlanningAgent:
    """One robot for one planning call.

    ``goals`` are visited in order; ``()`` means parked: the agent prefers to
    stay on ``start`` but may step aside and come back. ``heading`` (0 E, 1 S, 2 W, 3 N) is set for
    motion ``"rotate"`` (it must turn before it moves off in another direction) and None for
    ``"grid"``.
    """

    id: str
    graph: RobotGraph
    start: Coord
    goals: tuple[Coord, ...]
    radius: float
    heading: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", as_coord(self.start))
        object.__setattr__(self, "goals", tuple(as_coord(g) for g in self.goals))
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"agent {self.id}: radius must be a positive number, got {self.radius!r}")
        if self.heading is not None and (isinstance(self.heading, bool) or self.heading not in (0, 1, 2, 3)):
            raise ValueError(f"agent {self.id}: heading must be 0 (E), 1 (S), 2 (W) or 3 (N), got {self.heading!r}")

    @property
    def speed(self) -> int:
        return self.graph.speed

    @property
    def targets(self) -> tuple[Coord, ...]:
        """The goal sequence the search works with: a parked agent's only target is its own cell."""
        return self.goals if self.goals else (self.start,)


def refuse_headings(agents, planner: str) -> None:
    """What a planner that does not plan headings yet does with robots that have one: a one-line
    error, rather than grid moves a rotate robot cannot make."""
    if any(agent.heading is not None for agent in agents):
        raise ValueError(f"planner {planner!r} does not plan headings (motion 'rotate') yet: use 'lacam' or 'auto'")
