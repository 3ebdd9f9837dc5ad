"""`CBSPlanner` and `PBSPlanner`: the two search high levels, each the first link of a fallback chain whose
second link is the other (`planner.FallbackChain`).

They live here, not beside their searches, because each chain names both searches: with the classes in
`cbs.py` and `pbs.py`, those two modules imported each other.
"""

from __future__ import annotations

import numpy as np

from . import cbs, pbs
from .planner import FallbackChain


class CBSPlanner(FallbackChain):
    """Windowed CBS; past its budget: PBS, then prioritized planning, then waiting."""

    def __init__(self, time_limit_s: float = 1.0, node_limit: int = 5_000,
                 rng: np.random.Generator | None = None) -> None:
        super().__init__(time_limit_s, rng, node_limit)

    def searches(self):
        # Looked up on the modules at each call, so a test may stand in for one search.
        return (("cbs", cbs.conflict_search), ("pbs", pbs.priority_search))


class PBSPlanner(FallbackChain):
    """Windowed PBS; if it finds no priority order within its budget: CBS, prioritized planning, waiting."""

    def __init__(self, time_limit_s: float = 1.0, rng: np.random.Generator | None = None,
                 node_limit: int = 10_000) -> None:
        super().__init__(time_limit_s, rng, node_limit)

    def searches(self):
        return (("pbs", pbs.priority_search), ("cbs", cbs.conflict_search))
