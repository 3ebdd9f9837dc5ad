"""Shared compact distance fields (tsotan_dist.fields): equal to the previous per-robot float fields,
shared between graphs of one shape, bounded by the cache budget, carried over when cells get blocked."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from tsotan_dist import fields
from tsotan_dist.cost_source import CostRequest, LocalCostSource, RouteStart
from tsotan_dist.costs import complete_matrix, modified_matrix
from tsotan_dist.fields import Topology, compact_dtype
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap, shifted


def previous_fields(grid, connectivity, terrain, occupied, sources):
    """The implementation this module replaced: float64 fields [y, x] by scipy Dijkstra over the free cells."""
    mask = grid.passable(terrain)
    for x, y in occupied:
        mask[y, x] = False
    height, width = mask.shape
    index = np.full(mask.shape, -1)
    ys, xs = np.nonzero(mask)
    index[ys, xs] = np.arange(len(ys))
    rows, cols = [], []
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1)] + ([(1, 1), (1, -1), (-1, 1), (-1, -1)] if connectivity == 8 else [])
    for y, x in zip(ys, xs):
        for dx, dy in moves:
            nx_, ny = x + dx, y + dy
            if not (0 <= nx_ < width and 0 <= ny < height and mask[ny, nx_]):
                continue
            if dx and dy and not (mask[y, nx_] and mask[ny, x]):
                continue
            rows.append(index[y, x])
            cols.append(index[ny, nx_])
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(ys), len(ys)))
    found = []
    for x, y in sources:
        field = np.full((height, width), np.inf)
        if index[y, x] >= 0:
            field[ys, xs] = shortest_path(graph, method="D", unweighted=True, indices=[index[y, x]])[0]
        found.append(field)
    return found


def previous_complete_matrix(grid, connectivity, speed, terrain, occupied, start, tasks):
    cells = [start, *tasks]
    xs = np.array([c[0] for c in cells])
    ys = np.array([c[1] for c in cells])
    moves = np.empty((len(cells), len(cells)))
    for k, field in enumerate(previous_fields(grid, connectivity, terrain, occupied, tasks), start=1):
        moves[:, k] = field[ys, xs]
    matrix = np.ceil(moves / speed)
    matrix[:, 0] = 0.0
    mask = grid.passable(terrain)
    if not mask[start[1], start[0]] or start in occupied:
        matrix[0, 1:] = np.inf
    np.fill_diagonal(matrix, 0.0)
    return matrix


@st.composite
def missions(draw):
    """A small map with swamp, some occupied cells, a robot kind, a start and tasks (any cells, blocked too)."""
    width, height = draw(st.integers(1, 9)), draw(st.integers(1, 9))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    letters = rng.choice(np.array(list(".@S")), size=(height, width), p=[0.65, 0.2, 0.15])
    grid = GridMap(tuple("".join(row) for row in letters))
    cells = [(x, y) for y in range(height) for x in range(width)]
    occupied = frozenset(cells[i] for i in rng.choice(len(cells), size=min(len(cells), draw(st.integers(0, 3))),
                                                      replace=False))
    start = cells[int(rng.integers(len(cells)))]
    tasks = [cells[int(i)] for i in rng.integers(0, len(cells), size=draw(st.integers(0, 6)))]
    return (grid, draw(st.sampled_from([4, 8])), draw(st.sampled_from([1, 2, 3])),
            draw(st.sampled_from([frozenset(), frozenset("S")])), occupied, start, tasks)


@settings(max_examples=150, deadline=None)
@given(missions())
def test_matrices_equal_the_previous_implementation(case):
    grid, connectivity, speed, terrain, occupied, start, tasks = case
    graph = RobotGraph(grid, connectivity, speed, terrain)
    graph.set_occupied(occupied)
    expected = previous_complete_matrix(grid, connectivity, speed, terrain, occupied, start, tasks)
    assert np.array_equal(complete_matrix(graph, start, tasks), expected)
    modified = expected.copy()
    modified[0, 1:] += 4
    assert np.array_equal(modified_matrix(graph, start, 4, tasks), modified)
    for field, old in zip(graph.distance_fields(tasks), previous_fields(grid, connectivity, terrain, occupied, tasks)):
        assert np.array_equal(field, old)


@settings(max_examples=100, deadline=None)
@given(missions())
def test_a_single_source_search_equals_the_batch_search(case):
    grid, connectivity, _, terrain, occupied, _, _ = case
    topology = Topology(grid, connectivity, terrain, occupied)
    sources = list(range(-1, grid.width * grid.height))
    for source, batched in zip(sources, topology._search_batch(sources)):
        assert np.array_equal(topology._search_one(source), batched), source


@settings(max_examples=60, deadline=None)
@given(missions(), st.data())
def test_blocking_cells_keeps_exactly_the_fields_it_does_not_change(case, data):
    grid, connectivity, _, terrain, occupied, _, tasks = case
    before = Topology(grid, connectivity, terrain, frozenset())
    sources = [before.flat(c) for c in grid.free_cells(terrain)]
    before.fields(sources)
    after = Topology(grid, connectivity, terrain, occupied)
    adopted = after.adopt(before)
    assert adopted <= len(sources)
    fresh = Topology(grid, connectivity, terrain, occupied)
    for source, field in zip(sources, after.fields(sources)):
        expected = fresh.fields([source])[0]
        assert np.array_equal(field, expected), (source, occupied)


def test_a_blocked_cell_off_every_needed_path_keeps_the_fields():
    grid = GridMap.from_ascii("....\n....\n....")
    before = Topology(grid, 4, frozenset(), frozenset())
    before.fields([0, 11])   # corners (0, 0) and (3, 2)
    after = Topology(grid, 4, frozenset(), frozenset({(1, 1)}))
    # From a corner every cell keeps a neighbour one move closer that is not (1, 1): both fields carry over.
    assert after.adopt(before) == 2
    # A wall (1, 0)-(1, 1) makes (2, 0) six moves from (0, 0) instead of two; from (3, 2) nothing changes.
    blocked = Topology(grid, 4, frozenset(), frozenset({(1, 0), (1, 1)}))
    assert blocked.adopt(before) == 1
    assert 0 not in blocked._fields and 11 in blocked._fields


def test_graphs_of_one_shape_share_their_topology_and_fields():
    grid = GridMap.from_ascii("....\n.@..\n....")
    slow, fast = RobotGraph(grid, 4, 1), RobotGraph(grid, 4, 3)
    assert slow.topology is fast.topology
    assert slow.compact_fields([(3, 2)])[0] is fast.compact_fields([(3, 2)])[0]
    assert RobotGraph(grid, 8).topology is not slow.topology
    assert RobotGraph(grid, 4, terrain=frozenset("S")).topology is not slow.topology
    slow.mark_occupied([(2, 1)])
    assert slow.topology is not fast.topology and slow.occupied == {(2, 1)}
    fast.mark_occupied([(2, 1)])
    assert slow.topology is fast.topology
    assert complete_matrix(fast, (0, 0), [(3, 2)]).tolist() == [[0, 2], [0, 0]]   # 5 moves at speed 3


def count_searches(monkeypatch) -> list[int]:
    """Every source searched from now on (for tests that count searches)."""
    searched = []
    search = Topology._search

    def counting(self, sources):
        searched.extend(sources)
        return search(self, sources)

    monkeypatch.setattr(Topology, "_search", counting)
    return searched


def test_local_cost_source_searches_each_task_once_for_a_team_of_one_shape(monkeypatch):
    grid = GridMap.from_ascii("\n".join(["." * 12] * 10))
    graphs = {f"r{i}": RobotGraph(grid, 4, 1 + i % 2) for i in range(6)}
    searched = count_searches(monkeypatch)
    tasks = ((5, 5), (7, 2), (11, 9))
    starts = {robot_id: RouteStart((i, 0)) for i, robot_id in enumerate(graphs)}
    matrices = LocalCostSource(graphs).gather(CostRequest(1, tasks, starts))
    assert len(searched) == 3
    for i, (robot_id, matrix) in enumerate(matrices.items()):
        expected = previous_complete_matrix(grid, 4, 1 + i % 2, frozenset(), frozenset(), (i, 0), list(tasks))
        assert np.array_equal(matrix, expected)
    LocalCostSource(graphs).gather(CostRequest(2, (*tasks, (0, 9)), starts))
    assert len(searched) == 4   # a new task costs one search; the others are read from the cache


def test_tasks_beyond_the_cache_budget_are_searched_once_a_round_and_once_a_mission(monkeypatch, small_budget):
    """More task fields than the budget holds (1,000 robots × 2,000 tasks): each field is searched once in
    the round that first needs it, and a later round with one new task searches that one only."""
    grid = GridMap.from_ascii("\n".join(["." * 30] * 30))
    graphs = {f"r{i}": RobotGraph(grid) for i in range(3)}
    fields.set_budget(900 * 2 * 10 / 2**20)   # room for ten uint16 fields of 900 cells
    searched = count_searches(monkeypatch)
    tasks = tuple(grid.free_cells()[100:140])
    starts = {robot_id: RouteStart((i, 0)) for i, robot_id in enumerate(graphs)}
    first = LocalCostSource(graphs).gather(CostRequest(1, tasks, starts))
    assert len(searched) == 40
    second = LocalCostSource(graphs).gather(CostRequest(2, (*tasks, (29, 29)), starts))
    assert len(searched) == 41
    for robot_id in graphs:
        assert np.array_equal(np.asarray(second[robot_id])[:41, :41], np.asarray(first[robot_id]))
        assert np.array_equal(np.asarray(second[robot_id]),
                              previous_complete_matrix(grid, 4, 1, frozenset(), frozenset(), starts[robot_id].cell,
                                                       [*tasks, (29, 29)]))


@pytest.mark.parametrize("cells, dtype", [(1, np.uint8), (255, np.uint8), (256, np.uint16), (65535, np.uint16),
                                          (65536, np.uint32)])
def test_compact_dtype_holds_every_distance_and_the_unreachable_mark(cells, dtype):
    assert compact_dtype(cells) == dtype
    assert cells - 1 < np.iinfo(compact_dtype(cells)).max


def test_fields_are_compact_and_read_only():
    graph = RobotGraph(GridMap.from_ascii("\n".join(["." * 20] * 20)))
    field = graph.compact_fields([(0, 0)])[0]
    assert field.dtype == np.uint16 and field.shape == (400,) and field[399] == 38
    with pytest.raises(ValueError):
        field[0] = 1
    assert math.isinf(RobotGraph(GridMap.from_ascii(".@.")).moves_between((0, 0), (2, 0)))


@pytest.fixture
def small_budget():
    previous = fields.CACHE.budget_bytes
    yield
    fields.CACHE.set_budget(previous)


def test_the_cache_budget_evicts_least_recently_used_fields(small_budget):
    grid = GridMap.from_ascii("\n".join(["." * 30] * 30))
    graph = RobotGraph(grid)
    cells = grid.free_cells()[:40]
    fields.set_budget(900 * 2 * 10 / 2**20)   # room for ten uint16 fields of 900 cells
    evicted = fields.CACHE.evicted
    found = graph.compact_fields(cells)
    assert fields.CACHE.bytes <= fields.CACHE.budget_bytes
    assert fields.CACHE.evicted - evicted >= 30
    expected = previous_fields(grid, 4, frozenset(), frozenset(), cells)
    for field, old in zip(found, expected):
        assert np.array_equal(np.where(field == graph.unreachable, np.inf, field), old.ravel())
    assert graph.topology.flat(cells[-1]) in graph.topology._fields   # the most recent stays cached
    assert graph.topology.flat(cells[0]) not in graph.topology._fields
    with pytest.raises(ValueError, match="budget"):
        fields.set_budget(0)


def test_float_views_of_wide_dtypes_mark_unreachable_cells_inf():
    rows = ["." * 260] * 259 + ["." * 259 + "@"]    # 67,599 free cells: uint32 fields
    graph = RobotGraph(GridMap(tuple(rows)))
    assert graph.unreachable == np.iinfo(np.uint32).max
    view = graph.distance_field((0, 0))
    assert view[258, 259] == 517 and math.isinf(view[259, 259]) and view.dtype == float


def previous_neighbours(grid, connectivity, terrain, occupied):
    """Neighbour lists as the replaced implementation ordered them: CSR rows of a matrix built move by move."""
    mask = grid.passable(terrain)
    for x, y in occupied:
        mask[y, x] = False
    index = np.full(mask.shape, -1)
    ys, xs = np.nonzero(mask)
    index[ys, xs] = np.arange(len(ys))
    rows, cols = [], []
    for dx, dy in fields.moves_for(connectivity):
        src = mask & shifted(mask, dx, dy)
        if dx and dy:
            src &= shifted(mask, dx, 0) & shifted(mask, 0, dy)
        sy, sx = np.nonzero(src)
        rows.append(index[sy, sx])
        cols.append(index[sy + dy, sx + dx])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(ys), len(ys)))
    return {(int(xs[n]), int(ys[n])): [(int(xs[m]), int(ys[m])) for m in graph.indices[graph.indptr[n]:graph.indptr[n + 1]]]
            for n in range(len(ys))}


@settings(max_examples=60, deadline=None)
@given(missions())
def test_neighbours_come_in_the_previous_order(case):
    """`RobotGraph.path` and the planners' tie-breaks follow neighbour order: it must not change."""
    grid, connectivity, _, terrain, occupied, _, _ = case
    graph = RobotGraph(grid, connectivity, terrain=terrain)
    graph.set_occupied(occupied)
    expected = previous_neighbours(grid, connectivity, terrain, occupied)
    for y in range(grid.height):
        for x in range(grid.width):
            assert graph.neighbors((x, y)) == expected.get((x, y), [])


@settings(max_examples=60, deadline=None)
@given(missions(), st.lists(st.lists(st.integers(0, 80), max_size=8), min_size=2, max_size=5))
def test_rounds_that_keep_some_tasks_reuse_the_block_exactly(case, rounds):
    """Round after round (tasks kept, reordered, dropped, repeated, new), matrices equal the previous code's."""
    grid, connectivity, speed, terrain, occupied, start, _ = case
    graph = RobotGraph(grid, connectivity, speed, terrain)
    graph.set_occupied(occupied)
    cells = [(x, y) for y in range(grid.height) for x in range(grid.width)]
    for picks in rounds:
        tasks = [cells[i % len(cells)] for i in picks]
        expected = previous_complete_matrix(grid, connectivity, speed, terrain, occupied, start, tasks)
        assert np.array_equal(complete_matrix(graph, start, tasks), expected)
