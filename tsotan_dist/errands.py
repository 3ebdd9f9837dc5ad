"""Errand tasks: a task is an ordered, non-empty list of cells (its errands) that one robot visits in order.

Today's one-cell task is the one-errand case. For the assignment a task of
errands e_0..e_n is one column whose cost is read on each robot's own graph:

* its *chain* is the travel time along its own errands, T(e_0, e_1) + ... +
  T(e_{n-1}, e_n) (each leg a direct path; the robot stops on every errand, so
  each leg is rounded up to whole timesteps on its own);
* entry (a, b) of a robot's matrix is T(last errand of a, first errand of b)
  plus b's chain, row 0 is T(route start, first errand of b) plus b's chain.

A one-errand task has chain 0 and its first errand is its last, so its
entries are exactly the one-cell ones (the matrices, hence every decision,
are unchanged). docs/assignment.md says why Algorithm 1's μ promise and Ω
stay proofs on these matrices.
"""

from __future__ import annotations

import math
import threading
import weakref
from typing import Sequence

import numpy as np

from .coords import Coord
from .fields import Topology, to_travel_time
from .graphs import RobotGraph

def leg_times(topology: Topology, speed: int, sources: Sequence[Coord], targets: Sequence[Coord]) -> np.ndarray:
    """Travel time of each leg sources[i] -> targets[i] (``inf`` unreachable), read off the targets' fields."""
    if not len(targets):
        return np.zeros(0)
    fields = topology.fields(topology.flat_cells(targets).tolist())
    at = topology.flat_cells(sources)
    moves = np.array([field[a] if a >= 0 else topology.unreachable for field, a in zip(fields, at)],
                     dtype=np.int64)
    return to_travel_time(moves, topology.unreachable, speed)


def chain_times(topology: Topology, speed: int, tails: Sequence[tuple[Coord, ...]],
                firsts: Sequence[Coord]) -> np.ndarray:
    """Each task's own chain: the travel time from its first errand through the errands of its tail."""
    chain = np.zeros(len(firsts))
    sources, targets, owner = [], [], []
    for k, (first, tail) in enumerate(zip(firsts, tails)):
        here = first
        for cell in tail:
            sources.append(here)
            targets.append(cell)
            owner.append(k)
            here = cell
    if owner:
        np.add.at(chain, np.array(owner, dtype=np.int64), leg_times(topology, speed, sources, targets))
    return chain


def walk_time(graph: RobotGraph, start: Coord, cells: Sequence[Coord]) -> float:
    """Travel time from ``start`` through ``cells`` in order (``inf`` if a leg is unreachable)."""
    total, here = 0.0, start
    for cell in cells:
        total += graph.travel_time(graph.moves_between(here, cell))
        if math.isinf(total):
            return math.inf
        here = cell
    return total


def has_chains(tails: Sequence[tuple[Coord, ...]]) -> bool:
    """Whether any task of a request has more than one errand."""
    return any(tails)


# The last errand block of each graph shape, by (tasks, tails, speed): every robot of that shape and
# speed asked in one cost round reads the same block (as `Topology.travel_block` shares the one-cell one).
_BLOCKS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_BLOCKS_LOCK = threading.Lock()


def errand_block(topology: Topology, speed: int, fields: Sequence[np.ndarray], tasks: tuple[Coord, ...],
                 tails: tuple[tuple[Coord, ...], ...]) -> tuple[np.ndarray, np.ndarray]:
    """``(block, chain)`` of an errand round: block[j, k] = T(last errand of j -> first errand of k) +
    chain[k] (read-only, shared), chain[k] the travel along task k's own errands. ``fields[k]`` is the
    field of task k's first errand."""
    key = (tasks, tails, speed)
    with _BLOCKS_LOCK:
        held = _BLOCKS.get(topology)
        if held is not None and held[0] == key:
            return held[1], held[2]
    if len(tails) != len(tasks):
        raise ValueError(f"tails needs one entry per task ({len(tasks)}), got {len(tails)}")
    lasts = topology.flat_cells([tail[-1] if tail else first for first, tail in zip(tasks, tails)])
    inside = lasts >= 0
    at = np.where(inside, lasts, 0)
    moves = np.empty((len(tasks), len(tasks)), dtype=topology.dtype)
    for k, field in enumerate(fields):
        moves[:, k] = np.where(inside, field[at], topology.unreachable)
    chain = chain_times(topology, speed, tails, tasks)
    block = to_travel_time(moves, topology.unreachable, speed) + chain[None, :]
    block.setflags(write=False)
    chain.setflags(write=False)
    with _BLOCKS_LOCK:
        _BLOCKS[topology] = (key, block, chain)
    return block, chain
