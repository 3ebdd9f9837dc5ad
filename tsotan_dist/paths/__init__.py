"""Windowed multi-agent path finding (RHCR) with continuous-space collisions.

Public API: `PlanningAgent`, the `Planner` protocol with `CBSPlanner`,
`PBSPlanner`, `PIBTPlanner`, `LaCAMPlanner` and `LaCAMPBSPlanner` (`make_planner`), `run_windowed` -> `PathsResult`, the
independent `validate_paths` -> `Violation`, `DeadlockDetector`, and the
geometry primitive `swept_conflict`.
"""

from .agent import PlanningAgent
from .chains import CBSPlanner, PBSPlanner
from .deadlock import DeadlockDetector
from .geometry import step_conflict, swept_conflict
from .lowlevel import UnreachableGoal, lower_bound
from .hybrid import LaCAMPBSPlanner
from .lacam import LaCAMPlanner
from .pibt import PIBTPlanner
from .planner import Planner
from .registry import PLANNER_NAMES, make_planner
from .validator import Violation, validate_paths
from .windowed import PathsResult, run_windowed

__all__ = [
    "PlanningAgent", "Planner", "CBSPlanner", "PBSPlanner", "PIBTPlanner", "LaCAMPlanner", "LaCAMPBSPlanner", "make_planner",
    "PLANNER_NAMES", "run_windowed", "PathsResult",
    "validate_paths", "Violation", "DeadlockDetector", "swept_conflict", "step_conflict", "lower_bound",
    "UnreachableGoal",
]
