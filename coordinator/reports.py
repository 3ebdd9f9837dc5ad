"""Which state reports the coordinator believes: a robot cannot be where it could not have got to.

A report is dropped (logged as something to investigate, never taken as a
position) when it names a timestep the clock has not reached, an older one
than the robot's last believed report, a cell off the map or not free for that
robot, or a cell further from the last believed one than the robot's speed
allows in the timesteps between. What is left is what a real robot could
have done; only authentication tells a forged believable report from a real one.

Two reports for one robot and one timestep with different cells cannot both
be true: a robot reports each tick once, so a second stream speaks for it (on a
secured hub, whoever holds its credential besides its agent). That robot is
in *conflict* from then on (`conflicts`): every later report of it is
dropped, and the world takes it out of the mission (coordinator/world.py). The
cells heard for each of the last `HISTORY` timesteps are kept to see this,
whichever of the two reports came first.
"""

from __future__ import annotations

import logging
import threading

from tsotan_dist.coords import Coord
from tsotan_dist.graphs import RobotSpec
from tsotan_dist.maps import GridMap
from tsotan_dist.protocol import RobotState

log = logging.getLogger("coordinator")
HISTORY = 64   # timesteps of heard cells kept per robot, to see two reports for one timestep


def moves_needed(a: Coord, b: Coord, connectivity: int) -> int:
    """The fewest grid moves from a to b on an open grid (a lower bound on any real path)."""
    dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dx, dy) if connectivity == 8 else dx + dy


class ReportCheck:
    """The last believed (timestep, cell) of every robot, and the test a new report must pass."""

    def __init__(self, grid: GridMap, robots: tuple[RobotSpec, ...]) -> None:
        self.grid = grid
        self.specs = {robot.id: robot for robot in robots}
        self._believed: dict[str, tuple[int, Coord]] = {robot.id: (0, robot.start) for robot in robots}
        self._lock = threading.Lock()
        self._heard: dict[str, dict[int, Coord]] = {robot.id: {} for robot in robots}
        self._conflicts: dict[str, tuple[int, str]] = {}   # robot -> (timestep, why)
        self.dropped = 0

    @property
    def conflicts(self) -> dict[str, tuple[int, str]]:
        """Robots two streams report for: the timestep it was seen at and why."""
        with self._lock:
            return dict(self._conflicts)

    def _conflict(self, state: RobotState, clock_t: int) -> str | None:
        """Under the lock: why `state` and an earlier report of the same timestep cannot both be true."""
        if state.robot_id in self._conflicts:
            return f"taken out: {self._conflicts[state.robot_id][1]}"
        if state.t > clock_t:
            return None
        heard = self._heard[state.robot_id]
        first = heard.get(state.t)
        if first is None:
            heard[state.t] = state.cell
            for old in [t for t in heard if t <= clock_t - HISTORY]:
                del heard[old]
            return None
        if first == state.cell:
            return None
        reason = (f"two reports for t={state.t}, at {list(first)} and at {list(state.cell)}: two sessions speak "
                  f"for this robot (its credential is in other hands too)")
        self._conflicts[state.robot_id] = (state.t, reason)
        log.error("robot %s: %s", state.robot_id, reason)
        return reason

    def anchor(self, robot_id: str, t: int, cell: Coord) -> None:
        """Where the robot is known to be at t (e.g. restored from a journal)."""
        with self._lock:
            self._believed[robot_id] = (t, cell)

    def problem(self, state: RobotState, clock_t: int) -> str | None:
        """Why ``state`` cannot be true (None: believable; it then becomes the reference)."""
        spec = self.specs.get(state.robot_id)
        if spec is None:
            return "not a robot of this mission"
        with self._lock:
            last_t, last_cell = self._believed[state.robot_id]
            conflict = self._conflict(state, clock_t)
            if conflict is not None:
                self.dropped += 1
                return conflict
            if state.t > clock_t:
                reason = f"timestep {state.t} is ahead of the clock ({clock_t})"
            elif state.t < last_t:
                reason = f"timestep {state.t} is older than its last report ({last_t})"
            elif not (self.grid.in_bounds(state.cell) and self.grid.is_free(state.cell, spec.terrain)):
                reason = f"cell {list(state.cell)} is not free for it"
            elif moves_needed(last_cell, state.cell, spec.connectivity) > spec.speed * (state.t - last_t):
                reason = (f"cell {list(state.cell)} at t={state.t} is out of reach from {list(last_cell)} "
                          f"at t={last_t} (speed {spec.speed})")
            else:
                self._believed[state.robot_id] = (state.t, state.cell)
                return None
            self.dropped += 1
        log.warning("robot %s: report ignored, to investigate: %s", state.robot_id, reason)
        return reason
