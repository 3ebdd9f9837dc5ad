"""`ZenohCostSource`: the coordinator gathers every robot's cost matrix by query/reply.

One get on ``agents/*/cost`` (every queryable, no consolidation) carries the
`CostRequest`; each asked robot replies with its matrix, computed on its own
graph. The gather ends as soon as every *expected live* robot replied (a
robot in the request whose liveliness token is up), or at its budget. A dead
robot's queryable is gone at once, so the get does not wait for it; a hung
one is waited for until the budget runs out (or until its lease expires).

The budget scales with the work asked (`GatherBudget`): a robot answers with
one shortest-path search per task it has not met before, so a request of M
tasks to N robots sharing W cores may take M·N/W searches before the last
reply. A robot still silent at the budget is *missing* from the gather: the
policy keeps its route as it is and says so at WARNING (tsotan_dist/policy.py
says why that keeps Ω a proof); the gather logs which replies it threw away.

Replies are validated: from a robot that was asked, for this round, of shape
(M+1)x(M+1), entries >= 0 or inf. A reply that fails is dropped and counted.

The request asks for reply layout 2 (`COST_REPLY_VERSION`) and names, per
robot, the round of the last matrix this source got from it (`HeldMatrices`):
a robot may then answer with a `CostDelta` against that matrix (row 0 and the
new tasks' rows and columns, in integer dtypes), which is rebuilt here into
the matrix the robot would have sent whole. An agent that only knows layout 1
ignores both and sends whole float matrices, which are taken as before.
"""

from __future__ import annotations

import asyncio
import logging
import os
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import zenoh

from ..cost_delta import HeldMatrices
from ..keys import MissionKeys
from ..protocol import COST_REPLY_VERSION, MSGPACK, CostQuery, CostReply, ProtocolError
from .liveliness import Presence

if TYPE_CHECKING:
    from ..cost_source import CostRequest

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GatherReport:
    """What one gather saw: who answered, who did not, which replies were thrown away and why."""

    round: int
    expected: frozenset[str]
    replied: frozenset[str]
    rejected: tuple[str, ...] = field(default=())   # one reason per bad reply
    elapsed_s: float = 0.0
    budget_s: float = 0.0
    deltas: frozenset[str] = frozenset()            # robots whose reply was a delta (taken)

    @property
    def missing(self) -> frozenset[str]:
        return self.expected - self.replied


# One breadth-first search costs about 1.2e-7 s per map cell on an idle core here (64x64: 0.5 ms);
# four times that leaves room for a loaded machine and for encoding the replies.
SECONDS_PER_CELL_SEARCH = 5e-7


@dataclass(frozen=True)
class GatherBudget:
    """How long one gather waits: `base_s`, plus the searches the request may cost the robots.

    `cells` is the map's cell count (a search's size), `workers` the cores the
    asked robots share (this machine's, as for a local launch)."""

    base_s: float = 1.0
    cells: int = 0
    workers: int = os.cpu_count() or 1
    seconds_per_cell_search: float = SECONDS_PER_CELL_SEARCH

    def __post_init__(self) -> None:
        if not self.base_s > 0:
            raise ValueError(f"the gather's base timeout must be positive, got {self.base_s!r}")
        if self.cells < 0 or self.workers < 1 or self.seconds_per_cell_search < 0:
            raise ValueError("cells and seconds_per_cell_search must be >= 0 and workers >= 1")

    def seconds(self, tasks: int, robots: int) -> float:
        searches = tasks * robots / self.workers
        return self.base_s + self.seconds_per_cell_search * self.cells * searches


