"""`FlakyCostSource`: a cost source that loses replies, the way a loaded or lossy bus does.

It wraps another `CostSource` (the simulator's `LocalCostSource`) and, drawing
from a seeded `numpy.random.Generator`, leaves robots out of a gather:

* each asked robot's reply is lost with probability `loss` (dropped on the
  way, or so late that the gather's budget ran out first: to the policy both
  are a missing matrix);
* with probability `stall` a robot starts a stall: it misses this gather and
  the next `stall_rounds` - 1 (a process starved of CPU for seconds).

Replies that arrive twice or carry another round's number only exist on a
real bus; `ZenohCostSource` drops them, and the Zenoh tests send them.
"""

from __future__ import annotations

import numpy as np

from .cost_source import CostRequest, CostSource


class FlakyCostSource:
    def __init__(self, inner: CostSource, rng: np.random.Generator, *, loss: float = 0.1, stall: float = 0.0,
                 stall_rounds: int = 3) -> None:
        for name, p in (("loss", loss), ("stall", stall)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p!r}")
        if stall_rounds < 1:
            raise ValueError(f"stall_rounds must be >= 1, got {stall_rounds!r}")
        self.inner = inner
        self.rng = rng
        self.loss = loss
        self.stall = stall
        self.stall_rounds = stall_rounds
        self._stalled: dict[str, int] = {}     # robot -> gathers it still misses
        self.lost = 0                          # replies left out so far

    def gather(self, request: CostRequest) -> dict[str, np.ndarray]:
        answers = self.inner.gather(request)
        kept = {}
        for robot_id in sorted(answers):
            if self._stalled.get(robot_id, 0) == 0 and self.rng.random() < self.stall:
                self._stalled[robot_id] = self.stall_rounds
            if self._stalled.get(robot_id, 0) > 0:
                self._stalled[robot_id] -= 1
                self.lost += 1
            elif self.rng.random() < self.loss:
                self.lost += 1
            else:
                kept[robot_id] = answers[robot_id]
        return kept
