"""Incremental cost replies (tsotan_dist.cost_delta): a delta rebuilt on the coordinator's side is the
matrix the robot would have sent whole, and the one the previous implementation computed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.cost_delta import AnswerMemory, CostDelta, HeldMatrices, kept_sources, landmark_distance
from tsotan_dist.cost_source import CostRequest, RouteStart, robot_matrix
from tsotan_dist.fields import Topology
from tsotan_dist.graphs import RobotGraph
from tsotan_dist.maps import GridMap
from tsotan_dist.protocol import CostReply

from test_fields import count_searches, missions, previous_complete_matrix


def _over_the_wire(robot_id, round_, answer):
    """A reply as the coordinator decodes it (layout 2: integer arrays where they fit)."""
    if isinstance(answer, CostDelta):
        reply = CostReply(robot_id, round_, delta=answer, compact=True)
    else:
        reply = CostReply(robot_id, round_, answer, compact=True)
    return CostReply.decode(reply.encode())


def _rounds(draw, cells, tasks, occupied):
    """Rounds like a mission's: tasks done and dropped, new ones (also on cells already listed),
    the order shuffled, the robot moving, now and then a modified start or other occupied cells."""
    rounds = []
    occupied = tuple(occupied)
    for _ in range(draw(st.integers(1, 5))):
        tasks = list(tasks)
        for _ in range(draw(st.integers(0, 2))):
            if tasks:
                tasks.pop(draw(st.integers(0, len(tasks) - 1)))
        tasks += [draw(st.sampled_from(cells)) for _ in range(draw(st.integers(0, 2)))]
        tasks = draw(st.permutations(tasks))
        start = draw(st.sampled_from(cells))
        modified = draw(st.booleans())
        if draw(st.integers(0, 3)) == 0:
            occupied = draw(st.sampled_from([(), (cells[0],), (draw(st.sampled_from(cells)),)]))
        rounds.append((tuple(tasks), RouteStart(start, 2.5 if modified else 0.0, modified), occupied))
    return rounds


def _previous_matrix(grid, connectivity, speed, terrain, tasks, route_start, occupied):
    """The previous implementation's matrix for one round (the robot's own cell never blocked for it)."""
    blocked = frozenset(c for c in occupied if c != route_start.standing)
    expected = previous_complete_matrix(grid, connectivity, speed, terrain, blocked, route_start.cell, list(tasks))
    if route_start.modified:
        expected[0, 1:] += route_start.remaining_cost
    return expected


@settings(max_examples=120, deadline=None)
@given(missions(), st.data())
def test_rebuilt_deltas_equal_whole_matrices_and_the_previous_implementation(case, data):
    grid, connectivity, speed, terrain, occupied, start, tasks = case
    cells = [(x, y) for y in range(grid.height) for x in range(grid.width)]
    agent_graph = RobotGraph(grid, connectivity, speed, terrain)
    memory, held = AnswerMemory(), HeldMatrices()
    rounds = [(tuple(tasks), RouteStart(start), tuple(occupied))] + _rounds(data.draw, cells, tasks, occupied)
    for number, (round_tasks, route_start, round_occupied) in enumerate(rounds, start=1):
        request = CostRequest(number, round_tasks, {"r0": route_start}, round_occupied)
        base = held.bases(request).get("r0")
        reply = _over_the_wire("r0", number, memory.answer(agent_graph, request, "r0", base))
        matrix = reply.matrix if reply.delta is None else held.resolve("r0", reply.delta)
        held.keep("r0", number, matrix)

        whole = robot_matrix(RobotGraph(grid, connectivity, speed, terrain), request, "r0")
        assert np.array_equal(matrix, whole)
        assert np.array_equal(matrix, _previous_matrix(grid, connectivity, speed, terrain, round_tasks,
                                                       route_start, round_occupied))


@settings(max_examples=120, deadline=None)
@given(missions(), st.data())
def test_deltas_with_fields_owed_equal_the_previous_implementation(case, data):
    """Nothing else in the process caches the tasks' fields here, so fresh tasks take the stopping
    searches (several at once, on blocked cells, twice on one cell); owed fields computed or not."""
    grid, connectivity, speed, terrain, occupied, start, tasks = case
    cells = [(x, y) for y in range(grid.height) for x in range(grid.width)]
    agent_graph = RobotGraph(grid, connectivity, speed, terrain)
    memory, held = AnswerMemory(defer_fields=True), HeldMatrices()
    rounds = [(tuple(tasks), RouteStart(start), tuple(occupied))] + _rounds(data.draw, cells, tasks, occupied)
    for number, (round_tasks, route_start, round_occupied) in enumerate(rounds, start=1):
        request = CostRequest(number, round_tasks, {"r0": route_start}, round_occupied)
        reply = _over_the_wire("r0", number, memory.answer(agent_graph, request, "r0", held.bases(request).get("r0")))
        matrix = reply.matrix if reply.delta is None else held.resolve("r0", reply.delta)
        held.keep("r0", number, matrix)
        if data.draw(st.booleans()):   # the agent was idle before the next round: owed fields computed
            agent_graph.topology.fields([agent_graph.topology.flat(c) for c in memory.owed])
        assert np.array_equal(matrix, _previous_matrix(grid, connectivity, speed, terrain, round_tasks,
                                                       route_start, round_occupied))


def _grid(width=12, height=8):
    return GridMap.from_ascii("\n".join(["." * width] * height))


def _one_new_task(monkeypatch, defer_fields):
    """Round 2 of a 24-task mission with one new task (11, 7), checked against `robot_matrix`:
    (memory, the whole searches and the stopping searches the round made)."""
    graph = RobotGraph(_grid())
    tasks = tuple((x, y) for x in range(0, 12, 2) for y in range(0, 8, 2))   # 24 tasks
    memory = AnswerMemory(defer_fields=defer_fields)
    first = memory.answer(graph, CostRequest(1, tasks, {"r0": RouteStart((1, 1))}), "r0")
    assert isinstance(first, np.ndarray)
    searched = count_searches(monkeypatch)
    stopping = []
    search_one = Topology._search_one
    monkeypatch.setattr(Topology, "_search_one", lambda self, source, stop_at=None: stopping.append(
        (source, None if stop_at is None else stop_at.tolist())) or search_one(self, source, stop_at))
    request = CostRequest(2, (*reversed(tasks[1:]), (11, 7)), {"r0": RouteStart((3, 1))})
    delta = memory.answer(graph, request, "r0", base=1)
    assert isinstance(delta, CostDelta) and delta.base == 1
    assert delta.rows.shape == (2, 25) and delta.cols.shape == (23, 1)
    made = list(searched), list(stopping)   # before robot_matrix searches on the shared topology
    assert np.array_equal(delta.apply(first), robot_matrix(RobotGraph(_grid()), request, "r0"))
    return (memory, *made)


def test_one_new_task_among_many_sends_three_lines_and_costs_one_search(monkeypatch):
    memory, searched, _ = _one_new_task(monkeypatch, defer_fields=False)
    assert searched == [7 * 12 + 11] and memory.owed == []


def test_with_fields_deferred_a_new_task_costs_no_search_where_the_task_fields_settle_it(monkeypatch):
    memory, searched, stopping = _one_new_task(monkeypatch, defer_fields=True)
    # Its entries to the old tasks are their fields read at its cell; on an open grid those fields,
    # as landmarks, also settle its distance to the route start: nothing is searched.
    assert searched == [] and stopping == []
    assert memory.owed == [(11, 7)]


def test_a_distance_the_landmarks_do_not_settle_is_searched_stopping_at_its_end(monkeypatch):
    # One landmark task at (0, 0) on a ring: the new task (4, 2) and the start (4, 0) are as far from it.
    grid = GridMap.from_ascii(".....\n.@@@.\n.....")
    graph = RobotGraph(grid)
    memory = AnswerMemory(defer_fields=True)
    tasks = ((0, 0), (0, 2), (2, 0))
    first = memory.answer(graph, CostRequest(1, tasks, {"r0": RouteStart((4, 0))}), "r0")
    stopping = []
    search_one = Topology._search_one
    monkeypatch.setattr(Topology, "_search_one", lambda self, source, stop_at=None: stopping.append(
        (source, None if stop_at is None else stop_at.tolist())) or search_one(self, source, stop_at))
    request = CostRequest(2, (*tasks, (4, 2)), {"r0": RouteStart((4, 1))})
    delta = memory.answer(graph, request, "r0", base=1)
    assert stopping == [(2 * 5 + 4, [1 * 5 + 4])] and memory.owed == [(4, 2)]
    assert np.array_equal(delta.apply(first), previous_complete_matrix(grid, 4, 1, frozenset(), frozenset(),
                                                                       (4, 1), list(request.tasks)))


@pytest.mark.parametrize("a, b, settled", [
    ([3, 5], [4, 2], None),         # bounds 3 <= d <= 7: not settled
    ([2, 6], [1, 3], 3),            # landmark 0 on a shortest path (2 + 1), landmark 1 behind b (6 - 3)
    ([0, 4], [4, 0], 4),            # a landmark at either end
    ([3, 65535], [4, 2], 65535),    # landmark 1 reaches b and not a: two components
    ([65535, 65535], [65535, 65535], None),   # no landmark reaches either
])
def test_landmark_distance_settles_only_where_the_bounds_meet(a, b, settled):
    assert landmark_distance(np.array(a, np.uint16), np.array(b, np.uint16), 65535) == settled


def test_a_whole_matrix_when_the_base_is_not_the_last_answer_or_the_occupied_cells_changed():
    graph = RobotGraph(_grid())
    tasks = tuple((x, 0) for x in range(10))
    memory = AnswerMemory()
    memory.answer(graph, CostRequest(1, tasks, {"r0": RouteStart((0, 5))}), "r0")
    memory.answer(graph, CostRequest(2, tasks, {"r0": RouteStart((0, 5))}), "r0")
    # The coordinator missed round 2's reply and holds round 1: the robot cannot know round 1's tasks any more.
    assert isinstance(memory.answer(graph, CostRequest(3, tasks, {"r0": RouteStart((0, 5))}), "r0", base=1),
                      np.ndarray)
    assert isinstance(memory.answer(graph, CostRequest(4, tasks, {"r0": RouteStart((0, 5))}), "r0", base=3),
                      CostDelta)
    blocked = CostRequest(5, tasks, {"r0": RouteStart((0, 5))}, occupied=((3, 3),))
    assert isinstance(memory.answer(graph, blocked, "r0", base=4), np.ndarray)
    # Half the tasks new: a whole matrix is the smaller reply.
    half = CostRequest(6, tasks[:5] + tuple((x, 7) for x in range(5)), {"r0": RouteStart((0, 5))}, ((3, 3),))
    assert isinstance(memory.answer(graph, half, "r0", base=5), np.ndarray)


def test_tasks_sharing_a_cell_keep_distinct_base_tasks():
    assert kept_sources([(1, 1), (2, 2), (1, 1)], [(1, 1), (1, 1), (1, 1), (3, 3), (2, 2)]).tolist() == \
        [1, 3, -1, -1, 2]


def test_two_tasks_on_one_blocked_cell_stay_unreachable_from_each_other():
    grid = _grid()
    tasks = ((4, 4), (4, 4)) + tuple((x, 0) for x in range(8))
    request = CostRequest(1, tasks, {"r0": RouteStart((0, 7))}, occupied=((4, 4),))
    memory, held = AnswerMemory(), HeldMatrices()
    graph = RobotGraph(grid)
    held.keep("r0", 1, memory.answer(graph, request, "r0"))
    again = CostRequest(2, tuple(reversed(tasks)), {"r0": RouteStart((1, 7))}, occupied=((4, 4),))
    delta = memory.answer(graph, again, "r0", base=1)
    matrix = held.resolve("r0", delta)
    assert math.isinf(matrix[9, 10]) and matrix[9, 9] == 0
    assert np.array_equal(matrix, robot_matrix(RobotGraph(grid), again, "r0"))


def test_held_matrices_name_their_rounds_and_refuse_a_delta_they_cannot_rebuild():
    held = HeldMatrices()
    held.keep("r0", 4, np.zeros((3, 3)))
    held.keep("r1", 5, np.zeros((3, 3)))
    assert held.bases(CostRequest(6, ((1, 1), (2, 2)), {"r0": RouteStart((0, 0))})) == {"r0": 4}
    assert held.bases(CostRequest(7, ((1, 1),), {"r1": RouteStart((0, 0))})) == {}   # r1 was forgotten
    delta = CostDelta(3, np.array([1, -1]), np.zeros((2, 3)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="against round 3"):
        held.resolve("r0", delta)
    with pytest.raises(ValueError, match="keeps base task 4"):
        CostDelta(4, np.array([4, -1]), np.zeros((2, 3)), np.zeros((1, 1))).apply(np.zeros((3, 3)))


@pytest.mark.parametrize("source, rows, cols, reason", [
    ([1, 1], (1, 3), (2, 0), "same base task"),
    ([0, -1], (2, 3), (1, 1), ">= 1"),
    ([-2, 1], (2, 3), (1, 1), ">= 1"),
    ([1, -1], (1, 3), (1, 1), "rows has shape"),
    ([1, -1], (2, 3), (2, 1), "cols has shape"),
])
def test_a_delta_checks_its_shape(source, rows, cols, reason):
    with pytest.raises(ValueError, match=reason):
        CostDelta(1, np.array(source), np.zeros(rows), np.zeros(cols))


def test_a_delta_holds_travel_times_only():
    with pytest.raises(ValueError, match="travel times"):
        CostDelta(1, np.array([-1]), np.array([[0, np.nan], [0, 0]]), np.zeros((0, 1)))
    with pytest.raises(ValueError, match="travel times"):
        CostDelta(1, np.array([1, -1]), np.zeros((2, 3)), np.array([[-1.0]]))


# -- a fleet: robots on one graph rebuild their deltas' rows 1..M once per round ------------------------
KINDS = ((4, 1, frozenset()), (4, 2, frozenset()), (8, 1, frozenset()), (4, 1, frozenset("S")))


def _fleet_round(held, memories, graphs, request, order, lost=()):
    """One gather as `ZenohCostSource` runs it: every asked robot answers over the wire, the coordinator
    rebuilds the deltas in reply ``order``, then keeps every matrix but the ``lost`` replies'."""
    bases = held.bases(request)
    matrices = {}
    for robot_id in order:
        reply = _over_the_wire(robot_id, request.round,
                               memories[robot_id].answer(graphs[robot_id], request, robot_id, bases.get(robot_id)))
        matrices[robot_id] = reply.matrix if reply.delta is None else held.resolve(robot_id, reply.delta)
    for robot_id, matrix in matrices.items():
        if robot_id not in lost:
            held.keep(robot_id, request.round, matrix)
    return matrices


