"""Random execution delays, drawn the way the LoRR 2026 Start-Kit draws them (`delayConfig`).

At every tick t = 2, 3, ... each robot that is not already delayed is
*available*. (Tick 1 has no delays: a robot tells the coordinator that it is
stalled in its report after a tick, tsotan_dist/drivers.py, and before the
first tick there is none.) Among the available robots some start a delay:

* ``bernoulli``: each one independently with probability p;
* ``poisson``: k ~ Poisson(N·p) of them (N the team size), at most all of
  them, chosen uniformly at random.

A robot whose delay starts at t with duration d (uniform in [min, max])
cannot move at ticks t .. t + d − 1, whatever it is told.

The schedule depends only on the seed, the team size and these parameters —
not on the plans, nor on what the robots did — so every process that knows
them (the one-process simulator, each robot agent) derives the same delays:
`tsotan simulate` and `tsotan launch` see the same delays for the same seed.
"""

from __future__ import annotations

import numpy as np

from .config import ExecutionConfig


class DelaySchedule:
    """The delays of a team of `team` robots (indices 0 .. team − 1), generated tick by tick."""

    def __init__(self, config: ExecutionConfig, team: int) -> None:
        if config.seed is None:
            raise ValueError("a delay schedule needs a seed")
        self.probability = config.delay_probability
        self.low, self.high = config.delay_ticks
        self.model = config.delay_model
        self.team = team
        self._rng = np.random.default_rng([config.seed, team])
        self._remaining = np.zeros(team, dtype=np.int64)   # delay ticks left at the last tick generated
        self._t = 0
        self._history: dict[int, np.ndarray] = {}          # tick -> remaining ticks (from that tick on)

    def remaining(self, index: int, t: int) -> int:
        """How many ticks from t on (t included) robot `index` stays put: 0 when it can move at t."""
        if t <= 0:
            return 0
        while self._t < t:
            self._advance()
        row = self._history.get(t)
        if row is None:       # older than the ticks kept: only the last few are asked for
            raise ValueError(f"tick {t} of the delay schedule is no longer kept (now at {self._t})")
        return int(row[index])

    def _advance(self) -> None:
        self._t += 1
        left = np.maximum(self._remaining - 1, 0)
        if self._t == 1:                                   # no delay at the first tick (module docstring)
            self._history[1] = left
            return
        available = np.flatnonzero(left == 0)
        if self.model == "bernoulli":
            draws = self._rng.random(self.team)          # one draw per robot and tick, whether available or not
            chosen = available[draws[available] < self.probability]
        else:
            count = min(int(self._rng.poisson(self.team * self.probability)), len(available))
            chosen = self._rng.permutation(available)[:count] if count else available[:0]
        if len(chosen):
            left[chosen] = self._rng.integers(self.low, self.high + 1, size=len(chosen))
        self._remaining = left
        self._history[self._t] = left
        self._history.pop(self._t - KEPT_TICKS, None)


KEPT_TICKS = 8   # ticks of the schedule kept for lookup behind the newest one
