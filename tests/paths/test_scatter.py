"""Guide paths for the flat core (`scatter`): valid bounded paths, fewer shared cells than shortest
paths, the same guides in plain Python and compiled, and PIBT following them."""

import numpy as np
import pytest

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.paths import scatter, validate_paths
from tsotan_dist.paths.flat import FlatSearch, guide_table
from tsotan_dist.paths.jit import available, compiled

from .helpers import agent, ascii_graph, crowd_on, movingai_map


def flat_inputs(agents):
    width = agents[0].graph.grid.width
    search = FlatSearch(agents, [a.start[1] * width + a.start[0] for a in agents], 0, guide=False)
    nbr, deg, _, dist, trow, tstate = search.graph[:6]
    return search, search.nodes[0][0].copy(), tstate[:, 0], trow[:, 0], dist, nbr, deg


def guides(agents, kernel, seed=3, **options):
    search, starts, goals, rows, dist, nbr, deg = flat_inputs(agents)
    return scatter.build_guide(kernel, starts, goals, rows, dist, nbr, deg, seed, **options), search


def crowd(count, seed=0):
    grid = movingai_map("random-32-32-20.map")
    return crowd_on(grid, count, np.random.default_rng(seed), [RobotGraph(grid)], [0.3])


def test_guide_paths_run_from_start_to_goal_along_edges_within_the_margin():
    agents = crowd(60)
    (paths, lengths), search = guides(agents, scatter.plain_kernel())
    nbr, deg, _, dist, trow, tstate = search.graph[:6]
    for i, length in enumerate(lengths):
        path = paths[i, :length + 1]
        assert path[0] == search.nodes[0][0, i] and path[-1] == tstate[i, 0]
        assert all(b in nbr[a, :deg[a]] for a, b in zip(path, path[1:]))
        assert len(set(path.tolist())) == len(path)   # each cell once
        assert length <= dist[trow[i, 0], path[0]] + scatter.MARGIN


def test_two_robots_crossing_a_wide_room_take_apart_lanes():
    # Both shortest paths run along the middle row, head-on; guided, one robot takes the next row
    # (two steps longer) and they never meet (same cell at the same time, or a swap).
    graph = ascii_graph(".......\n.......\n.......")
    agents = [agent("a", graph, (0, 1), (6, 1)), agent("b", graph, (6, 1), (0, 1))]
    (paths, lengths), search = guides(agents, scatter.plain_kernel())
    a, b = ([int(p[min(t, n)]) for t in range(10)] for p, n in zip(paths, lengths))
    assert sorted(lengths.tolist()) == [6, 8]
    assert all(a[t] != b[t] and (a[t], a[t + 1]) != (b[t + 1], b[t]) for t in range(9))


@pytest.mark.skipif(not available(), reason="numba is not installed (or TSOTAN_NO_JIT is set)")
def test_the_compiled_guides_are_exactly_the_plain_python_ones():
    agents = crowd(150, seed=2)
    (plain, plain_lengths), _ = guides(agents, scatter.plain_kernel())
    (fast, fast_lengths), _ = guides(agents, compiled(scatter, scatter.FUNCTIONS))
    assert np.array_equal(plain_lengths, fast_lengths) and np.array_equal(plain, fast)
    # The module itself on arrays would overflow numpy scalars: it is run as the plain kernel.
    (same, _), _ = guides(agents, scatter)
    assert np.array_equal(same, plain)


def test_the_guide_table_answers_each_step_of_each_path():
    paths = np.array([[4, 5, 6, 0], [6, 2, 0, 0]], dtype=np.int32)
    keys, values = guide_table((paths, np.array([2, 1], dtype=np.int32)), 10)
    assert keys.tolist() == [4, 5, 16] and values.tolist() == [5, 6, 2]
    empty_keys, _ = guide_table(None, 10)
    assert empty_keys.size == 0


def test_guided_searches_stay_valid_and_deterministic():
    agents = crowd(80, seed=5)
    width = agents[0].graph.grid.width
    starts = [a.start[1] * width + a.start[0] for a in agents]
    runs = []
    for guided in (True, True, False):
        found = FlatSearch(agents, starts, 7, guide=guided).run(10**6)
        runs.append([[(c[i] % width, c[i] // width) for c in found] for i in range(len(agents))])
    assert runs[0] == runs[1] and validate_paths(agents, runs[0]) == [] and validate_paths(agents, runs[2]) == []


def test_an_unreachable_goal_is_flagged_before_the_search():
    graph = ascii_graph("..@..")
    agents = [agent("a", graph, (0, 0), (4, 0)), agent("b", graph, (3, 0), (4, 0))]
    assert FlatSearch(agents, [0, 3], 0).unreachable
    assert not FlatSearch(agents[1:], [3], 0).unreachable