@settings(max_examples=150, deadline=None)
@given(missions(), st.lists(st.sampled_from([0, 0, 0, 1, 2, 3]), min_size=2, max_size=6), st.data())
def test_a_fleet_of_robots_on_shared_and_other_graphs_rebuilds_every_robots_own_matrix(case, kinds, data):
    grid, _, _, _, occupied, start, tasks = case
    cells = [(x, y) for y in range(grid.height) for x in range(grid.width)]
    ids = [f"r{i}" for i in range(len(kinds))]
    kind = dict(zip(ids, (KINDS[k] for k in kinds)))
    graphs = {r: RobotGraph(grid, *kind[r]) for r in ids}
    memories, held = {r: AnswerMemory() for r in ids}, HeldMatrices()
    standing = {r: start for r in ids}   # all on one cell at first: equal row 0s too
    for number, (round_tasks, _, round_occupied) in enumerate(
            [(tuple(tasks), None, tuple(occupied))] + _rounds(data.draw, cells, tasks, occupied), start=1):
        starts = {}
        for robot_id in ids:
            if number > 1 and data.draw(st.integers(0, 5)) == 0:
                continue   # not asked: forgotten, whole again when asked next
            if data.draw(st.booleans()):
                standing[robot_id] = data.draw(st.sampled_from(cells))
            # Now and then standing on an occupied cell: not blocked for itself, another graph.
            cell = standing[robot_id]
            starts[robot_id] = data.draw(st.sampled_from([RouteStart(cell), RouteStart(cell, 3.5, True),
                                                          RouteStart(data.draw(st.sampled_from(cells)), 1.0, True,
                                                                     standing=cell)]))
        if not starts:
            continue
        if data.draw(st.integers(0, 3)) == 0:
            round_occupied = tuple({*round_occupied, data.draw(st.sampled_from([s.standing for s in starts.values()]))})
        request = CostRequest(number, round_tasks, starts, round_occupied)
        order = data.draw(st.permutations(sorted(starts)))
        lost = data.draw(st.sets(st.sampled_from(sorted(starts)), max_size=1))
        for robot_id, matrix in _fleet_round(held, memories, graphs, request, order, lost).items():
            expected = robot_matrix(RobotGraph(grid, *kind[robot_id]), request, robot_id)
            assert np.array_equal(matrix, expected), (number, robot_id, kind[robot_id])
            assert not matrix.flags.writeable


