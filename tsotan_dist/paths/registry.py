"""The planners by name: what `[tsotan].planner` and `tsotan paths --planner` choose from.

A module of its own so that the planners can import their shared parts from `planner.py` without
`planner.py` importing them back. A new planner is added here (and to `PLANNER_NAMES`).
"""

from __future__ import annotations

from .chains import CBSPlanner, PBSPlanner
from .choice import AutoPlanner
from .hybrid import LaCAMPBSPlanner
from .lacam import LaCAMPlanner
from .pibt import PIBTPlanner
from .planner import Planner

PLANNER_NAMES = ("auto", "pbs", "cbs", "pibt", "lacam", "lacam+pbs")


def make_planner(name: str, **params) -> Planner:
    """``"auto"`` (`choice.AutoPlanner`: PBS or LaCAM by the crowd's size and density), ``"cbs"``,
    ``"pbs"``, ``"pibt"``, ``"lacam"`` or ``"lacam+pbs"`` with that planner's keyword parameters."""
    if name == "pibt":
        # PIBT has no search to budget: callers that pass every planner a time limit may.
        params.pop("time_limit_s", None)
    planners = {"auto": AutoPlanner, "cbs": CBSPlanner, "pbs": PBSPlanner, "pibt": PIBTPlanner, "lacam": LaCAMPlanner,
                "lacam+pbs": LaCAMPBSPlanner}
    if name not in planners:
        raise ValueError(f"unknown planner {name!r}; choose from {sorted(planners)}")
    if name == "auto":
        return AutoPlanner(make_planner, **params)
    return planners[name](**params)
