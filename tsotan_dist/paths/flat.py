"""The fast LaCAM search: agents laid out as flat arrays for `flatcore`, its arrays grown on demand.

`fits_classic` says whether a set of agents is in the classic model the core handles
(one 4-connected graph shared by all, speed 1, any two radii summing to less than
1/sqrt(2), so that discs only meet in vertex or swap conflicts); `FlatSearch` runs the
search in chunks of work (high-level iterations), so that a caller can report progress
and apply a wall-clock cap between chunks while the answer for a given seed depends on
the work budget alone.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable, Sequence

import numpy as np

from . import flatcore as core
from . import scatter
from .agent import PlanningAgent
from .jit import compiled, mark_ready
from .states import state_graph

# Two discs on a 4-connected grid moving one cell per step come within 1/sqrt(2) of each other
# when one follows the other round a corner; closer than that they only meet in vertex or swap
# conflicts.
CLASSIC_REACH = math.sqrt(0.5) - 1e-9
# The search nodes may take this much memory; the node budget is cut to fit (a rule on the agent
# count alone, hence the same on every machine).
NODE_MEMORY_BYTES = 1 << 30
# Iterations per chunk of `FlatSearch.run` (about the same work per chunk whatever the crowd).
CHUNK_WORK = 4_000_000
# What a child process runs to compile the core on a machine where it never was (`jit`).
WARM_UP = "from tsotan_dist.paths.flat import warm_up; warm_up()"
# Seconds of plain-Python search before the compiled core takes over, and the plain chunks' work.
COMPILE_AFTER_S = 0.15
PLAIN_CHUNK_WORK = 20_000
# Guide paths (`scatter`) are computed in plain Python up to this estimate of their work (the sum
# of the robots' distances times the margin; random-32-32-20 K = 100: about 18,000).
PLAIN_SCATTER_WORK = 40_000


def fits_classic(agents: Sequence[PlanningAgent]) -> bool:
    """Whether the flat core plans these agents exactly (see the module docstring)."""
    if not agents:
        return False
    graph = agents[0].graph
    if graph.connectivity != 4 or graph.speed != 1:
        return False
    for agent in agents:
        other = agent.graph
        if other is not graph and (other.connectivity != 4 or other.speed != 1 or other.grid is not graph.grid
                                   or not np.array_equal(other.mask, graph.mask)):
            return False
    radii = sorted(float(agent.radius) for agent in agents)
    return radii[-1] + (radii[-2] if len(radii) > 1 else radii[-1]) < CLASSIC_REACH


class FlatSearch:
    """One LaCAM search from ``starts`` (cell indices ``y * width + x``) to every agent's last target."""

    def __init__(self, agents: Sequence[PlanningAgent], starts: Sequence[int], seed: int, motion: str = "grid",
                 headings: Sequence[int] | None = None, guide: bool = True) -> None:
        """``motion`` picks the state graph (`states`); with ``"rotate"``, ``headings`` are the
        agents' start headings (0 E, 1 S, 2 W, 3 N) and `run` also fills `heading_configs`.
        ``guide``: PIBT follows `scatter` guide paths (cell states only)."""
        states = state_graph(agents[0].graph, motion)
        self.states = states
        self.cells = states.cells                    # compact cell -> cell index
        nbr, deg, cell_of = states.nbr, states.deg, states.cell_of
        n = len(agents)
        targets = [agent.targets for agent in agents]
        longest = max(len(t) for t in targets)
        distinct = sorted({cell for t in targets for cell in t})
        row_of = {cell: r for r, cell in enumerate(distinct)}
        dist = states.rows(distinct)
        trow = np.zeros((n, longest), dtype=np.int32)
        tstate = np.full((n, longest), -1, dtype=np.int32)   # the target cells (compact)
        ntg = np.zeros(n, dtype=np.int32)
        for i, t in enumerate(targets):
            ntg[i] = len(t)
            for k, cell in enumerate(t):
                trow[i, k] = row_of[cell]
                tstate[i, k] = states.target(cell)
        has_goals = np.array([bool(agent.goals) for agent in agents], dtype=np.bool_)
        if headings is None:
            headings = [0] * n
        start_states = np.array([states.state(int(c), int(h)) for c, h in zip(starts, headings)], dtype=np.int32)
        # Whether some agent cannot reach its next target from its start or from the target before
        # (from a target's East-facing state: a robot turns in place, so reachability ignores the heading).
        at = tstate * 4 if states.heading else tstate
        legs = [dist[trow[:, 0], start_states]] + [dist[trow[ntg > k, k], at[ntg > k, k - 1]]
                                                    for k in range(1, longest)]
        self.unreachable = bool(any((leg >= 1 << 30).any() for leg in legs))
        # PIBT's tie-breaking fractions: the longer way to the first target, the higher.
        first = dist[trow[:, 0], start_states].astype(np.float64)
        first[first >= 1 << 30] = 0.0
        fraction = (first / (first.max(initial=0.0) + 1.0)).astype(np.float32)
        self.graph = (nbr, deg, cell_of, dist, trow, tstate, ntg, has_goals, fraction)
        self.n = n
        per_node = n * (4 + 2 + 4 + 4) + 32
        self.max_nodes = max(1, NODE_MEMORY_BYTES // per_node)
        capacity = 1024
        self.nodes = [np.zeros((capacity, n), dtype=np.int32), np.zeros((capacity, n), dtype=np.int16),
                      np.zeros((capacity, n), dtype=np.float32), np.zeros((capacity, n), dtype=np.int32),
                      np.zeros(capacity, dtype=np.int32), np.zeros(capacity, dtype=np.int32),
                      np.zeros(capacity, dtype=np.int32), np.zeros(capacity, dtype=np.int64)]
        self.table = np.full(4 * capacity, -1, dtype=np.int32)
        cons = 8 * capacity
        self.cons = [np.zeros(cons, dtype=np.int32) for _ in range(5)]
        self.stack = np.zeros(2 * capacity, dtype=np.int32)
        width_moves = nbr.shape[1] + 1
        self.scratch = [np.zeros(n, dtype=np.int32), np.zeros(n, dtype=np.int32),
                        np.full(len(self.cells), -1, dtype=np.int32), np.full(len(self.cells), -1, dtype=np.int32),
                        np.zeros((n, width_moves), dtype=np.int32), np.zeros(width_moves, dtype=np.float64),
                        np.zeros(n, dtype=np.int32), np.zeros(n, dtype=np.int16), np.zeros(n, dtype=np.float32),
                        np.zeros(width_moves, dtype=np.int32)]
        # Guide paths (`scatter`), seeded apart from the search's generator; compiled in this process
        # when numba is there (about a second once per installation, then loaded from its cache).
        # Guide paths are cell paths: a heading state graph goes without them.
        guide = guide and not states.heading
        paths, self.compiled_guide = scatter_paths(start_states, tstate[:, 0], trow[:, 0], dist, nbr, deg,
                                                   (int(seed) * 7919 + 17) & core.MASK32) if guide else (None, False)
        self.guide = guide_table(paths, len(nbr))
        self.ctr = np.zeros(8, dtype=np.int64)
        self.ctr[core.C_FOUND] = -1
        self.ctr[core.C_BEST] = n + 1
        self.ctr[core.C_RNG] = (int(seed) & core.MASK32) or 1
        vis = np.array([core._advance(i, 0, int(s), tstate, ntg, cell_of) for i, s in enumerate(start_states)], dtype=np.int16)
        core.add_node(start_states, vis, fraction.copy(), -1, *self.nodes[:4], self.nodes[4], self.nodes[5],
                      self.nodes[6], self.nodes[7], self.table, *self.cons, self.stack, tstate, ntg, has_goals, cell_of, self.ctr)

    @property
    def configurations(self) -> int:
        return int(self.ctr[core.C_NODES])

    @property
    def iterations(self) -> int:
        return int(self.ctr[core.C_ITER])

    @property
    def best_off_goal(self) -> int:
        """The fewest agents off their goals in any configuration so far."""
        return int(self.ctr[core.C_BEST])

    def _grow(self) -> None:
        ctr = self.ctr
        nodes = self.nodes
        if ctr[core.C_NODES] + 1 > nodes[0].shape[0] or 2 * (ctr[core.C_NODES] + 1) > self.table.shape[0]:
            self.nodes = [np.concatenate([a, np.zeros_like(a)]) for a in nodes]
            self.table = np.full(4 * self.nodes[0].shape[0], -1, dtype=np.int32)
            getattr(self, "kernel", core).rehash(self.table, self.nodes[7], int(ctr[core.C_NODES]))
        if ctr[core.C_CONS] + self.graph[0].shape[1] + 2 > self.cons[0].shape[0]:
            self.cons = [np.concatenate([a, np.zeros_like(a)]) for a in self.cons]
        if ctr[core.C_SP] + 2 > self.stack.shape[0]:
            self.stack = np.concatenate([self.stack, np.zeros_like(self.stack)])

    def run(self, node_limit: int, deadline: float = math.inf,
            progress: Callable[[FlatSearch], None] | None = None,
            compile_after_s: float | None = None, wait_for_compiler: bool = False) -> list[tuple[int, ...]] | None:
        """Configurations (cell indices per agent, one per timestep) from the start to the goal, or
        None when ``node_limit`` configurations were made (or the configurations are exhausted, or the
        wall-clock ``deadline`` passed) without reaching it. ``progress`` is called after each chunk
        that did not end the search; the compiled core takes over after ``compile_after_s`` (None:
        `COMPILE_AFTER_S`, or at once after compiled guide paths), once it is compiled (in the background unless ``wait_for_compiler``)."""
        limit = min(node_limit, self.max_nodes)
        if compile_after_s is None:
            # With compiled guide paths numba is loaded already: a large crowd, worth compiled code at once.
            compile_after_s = 0.0 if self.compiled_guide else COMPILE_AFTER_S
        # A push chain is one frame per agent in plain Python: a crowd in a corridor may need them all.
        sys.setrecursionlimit(max(sys.getrecursionlimit(), 3 * self.n + 200))
        began = time.perf_counter()
        self.marked = False
        while True:
            plain = time.perf_counter() - began < compile_after_s
            kernel = core if plain else (compiled(core, core.FUNCTIONS, None if wait_for_compiler else WARM_UP)
                                         or core)
            self.kernel = kernel
            chunk = max(1, (PLAIN_CHUNK_WORK if plain else CHUNK_WORK) // max(1, self.n))
            status = kernel.search(chunk, limit, *self.graph, *self.nodes, self.table, *self.cons, self.stack,
                                   *self.scratch, self.ctr, *self.guide)
            if kernel is not core and not self.marked:
                mark_ready(core)   # compiled here: later processes need not warm up
                self.marked = True
            if status == core.SOLVED:
                return self._backtrack(int(self.ctr[core.C_FOUND]))
            if status == core.EXHAUSTED:
                return None
            if status == core.NEED_SPACE:
                self._grow()
                continue
            if self.ctr[core.C_NODES] >= limit or time.perf_counter() > deadline:
                return None
            if progress is not None:
                progress(self)

    def _backtrack(self, node: int) -> list[tuple[int, ...]]:
        cfg, parent = self.nodes[0], self.nodes[4]
        out, headings = [], []
        while node != -1:
            cells, heads = self.states.decode(cfg[node])
            out.append(tuple(cells))
            headings.append(heads)
            node = int(parent[node])
        # With headings, the heading of each agent at each timestep beside the cells.
        self.heading_configs = [tuple(h) for h in headings[::-1]] if self.states.heading else None
        return out[::-1]


def scatter_paths(starts, goals, rows, dist, nbr, deg, seed: int, wait_for_compiler: bool = False):
    """(`scatter.build_guide`, whether compiled): in plain Python for a small crowd (loading numba and the compiled
    code takes longer than that), by the compiled copy otherwise once it is compiled (in the
    background unless ``wait_for_compiler``, as for the search). Both give the same paths."""
    reach = dist[rows, starts].astype(np.int64)
    work = int(np.minimum(reach, 1 << 12).sum()) * scatter.MARGIN
    kernel = None
    if work > PLAIN_SCATTER_WORK:
        kernel = compiled(scatter, scatter.FUNCTIONS, None if wait_for_compiler else WARM_UP)
    plain = kernel is None
    if plain:
        kernel = scatter.plain_kernel()
    return scatter.build_guide(kernel, starts, goals, rows, dist, nbr, deg, seed), not plain


def guide_table(guide, states: int) -> tuple[np.ndarray, np.ndarray]:
    """Guide paths ``(paths, lengths)`` (None: no guide) as the sorted keys ``agent * states +
    state`` and next states that `flatcore._guide_next` searches."""
    if guide is None:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32)
    paths, lengths = guide
    agent, step = np.nonzero(np.arange(paths.shape[1] - 1)[None, :] < lengths[:, None])
    keys = agent.astype(np.int64) * states + paths[agent, step]
    order = np.argsort(keys, kind="stable")
    return keys[order], paths[agent, step + 1][order].astype(np.int32)


def warm_up() -> None:
    """Compile the core (numba fills its disk cache): a tiny search through the compiled functions."""
    from ..graphs import RobotGraph
    from ..maps import GridMap

    graph = RobotGraph(GridMap.from_ascii("....\n.@..\n...."))
    agents = [PlanningAgent("a", graph, (0, 0), ((3, 2),), 0.3), PlanningAgent("b", graph, (3, 2), ((0, 0),), 0.3)]
    FlatSearch(agents, [0, 11], 1).run(1000, compile_after_s=0.0, wait_for_compiler=True)
    search = FlatSearch(agents, [0, 11], 1, guide=False)
    nbr, deg, _, dist, trow, tstate = search.graph[:6]
    scatter.build_guide(compiled(scatter, scatter.FUNCTIONS), search.nodes[0][0].copy(), tstate[:, 0], trow[:, 0],
                        dist, nbr, deg, 1)
    mark_ready(scatter)
    # Growing the hash table is the one compiled entry point a tiny search does not reach.
    compiled(core, core.FUNCTIONS).rehash(np.full(8, -1, dtype=np.int32), np.zeros(4, dtype=np.int64), 0)
    mark_ready(core)
