"""The `tsotan paths` instance (docs/paths.md), read and checked."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..graphs import RobotGraph, RobotSpec
from ..maps import GridMap, MapError
from .agent import PlanningAgent
from .flat import fits_classic
from .geometry import swept_conflict


class InstanceError(ValueError):
    """An instance that cannot be planned: the message is one line for the user."""


@dataclass(frozen=True)
class PathsInstance:
    grid: GridMap
    agents: tuple[PlanningAgent, ...]
    window: int
    horizon: int
    motion: str = "grid"


HEADING_NAMES = "ESWN"


def _heading(raw: dict, motion: str):
    """An agent's ``"heading"`` (E, S, W, N or 0..3; default E) for motion "rotate"; None for "grid"."""
    value = raw.get("heading", "E")
    if motion == "grid":
        if "heading" in raw:
            raise InstanceError("'heading' needs \"motion\": \"rotate\"")
        return None
    if isinstance(value, str) and len(value) == 1 and value.upper() in HEADING_NAMES:
        return HEADING_NAMES.index(value.upper())
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 3:
        return value
    raise InstanceError(f"'heading' must be one of E, S, W, N (or 0..3), got {value!r}")


def _positive_int(data: dict, key: str, default: int) -> int:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InstanceError(f"{key!r} must be a positive integer, got {value!r}")
    return value


def parse_instance(data) -> PathsInstance:
    """Build the agents (robots with equal connectivity and speed share one graph, hence its distance fields)."""
    if not isinstance(data, dict):
        raise InstanceError("the instance must be a JSON object")
    try:
        rows = data["map"]["rows"]
        grid = GridMap(tuple(rows))
    except (KeyError, TypeError):
        raise InstanceError("'map' must be an object with 'rows' (a list of strings)") from None
    except MapError as error:
        raise InstanceError(f"map: {error}") from None
    window, horizon = _positive_int(data, "window", 10), _positive_int(data, "horizon", 5)
    if horizon > window:
        raise InstanceError(f"horizon {horizon} exceeds window {window}")
    raw_agents = data.get("agents")
    if not isinstance(raw_agents, list) or not raw_agents:
        raise InstanceError("'agents' must be a non-empty list")
    motion = data.get("motion", "grid")
    if motion not in ("grid", "rotate"):
        raise InstanceError(f"'motion' must be \"grid\" or \"rotate\", got {motion!r}")
    graphs: dict[tuple[int, int], RobotGraph] = {}
    agents = []
    for i, raw in enumerate(raw_agents):
        if not isinstance(raw, dict):
            raise InstanceError(f"agent {i} must be an object")
        name = str(raw.get("id", f"a{i}"))
        try:
            spec = RobotSpec(name, raw.get("start"), raw.get("radius", 0.3), raw.get("speed", 1),
                             raw.get("connectivity", 4))
            goals = tuple(tuple(goal) for goal in raw.get("goals", []))
            agent_graph = graphs.setdefault((spec.connectivity, spec.speed),
                                            RobotGraph(grid, spec.connectivity, spec.speed))
            agent = PlanningAgent(name, agent_graph, spec.start, goals, spec.radius, _heading(raw, motion))
        except (ValueError, TypeError) as error:
            raise InstanceError(f"agent {name}: {error}") from None
        for cell in (agent.start, *agent.goals):
            if not agent_graph.is_traversable(cell):
                raise InstanceError(f"agent {name}: {list(cell)} is an obstacle or off the map")
        here = agent.start
        for goal in agent.goals:
            if math.isinf(agent_graph.moves_between(here, goal)):
                raise InstanceError(f"agent {name}: goal {list(goal)} is unreachable from {list(here)}")
            here = goal
        agents.append(agent)
    if len({a.id for a in agents}) != len(agents):
        raise InstanceError("agent ids must be unique")
    for i, a in enumerate(agents):
        for b in agents[i + 1:]:
            if swept_conflict(a.start, a.start, a.radius, b.start, b.start, b.radius):
                raise InstanceError(f"agents {a.id} and {b.id} start in collision")
    if motion == "rotate" and not fits_classic(agents):
        raise InstanceError("motion \"rotate\" needs every agent on a 4-connected grid at speed 1 with radii "
                            "summing to less than 0.707 for any two")
    return PathsInstance(grid, tuple(agents), window, horizon, motion)