def _counting_applies(monkeypatch):
    calls = []
    apply = CostDelta.apply

    def counted(self, base, index=None):
        calls.append(self)
        return apply(self, base, index)

    monkeypatch.setattr(CostDelta, "apply", counted)
    return calls


def test_robots_on_one_graph_rebuild_a_round_once_and_each_keeps_its_own_row_0(monkeypatch):
    grid = GridMap.from_ascii("\n".join(["....@...", ".@@.@.@.", "......@.", ".@@@....", "........"]))
    tasks = tuple(c for c in grid.free_cells()[::3])
    ids = ("r0", "r1", "r2", "r3")
    graphs = {r: RobotGraph(grid) for r in ids}
    memories, held = {r: AnswerMemory() for r in ids}, HeldMatrices()
    cells = dict(zip(ids, grid.free_cells()[1::5]))
    first = CostRequest(1, tasks, {r: RouteStart(c) for r, c in cells.items()})
    _fleet_round(held, memories, graphs, first, ids)            # whole matrices: they join one family
    applied = _counting_applies(monkeypatch)
    later = (*reversed(tasks[2:]), (7, 4))
    starts = {r: RouteStart(c) for r, c in cells.items()}
    starts["r2"] = RouteStart(later[0], 6.0, True, standing=cells["r2"])   # a modified start: row 0 only
    request = CostRequest(2, later, starts)
    matrices = _fleet_round(held, memories, graphs, request, ids)
    assert len(applied) == 1
    for robot_id, matrix in matrices.items():
        assert np.array_equal(matrix, robot_matrix(RobotGraph(grid), request, robot_id)), robot_id
    assert len({m[0].tobytes() for m in matrices.values()}) == 4   # the row 0s differ


