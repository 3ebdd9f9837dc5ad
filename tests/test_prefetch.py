"""Fields computed ahead of a cost gather (tsotan_dist.prefetch): the gather then searches nothing for
them, and every answer is bit-identical to one computed without prefetch, also when the occupied
cells changed between the prefetch and the gather."""

import numpy as np
from hypothesis import given, settings, strategies as st

from tsotan_dist import fields
from tsotan_dist.cost_delta import AnswerMemory
from tsotan_dist.cost_source import CostRequest, RouteStart, robot_matrix
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap
from tsotan_dist.prefetch import FieldPrefetch

from test_cost_delta import _over_the_wire, _rounds
from test_fields import count_searches, missions, previous_complete_matrix


def _grid(width=12, height=8):
    return GridMap.from_ascii("\n".join(["." * width] * height))


@settings(max_examples=100, deadline=None)
@given(missions(), st.data())
def test_answers_with_prefetch_equal_answers_without_and_the_previous_implementation(case, data):
    grid, connectivity, speed, terrain, occupied, start, tasks = case
    cells = [(x, y) for y in range(grid.height) for x in range(grid.width)]
    rounds = [(tuple(tasks), RouteStart(start), tuple(occupied))] + _rounds(data.draw, cells, tasks, occupied)
    prefetched, plain = RobotGraph(grid, connectivity, speed, terrain), RobotGraph(grid, connectivity, speed, terrain)
    ahead = FieldPrefetch(lambda: prefetched)
    memories = AnswerMemory(), AnswerMemory()
    bases: dict[RobotGraph, np.ndarray] = {}
    for number, (round_tasks, route_start, round_occupied) in enumerate(rounds, start=1):
        # The announcements of this round's tasks (and a stray cell) reach the agent while its graph
        # may still have other occupied cells than the gather will name.
        prefetched.set_occupied(data.draw(st.sampled_from([round_occupied, (), tuple(cells[:1])])))
        for cell in (*round_tasks, data.draw(st.sampled_from(cells))):
            ahead.heard(cell)
        while ahead.step():
            pass
        request = CostRequest(number, round_tasks, {"r0": route_start}, round_occupied)
        matrices = []
        for graph, memory in zip((prefetched, plain), memories):
            reply = _over_the_wire("r0", number, memory.answer(graph, request, "r0", number - 1 if number > 1 else None))
            matrix = reply.matrix if reply.delta is None else reply.delta.apply(bases[graph])
            bases[graph] = matrix
            matrices.append(matrix)
        assert np.array_equal(matrices[0], matrices[1])
        blocked = frozenset(c for c in round_occupied if c != route_start.standing)
        expected = previous_complete_matrix(grid, connectivity, speed, terrain, blocked, route_start.cell,
                                            list(round_tasks))
        if route_start.modified:
            expected[0, 1:] += route_start.remaining_cost
        assert np.array_equal(matrices[0], expected)


def test_a_gather_after_the_prefetch_searches_nothing_and_a_burst_searches_each_cell_once(monkeypatch):
    graph = RobotGraph(_grid(13, 9))
    memory = AnswerMemory()
    tasks = ((0, 0), (5, 5))
    memory.answer(graph, CostRequest(1, tasks, {"r0": RouteStart((1, 1))}), "r0")
    searched = count_searches(monkeypatch)
    ahead = FieldPrefetch(lambda: graph)
    for cell in [(12, 8), (12, 8), (0, 0), (3, 7), (12, 8)]:   # repeated, and one already cached
        ahead.heard(cell)
    assert ahead.pending == 3
    while ahead.step():
        pass
    assert sorted(searched) == sorted([8 * 13 + 12, 7 * 13 + 3]) and ahead.searched == 2
    later = (*tasks, (12, 8), (3, 7))
    memory.answer(graph, CostRequest(2, later, {"r0": RouteStart((2, 1))}), "r0", base=1)
    assert len(searched) == 2


def test_occupied_cells_added_after_the_prefetch_carry_the_field_over_or_recompute_it(monkeypatch):
    grid = GridMap.from_ascii("\n".join(["........", "........", "........"]))
    graph = RobotGraph(grid)
    ahead = FieldPrefetch(lambda: graph)
    ahead.heard((7, 0))
    ahead.step()
    searched = count_searches(monkeypatch)
    # (0, 2) lies on no needed shortest path to (7, 0): the field is carried over, no search.
    off_path = CostRequest(1, ((7, 0),), {"r0": RouteStart((0, 0))}, ((0, 2),))
    assert np.array_equal(AnswerMemory().answer(graph, off_path, "r0"),
                          robot_matrix(RobotGraph(grid), off_path, "r0"))
    assert searched == []
    # A wall across rows 0-1 at x = 4 lengthens the way: the field is searched again on the new graph.
    walled = CostRequest(2, ((7, 0),), {"r0": RouteStart((0, 0))}, ((0, 2), (4, 0), (4, 1)))
    matrix = AnswerMemory().answer(graph, walled, "r0")
    assert searched == [7]
    assert matrix[0, 1] == 11.0 and np.array_equal(matrix, robot_matrix(RobotGraph(grid), walled, "r0"))


def test_a_prefetch_never_evicts_a_field_and_skips_cells_off_the_map():
    graph = RobotGraph(_grid(40, 40))
    budget = fields.CACHE.budget_bytes
    try:
        fields.set_budget((fields.CACHE.bytes + 1.5 * 1600 * 2) / 2**20)   # room for one 40x40 uint16 field
        evicted = fields.CACHE.evicted
        ahead = FieldPrefetch(lambda: graph)
        for cell in [(1, 1), (2, 2), (3, 3), (99, 99)]:
            ahead.heard(cell)
        while ahead.step():
            pass
        assert ahead.searched == 1 and fields.CACHE.evicted == evicted
    finally:
        fields.CACHE.set_budget(budget)


def test_a_flood_of_announcements_keeps_only_the_latest_cells():
    graph = RobotGraph(_grid())
    ahead = FieldPrefetch(lambda: graph, max_pending=3)
    for x in range(10):
        ahead.heard((x, 0))
    assert ahead.pending == 3
    while ahead.step():
        pass
    assert ahead.searched == 3 and all(graph.topology.prefetch(graph.topology.flat((x, 0))) is False
                                       for x in (7, 8, 9))
