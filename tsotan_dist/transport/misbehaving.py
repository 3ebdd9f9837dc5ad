"""Stand-in robots whose cost replies misbehave, for testing a coordinator's gather over a real bus.

`MisbehavingRobots` declares one cost queryable per robot on a Zenoh session
and answers each cost request with the robot's true matrix (`robot_matrix` on
its own graph), but, drawn at random from a seeded generator, it may:

* ``drop`` the reply (never sent),
* send it ``late`` (after `late_s`, past the gather's budget),
* send it ``twice``,
* send it ``stale`` (stamped with the previous round),

or ``reply`` normally. `ZenohCostSource` must keep exactly the in-time,
right-round replies, once each; the policy must survive the rest
(docs/robustness.md, "Late or missing cost replies").
"""

from __future__ import annotations

import threading
from typing import Mapping, Sequence

import numpy as np
import zenoh

from ..cost_source import robot_matrix
from ..graphs import RobotGraph, RobotSpec
from ..keys import MissionKeys
from ..maps import GridMap
from ..protocol import MSGPACK, CostQuery, CostReply
from .liveliness import Presence

ACTIONS = ("reply", "drop", "late", "twice", "stale")
STAND_INS = "stand-ins"      # the liveliness token that says the queryables are declared


class MisbehavingRobots:
    """One cost queryable per robot on `session`; each query it is asked in gets a seeded random action,
    drawn with the weights `odds` (by action name); "late" replies come `late_s` after the query."""

    def __init__(self, session: zenoh.Session, keys: MissionKeys, grid: GridMap, robots: Sequence[RobotSpec],
                 rng: np.random.Generator, odds: Mapping[str, float], late_s: float = 1.5) -> None:
        unknown = set(odds) - set(ACTIONS)
        if unknown or not sum(odds.values()) > 0:
            raise ValueError(f"odds need positive weights over {ACTIONS}, got {dict(odds)}")
        self.session, self.keys, self.rng, self.late_s = session, keys, rng, late_s
        weights = np.array([odds.get(a, 0.0) for a in ACTIONS])
        self.p = weights / weights.sum()
        self.graphs = {r.id: RobotGraph.for_robot(grid, r) for r in robots}
        self.lock = threading.Lock()      # Zenoh runs callbacks on its own threads
        self.done: dict[str, int] = dict.fromkeys(ACTIONS, 0)
        self.timers: list[threading.Timer] = []
        self.entities = [session.declare_queryable(keys.agent_cost(r), self._answerer(r)) for r in self.graphs]
        # A token declared after the queryables reaches the hub after them: once it is seen, they are too.
        self.entities.append(session.liveliness().declare_token(keys.alive(STAND_INS)))

    def wait_declared(self, hub: zenoh.Session, timeout_s: float = 5.0) -> None:
        """Return once `hub` has the queryables (the token that follows them has reached it)."""
        presence = Presence(hub, self.keys)
        try:
            if not presence.wait_for([STAND_INS], timeout_s):
                raise TimeoutError(f"the stand-in robots were not declared within {timeout_s:g} s")
        finally:
            presence.close()

    def _answerer(self, robot_id: str):
        def answer(query: zenoh.Query) -> None:
            request = CostQuery.decode(query.payload.to_bytes()).request
            if robot_id not in request.starts:
                return
            with self.lock:
                action = ACTIONS[self.rng.choice(len(ACTIONS), p=self.p)]
                self.done[action] += 1
                matrix = robot_matrix(self.graphs[robot_id], request, robot_id)
            key = self.keys.agent_cost(robot_id)

            def send(round_: int) -> None:
                query.reply(key, CostReply(robot_id, round_, matrix).encode(), encoding=zenoh.Encoding(MSGPACK))

            if action == "reply":
                send(request.round)
            elif action == "twice":
                send(request.round)
                send(request.round)
            elif action == "stale":
                send(request.round - 1)
            elif action == "late":
                timer = threading.Timer(self.late_s, send, args=(request.round,))
                self.timers.append(timer)
                timer.start()
        return answer

    def __enter__(self) -> MisbehavingRobots:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        for timer in self.timers:
            timer.join()
        for entity in self.entities:
            entity.undeclare()