def test_robots_on_other_graphs_never_share_rows_even_when_their_deltas_are_the_same_bytes(monkeypatch):
    # A round with no new task sends source alone (no fresh rows or columns), the same for every
    # robot: only the held matrices' families tell apart the speed-2 robot, and the robots standing on
    # one of the occupied cells (free for itself only: each its own graph).
    grid = GridMap.from_ascii("\n".join(["......", ".@@@@.", "......"]))
    tasks = ((0, 0), (5, 0), (0, 2), (5, 2), (2, 2), (3, 0))
    speeds = {"r0": 1, "r1": 2, "r2": 1, "r3": 1, "r4": 1}
    starts = {"r0": RouteStart((1, 0)), "r1": RouteStart((1, 0)), "r2": RouteStart((1, 2)), "r3": RouteStart((4, 0)),
              "r4": RouteStart((3, 2), 2.0, True, standing=(1, 0))}   # r0's graph, a modified start
    blocked = ((1, 2), (1, 0))
    graphs = {r: RobotGraph(grid, speed=v) for r, v in speeds.items()}
    memories, held = {r: AnswerMemory() for r in speeds}, HeldMatrices()
    _fleet_round(held, memories, graphs, CostRequest(1, tasks, starts, blocked), sorted(speeds))
    applied = _counting_applies(monkeypatch)
    request = CostRequest(2, tuple(reversed(tasks[1:])), starts, blocked)
    matrices = _fleet_round(held, memories, graphs, request, sorted(speeds))
    deltas = {(d.source.tobytes(), d.rows[1:].tobytes(), d.cols.tobytes()) for d in applied}
    assert len(deltas) == 1 and applied[0].rows.shape[0] == 1   # one delta's bytes, no fresh task ...
    assert len(applied) == 4                                    # ... rebuilt once per graph: r4 shares r0's
    for robot_id, matrix in matrices.items():
        expected = robot_matrix(RobotGraph(grid, speed=speeds[robot_id]), request, robot_id)
        assert np.array_equal(matrix, expected), robot_id


@settings(max_examples=300, deadline=None)
@given(st.lists(st.integers(-3, 6), max_size=8))
def test_a_delta_accepts_a_source_exactly_when_every_entry_is_fresh_or_a_distinct_base_task(source):
    kept = [s for s in source if s != -1]
    valid = all(s >= 1 for s in kept) and len(set(kept)) == len(kept)
    fresh = len(source) - len(kept)
    make = lambda: CostDelta(1, np.array(source, dtype=np.int64), np.zeros((fresh + 1, len(source) + 1)),
                             np.zeros((len(kept), fresh)))
    if valid:
        assert make().source.tolist() == source
    else:
        with pytest.raises(ValueError, match="source entries|same base task"):
            make()
