"""Distance fields computed before a cost gather asks for them.

A robot agent answers a window's cost gather with one breadth-first search per
task that is new since its last answer, and 50 agents on a few cores do those
searches all at once, inside the gather. The coordinator announces every task
it accepts on ``tasks/events`` well before the window's gather (tasks arrive
during the window, the gather runs at its end). `FieldPrefetch` keeps the cells
heard of and computes their fields one at a time into the process's field
cache (`Topology.prefetch`) while the robot is idle, so the gather finds them
cached. The same queue takes, first in line, the fields of new tasks that an
answer did without (`AnswerMemory` with ``defer_fields``), once they are
released: the agent releases them when the decision's plan comes, or a while
after its answer (agents/robot.py), so that they are not searched while the
rest of the fleet is still answering.

It changes no answer: a field depends only on the topology it is computed on,
and the gather computes on the topology of the request's occupied cells; if
that is not the one the prefetch used, the cache's own carry-over (or a new
search) decides, exactly as without prefetch.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable

from .coords import Coord
from .graphs import RobotGraph

# Cells waiting for their field: a burst of announcements beyond this drops the oldest
# (a flood of forged events costs at most this many searches per burst, never memory).
MAX_PENDING = 256


class FieldPrefetch:
    """Task cells heard of whose fields are not computed yet, computed one per `step`."""

    def __init__(self, graph: Callable[[], RobotGraph], max_pending: int = MAX_PENDING) -> None:
        self._graph = graph            # the robot's graph as it is now (its occupied cells change)
        self._pending: OrderedDict[Coord, None] = OrderedDict()
        self._owed: OrderedDict[Coord, None] = OrderedDict()   # held until `release`
        self.max_pending = max_pending
        self.searched = 0              # fields computed ahead (for tests and logs)

    def owe(self, cell: Coord) -> None:
        """Hold ``cell``: a field a cost answer did without, which the robot's next answer reads for
        certain (`cost_delta.delta_for`). It waits for `release`: searched at once, it would run while
        the rest of the fleet is still answering the same gather."""
        self._owed[cell] = None
        while len(self._owed) > self.max_pending:
            self._owed.popitem(last=False)

    def release(self) -> bool:
        """Queue the held cells ahead of every announced one; returns whether work is pending."""
        for cell in reversed(self._owed):
            self._pending[cell] = None
            self._pending.move_to_end(cell, last=False)
        self._owed.clear()
        return bool(self._pending)

    @property
    def held(self) -> int:
        return len(self._owed)

    def heard(self, cell: Coord) -> bool:
        """Queue ``cell`` (once however often it is announced); returns whether work is pending."""
        self._pending[cell] = None
        self._pending.move_to_end(cell)
        while len(self._pending) > self.max_pending:
            self._pending.popitem(last=False)
        return bool(self._pending)

    @property
    def pending(self) -> int:
        return len(self._pending)

    def step(self) -> bool:
        """Compute the oldest pending cell's field on the current graph (skipped when cached or off
        the map, or when it would not fit the cache budget); returns whether more are pending."""
        if self._pending:
            cell, _ = self._pending.popitem(last=False)
            topology = self._graph().topology
            self.searched += topology.prefetch(topology.flat(cell))
        return bool(self._pending)
