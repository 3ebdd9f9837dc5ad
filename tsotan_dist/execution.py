"""Executing a window's plans by their order of passage, not by the clock (an action dependency graph).

Hönig et al. ("Persistent and robust execution of MAPF schedules in
warehouses", RA-L 2019) let robot j enter a cell only after every robot planned
to pass it earlier has left it. Here robots are discs moving continuously
(tsotan_dist/paths/geometry.py), so "a cell" becomes "the region a plan step
sweeps": robot i's step s is its move from its plan cell at plan time s to the
one at s + 1 (a wait is a step too), and its *footprint* is the set of points
within its radius of that step's chain of cells. Two steps *overlap* when
their footprints intersect — when the robots would touch were they there at
any instants, not only at the same one (a static test, `footprints_overlap`).

Every robot keeps its *progress*: the plan time it has reached (its plan cell
at that time is where it stands). When a window's plans are made, every
robot's progress is that window's start. The dependencies, for each tick:

    robot j (progress p) may make its step p only if every other robot i of
    less progress has completed each of its steps s <= p that overlaps j's
    step p; and, for every robot i of the same progress p that does not make
    its step p in this tick, j's step clears i's disc where it stands and
    i's step p clears j's disc where j's step ends (else j moves only
    together with i: the plan checked that pair of steps at the same instants).

With no robot stalled every robot has progress t and makes its step: the
plan runs by the clock, exactly as before. A stalled robot (its driver says it
cannot move at t, tsotan_dist/drivers.py) makes no step; whoever depends on it
waits, and whoever depends on them, found by a fixed point from the robots
that can move (removing one can only remove others).

Why no two robots ever touch. Take i and j during a tick, with progress
p_i <= p_j; each either makes its step or stands at its current cell, which
lies in the footprint of its current step. If p_i = p_j and both move, the
plan checked exactly this pair of motions; if both stand, at the plan's cells
of one instant, which the plan checked too. If j moves, its step p_j overlaps
none of i's uncompleted steps s <= p_j, i's current one included, unless i
makes it in the same tick (p_i = p_j, both moving). If j stands and i moves
(p_i <= p_j): j reached p_j by making step p_j − 1, at a tick at which i's
progress was at most today's p_i; unless i made step p_j − 1 in that same tick
(then p_i >= p_j now, so p_i = p_j, the case of standing at the plan's cells
— or of a move the plan checked), i's step p_i <= p_j − 1 was uncompleted and
so overlapped no part of j's step p_j − 1, whose end is where j stands. If
p_i < p_j and j moves, i stands in its current step's footprint, which j's
step does not overlap. Every case is covered, for every pattern of delays,
given only that robots that were not stalled finish the moves released to them.

Progress never stops for good: with no robot stalled, the robots of least
progress depend only on completed steps and on each other's steps of the
same plan time, so they all move. When a window ends the policy replans from
where the robots really are and every progress restarts at that window's start.
`dependency_graph = false` executes the old way, every robot following its own
plan as soon as it can move, ignoring the others: under delays it collides.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from .config import ExecutionConfig
from .coords import Coord
from .paths.geometry import TOUCH_TOLERANCE
from .paths.motion import chain_between, move_table


def _point_segment_sq(p, a, b) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    px, py = p[0] - a[0], p[1] - a[1]
    length = ax * ax + ay * ay
    u = 0.0 if length == 0 else min(1.0, max(0.0, (px * ax + py * ay) / length))
    dx, dy = px - u * ax, py - u * ay
    return dx * dx + dy * dy


def _cross(o, a, b) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segments_sq(a0, a1, b0, b1) -> float:
    """The squared least distance between segments a0-a1 and b0-b1 (points are segments too)."""
    d1, d2 = _cross(b0, b1, a0), _cross(b0, b1, a1)
    d3, d4 = _cross(a0, a1, b0), _cross(a0, a1, b1)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return 0.0     # they cross
    return min(_point_segment_sq(a0, b0, b1), _point_segment_sq(a1, b0, b1),
               _point_segment_sq(b0, a0, a1), _point_segment_sq(b1, a0, a1))


def footprints_overlap(chain_a: Sequence[Coord], ra: float, chain_b: Sequence[Coord], rb: float) -> bool:
    """Whether a disc of radius ``ra`` anywhere along ``chain_a`` and one of ``rb`` anywhere along
    ``chain_b`` can come strictly closer than ``ra + rb`` (touching, as in the validator, is no overlap)."""
    reach = (ra + rb) ** 2 - TOUCH_TOLERANCE
    segments_a = list(zip(chain_a, chain_a[1:])) or [(chain_a[0], chain_a[0])]
    segments_b = list(zip(chain_b, chain_b[1:])) or [(chain_b[0], chain_b[0])]
    return any(_segments_sq(a0, a1, b0, b1) < reach for a0, a1 in segments_a for b0, b1 in segments_b)


class Execution:
    """Releases each tick's moves from the plans in force and the robots' progress (module docstring)."""

    def __init__(self, config: ExecutionConfig, robot_ids: Sequence[str]) -> None:
        self.dependencies = config.dependency_graph
        self.progress: dict[str, int] = {}
        self._plan_t: dict[str, int] = {}
        self._released: dict[str, Coord] = {}
        self.delay_ticks = dict.fromkeys(robot_ids, 0)     # ticks each robot's driver kept it still
        self.waited_ticks = dict.fromkeys(robot_ids, 0)    # ticks it could move but waited on dependencies

    def to_json(self) -> dict:
        return {"delay_ticks": dict(self.delay_ticks), "waited_ticks": dict(self.waited_ticks)}

    def release(self, t: int, policy, stalled: Mapping[str, int]) -> dict[str, Coord]:
        """Every live robot's cell for tick t (its next plan cell when its move is released, else where it is);
        `stalled` names the robots whose drivers said they cannot move at t."""
        robots = policy.live_robots()
        for robot in robots:
            if self._plan_t.get(robot.id) != robot.plan_t:
                # A new plan starts where the robot stands, at its plan_t (a window's plans, a rejoin, a hold
                # of the whole fleet); a plan stretched in place (`hold`) keeps the same plan_t and progress.
                self._plan_t[robot.id] = robot.plan_t
                self.progress[robot.id] = robot.plan_t
        ready = [robot for robot in robots if not stalled.get(robot.id)]
        for robot in robots:
            if stalled.get(robot.id):
                self.delay_ticks[robot.id] = self.delay_ticks.get(robot.id, 0) + 1
        if len(ready) == len(robots) and all(self.progress[robot.id] == t - 1 for robot in robots):
            moving = {robot.id for robot in robots}      # on the clock: the plan as it was made
        elif not self.dependencies:
            moving = {robot.id for robot in ready}
        else:
            moving = self._released_by_dependencies(policy, robots, {robot.id for robot in ready})
            for robot in ready:
                if robot.id not in moving:
                    self.waited_ticks[robot.id] = self.waited_ticks.get(robot.id, 0) + 1
        self._released = {robot.id: policy.planned_cell(robot.id, self.progress[robot.id] + 1)
                          for robot in robots if robot.id in moving}
        return {robot.id: self._released.get(robot.id, robot.cell) for robot in robots}

    def observe(self, t: int, cells: Mapping[str, Coord]) -> None:
        """Where the robots stand after tick t: a released move that finished is a step of progress."""
        for robot_id, target in self._released.items():
            if cells.get(robot_id) == target:
                self.progress[robot_id] += 1
        self._released = {}

    def _released_by_dependencies(self, policy, robots, ready: set[str]) -> set[str]:
        progress = np.array([self.progress[robot.id] for robot in robots])
        cells = np.array([robot.cell for robot in robots], dtype=np.int64)
        speeds = np.array([robot.spec.speed for robot in robots], dtype=np.int64)
        radii = np.array([robot.spec.radius for robot in robots], dtype=float)
        # Cheap exact filter: i's steps p_i .. p_j stay within (p_j - p_i + 1)·s_i of its cell, j's within s_j.
        gap = np.abs(cells[:, None, :] - cells[None, :, :]).max(axis=2)
        lag = progress[None, :] - progress[:, None]                  # [i, j] = p_j - p_i
        bound = (lag + 1) * speeds[:, None] + speeds[None, :] + radii[:, None] + radii[None, :]
        near = (lag >= 0) & (gap < bound)
        np.fill_diagonal(near, False)
        chains: dict[tuple[int, int], list[Coord]] = {}

        def chain(k: int, s: int) -> list[Coord]:
            found = chains.get((k, s))
            if found is None:
                robot = robots[k]
                a, b = policy.planned_cell(robot.id, s), policy.planned_cell(robot.id, s + 1)
                found = chains[(k, s)] = list(chain_between(move_table(robot.graph), a, b)) if a != b else [a]
            return found

        blocked: set[int] = set()
        waits_on: dict[int, list[int]] = {}       # j -> robots i of the same progress whose moving frees j
        for i, j in zip(*np.nonzero(near)):
            i, j = int(i), int(j)
            if robots[j].id not in ready or j in blocked:
                continue
            p, ri, rj = int(progress[j]), robots[i].spec.radius, robots[j].spec.radius
            mine = chain(j, p)
            if progress[i] == p:
                # Same progress: j may move while i stands if j's step clears i where it stands, and i's
                # step, made later, clears j where it will stand; otherwise only together with i.
                if footprints_overlap(mine, rj, [policy.planned_cell(robots[i].id, p)], ri) or \
                        footprints_overlap(chain(i, p), ri, [policy.planned_cell(robots[j].id, p + 1)], rj):
                    waits_on.setdefault(j, []).append(i)
                continue
            if any(footprints_overlap(chain(i, s), ri, mine, rj) for s in range(int(progress[i]), p + 1)):
                blocked.add(j)
        moving = {k for k, robot in enumerate(robots) if robot.id in ready and k not in blocked}
        changed = True
        while changed:
            changed = False
            for j, others in waits_on.items():
                if j in moving and any(i not in moving for i in others):
                    moving.discard(j)
                    changed = True
        return {robots[k].id for k in moving}

