"""A lean agent's field cache: as large as its cost answers need, not the process's 512 MiB default.

An agent's answer reads one distance field per task of the request (row 0 at
its route start, `tsotan_dist.cost_delta`), so the fields it needs at once are
those of the tasks the coordinator still asks about; a finished task's field
is never read again. With the default budget every agent of a launched fleet
kept every task's field to the end (≈ 18 MiB more per agent over a
100-robot mission, 5.5 GiB summed). `FieldBudget` sets the process's budget
(`tsotan_dist.fields.set_budget`) after each answer to `SLACK` times the bytes of
the fields the last request needed (tasks announced meanwhile fit in the
slack; the prefetch never searches beyond the budget), at least `FLOOR_MIB`:
it follows the fleet, since requests grow with the tasks in play and fields
with the map. Evicted fields are the least recently read (finished tasks'
first); one needed again is searched again, so the budget changes memory and
time, never an answer.

A robot host (`agents.host`) has one cache for its agents: robots of one
graph shape read the same fields, so the budget is the largest need of each
shape, summed over the shapes.
"""

from __future__ import annotations

from tsotan_dist import fields

SLACK = 1.5
FLOOR_MIB = 16.0
CEILING_MIB = fields.DEFAULT_BUDGET_MIB   # never more than an agent had before


class FieldBudget:
    """The process's field budget, from each agent's last need."""

    def __init__(self) -> None:
        self._needs: dict[str, tuple[object, int]] = {}   # robot id -> (its graph shape, bytes last needed)
        self.mib: float | None = None                      # the budget last set

    def needed(self, robot_id: str, shape: object, field_bytes: int, tasks: int) -> float:
        """Robot `robot_id` (graph `shape`) answered a request of `tasks` distinct task cells, whose fields
        take `field_bytes` each; returns the process's budget in MiB (set when it changed by a tenth)."""
        self._needs[robot_id] = (shape, field_bytes * tasks)
        largest: dict[object, int] = {}
        for each_shape, nbytes in self._needs.values():
            largest[each_shape] = max(largest.get(each_shape, 0), nbytes)
        mib = min(CEILING_MIB, max(FLOOR_MIB, SLACK * sum(largest.values()) / 2**20))
        if self.mib is None or abs(mib - self.mib) > 0.1 * self.mib:
            fields.set_budget(mib)
            self.mib = mib
        return self.mib


PROCESS = FieldBudget()   # one per process: the field cache is one per process
