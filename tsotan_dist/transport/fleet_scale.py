"""What a launched fleet's transport allows for, from its size and the machine's cores.

A fleet launched on one machine shares its cores: with a few hundred robots
on two cores, an agent may wait a second or more for the CPU before it
answers a tick or sends its Zenoh keep-alives. The allowances here grow with
the fleet so that such a robot is *late*, never taken for a lost one:

* `hub_limits`: the hub's Zenoh admission limits. Zenoh's own (1,000 sessions,
  100 handshakes in progress) would turn the last robots of a larger fleet
  away, or time out the handshakes of a fleet that starts at once.
* `fleet_lease_ms`: the Zenoh lease (a silent session is dropped after it):
  `LEASE_MS_PER_SESSION_PER_CORE` for every session each core carries, never
  below the given floor (1 s: a hung robot is seen within about a second on
  a small fleet), at most `MAX_LEASE_MS`.
* `fleet_step_timeout_s`: how long the coordinator waits for a timestep's
  state reports before it counts a robot that did not report as failed.

A robot killed outright is seen at once whatever these are (its TCP
connection closes); they only set how long a silent one is waited for.
"""

from __future__ import annotations

import math
import os

ZENOH_MAX_SESSIONS = 1000            # Zenoh's defaults, kept for a fleet that fits in them
ZENOH_ACCEPT_PENDING = 100
OTHER_SESSIONS = 64                  # launcher, views, submitters, cancellers beside the robots
LEASE_MS_PER_SESSION_PER_CORE = 50   # 200 robots on 2 cores: a 5 s lease
MAX_LEASE_MS = 30_000
STEP_S_PER_SESSION_PER_CORE = 0.05   # 200 robots on 2 cores: 5 s, the small fleet's step timeout
MIN_STEP_TIMEOUT_S = 5.0
MAX_STEP_TIMEOUT_S = 60.0


def _cores(cores: int | None) -> int:
    return max(1, cores if cores is not None else os.cpu_count() or 1)


def hub_limits(robots: int) -> dict[str, int]:
    """`SessionOptions` fields for a hub serving `robots` robot sessions and a few others; all of them
    may be opening at once."""
    return {"max_sessions": max(ZENOH_MAX_SESSIONS, robots + OTHER_SESSIONS),
            "accept_pending": max(ZENOH_ACCEPT_PENDING, robots + OTHER_SESSIONS)}


def fleet_lease_ms(robots: int, floor_ms: int = 1000, cores: int | None = None) -> int:
    """The Zenoh lease for a fleet of `robots` sessions on this machine's (or `cores`) cores."""
    scaled = math.ceil(LEASE_MS_PER_SESSION_PER_CORE * robots / _cores(cores))
    return max(floor_ms, min(MAX_LEASE_MS, scaled))


def fleet_step_timeout_s(robots: int, cores: int | None = None) -> float:
    """The coordinator's wait for one timestep's state reports."""
    scaled = STEP_S_PER_SESSION_PER_CORE * robots / _cores(cores)
    return max(MIN_STEP_TIMEOUT_S, min(MAX_STEP_TIMEOUT_S, scaled))