class ZenohCostSource:
    """A `CostSource` over Zenoh; `gather` blocks (use it from a worker thread), `gather_async` does not.

    `timeout_s` alone is a fixed wait; with `budget`, the wait is `budget.seconds` of the request.
    `reply_version` 1 asks for whole float matrices only (what agents before layout 2 send)."""

    def __init__(self, session: zenoh.Session, keys: MissionKeys, presence: Presence | None = None,
                 timeout_s: float = 1.0, budget: GatherBudget | None = None,
                 instance: str | None = None, reply_version: int = COST_REPLY_VERSION) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s!r}")
        self.session = session
        self.keys = keys
        self.presence = presence
        self.budget = budget or GatherBudget(base_s=timeout_s, seconds_per_cell_search=0.0)
        self.instance = instance          # the mission run: agents of another run do not answer
        self.reply_version = reply_version
        self.held = HeldMatrices()        # every robot's last matrix: the base of its next delta
        self.last_report: GatherReport | None = None

    def budget_s(self, request: CostRequest) -> float:
        # Each errand after a task's first is one search more (its field, for the task's chain).
        return self.budget.seconds(len(request.tasks) + sum(map(len, request.tails)), len(request.starts))

    def expected(self, request: CostRequest) -> frozenset[str]:
        """The robots whose reply ends the gather early: asked, and alive if presence is tracked."""
        asked = frozenset(request.starts)
        return asked if self.presence is None else asked & self.presence.alive

    def gather(self, request: CostRequest) -> dict[str, np.ndarray]:
        began = time.perf_counter()
        expected = self.expected(request)
        matrices: dict[str, np.ndarray] = {}
        rejected: list[str] = []
        deltas: set[str] = set()
        budget_s = self.budget_s(request)
        if expected:
            bases = self.held.bases(request)   # also begins the held matrices' round
            query = CostQuery(request, self.instance, bases if self.reply_version >= 2 else {}, self.reply_version)
            replies = self.session.get(self.keys.all_costs, payload=query.encode(),
                                       encoding=zenoh.Encoding(MSGPACK), target=zenoh.QueryTarget.ALL,
                                       consolidation=zenoh.ConsolidationMode.NONE, timeout=budget_s)
            for reply in replies:
                self._take(reply, request, matrices, rejected, deltas)
                if expected <= matrices.keys():
                    break
            for robot_id, matrix in matrices.items():
                self.held.keep(robot_id, request.round, matrix)
        report = GatherReport(request.round, expected, frozenset(matrices), tuple(rejected),
                              time.perf_counter() - began, budget_s, frozenset(deltas))
        self.last_report = report
        if report.missing or rejected:
            # The policy warns of the robots left out; this says what the gather saw of them.
            log.info("gather round %d: no reply from %s within %.1f s, rejected %s", request.round,
                     sorted(report.missing), budget_s, rejected)
        return matrices

    async def gather_async(self, request: CostRequest) -> dict[str, np.ndarray]:
        return await asyncio.to_thread(self.gather, request)

    def _take(self, reply: zenoh.Reply, request: CostRequest, matrices: dict[str, np.ndarray],
              rejected: list[str], deltas: set[str]) -> None:
        sample = reply.ok
        if sample is None:
            rejected.append(f"error reply: {reply.err.payload.to_bytes()[:200]!r}")
            return
        try:
            answer = CostReply.decode(sample.payload.to_bytes())
        except ProtocolError as error:
            rejected.append(f"{sample.key_expr}: {error.reason}")
            return
        side = len(request.tasks) + 1
        problem = None
        if self.keys.robot_of(sample.key_expr) != answer.robot_id:
            problem = f"robot {answer.robot_id} replied on {sample.key_expr}"
        elif answer.robot_id not in request.starts:
            problem = f"robot {answer.robot_id} was not asked"
        elif answer.round != request.round:
            problem = f"robot {answer.robot_id} answered round {answer.round}, not {request.round}"
        elif answer.robot_id in matrices:
            problem = f"robot {answer.robot_id} replied twice"
        matrix = answer.matrix
        if problem is None and answer.delta is not None:
            try:
                matrix = self.held.resolve(answer.robot_id, answer.delta)
            except ValueError as error:
                problem = str(error)
        if problem is None and matrix.shape != (side, side):
            problem = f"robot {answer.robot_id} sent shape {matrix.shape}, expected {(side, side)}"
        if problem:
            rejected.append(problem)
            return
        matrices[answer.robot_id] = matrix
        if answer.delta is not None:
            deltas.add(answer.robot_id)
