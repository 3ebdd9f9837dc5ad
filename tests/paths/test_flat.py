"""The flat-array LaCAM core (`flat`, `flatcore`): the classic model's test, valid complete
solutions, the compiled copy against the plain-Python reference, same seed -> same paths."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tsotan_dist.graphs import RobotGraph
from tsotan_dist.paths import make_planner, run_windowed, validate_paths
from tsotan_dist.paths.choice import AutoPlanner, choose_planner
from tsotan_dist.paths.flat import FlatSearch, fits_classic
from tsotan_dist.paths.jit import available

from .helpers import agent, ascii_graph, crowd_on, movingai_map

REPO = Path(__file__).resolve().parents[2]


def solve(agents, seed=0, node_limit=10**6, **run):
    width = agents[0].graph.grid.width
    search = FlatSearch(agents, [a.start[1] * width + a.start[0] for a in agents], seed)
    found = search.run(node_limit, **run)
    if found is None:
        return None, search
    return [[(c[i] % width, c[i] // width) for c in found] for i in range(len(agents))], search


def scenario(count, seed=0):
    grid = movingai_map("random-32-32-20.map")
    graph = RobotGraph(grid)
    return crowd_on(grid, count, np.random.default_rng(seed), [graph], [0.3])


# First: it compiles in this process and leaves the ready mark, so that later searches need no
# background compiler (`jit`).
@pytest.mark.skipif(not available(), reason="numba is not installed (or TSOTAN_NO_JIT is set)")
def test_the_compiled_core_finds_exactly_the_plain_python_paths():
    agents = scenario(200, seed=3)
    plain, plain_search = solve(agents, seed=5, compile_after_s=math.inf)
    fast, fast_search = solve(agents, seed=5, compile_after_s=0.0, wait_for_compiler=True)
    assert plain_search.kernel.__name__.endswith("flatcore") and not hasattr(fast_search.kernel, "__file__")
    assert plain is not None and plain == fast
    assert plain_search.iterations == fast_search.iterations


def test_the_classic_model_is_one_4_connected_unit_speed_graph_with_small_radii():
    graph = ascii_graph("....\n....")
    assert fits_classic([agent("a", graph, (0, 0), (3, 0)), agent("b", graph, (3, 1), (0, 1))])
    # Radii 0.36 + 0.36 reach round a corner (1/sqrt(2)): the swept-disc model is needed.
    assert not fits_classic([agent("a", graph, (0, 0), radius=0.36), agent("b", graph, (3, 1), radius=0.36)])
    assert not fits_classic([agent("a", ascii_graph("....", connectivity=8), (0, 0))])
    assert not fits_classic([agent("a", ascii_graph("....", speed=2), (0, 0))])
    other = ascii_graph("....\n....")
    other.set_occupied([(2, 0)])
    assert not fits_classic([agent("a", graph, (0, 0)), agent("b", other, (3, 1))])
    assert not fits_classic([])


def test_dead_end_reordering_through_a_side_pocket():
    graph = ascii_graph("""
@@@@.@@@@
.........
""")
    agents = [agent("shallow", graph, (1, 1), (8, 1)), agent("deep", graph, (7, 1), (0, 1)),
              agent("parked", graph, (3, 1))]
    paths, _ = solve(agents)
    assert paths is not None and validate_paths(agents, paths) == []
    assert [p[-1] for p in paths][:2] == [(8, 1), (0, 1)]


def test_an_unsolvable_swap_exhausts_the_configurations():
    graph = ascii_graph("....")
    paths, search = solve([agent("a", graph, (0, 0), (3, 0)), agent("b", graph, (3, 0), (0, 0))])
    assert paths is None and search.configurations > 1


def test_goal_sequences_are_visited_in_order():
    graph = ascii_graph("......\n.@@@@.\n......")
    agents = [agent("a", graph, (0, 0), (5, 0), (5, 2), (0, 2)), agent("b", graph, (5, 2), (0, 2), (0, 0))]
    paths, _ = solve(agents)
    assert paths is not None and validate_paths(agents, paths) == []


@pytest.mark.parametrize("count", (60, 250))
def test_crowds_on_random_32_32_20_are_solved_validly(count):
    agents = scenario(count)
    paths, _ = solve(agents)
    assert paths is not None and validate_paths(agents, paths) == []


def test_the_same_seed_gives_the_same_paths_and_another_seed_may_not():
    agents = scenario(150, seed=1)
    first, _ = solve(agents, seed=9)
    assert first == solve(agents, seed=9)[0]
    assert validate_paths(agents, first) == []


def test_progress_is_reported_after_each_chunk_of_an_unfinished_search():
    agents = scenario(300, seed=2)
    calls = []
    paths, search = solve(agents, progress=lambda s: calls.append(s.iterations), compile_after_s=math.inf)
    assert paths is not None
    assert calls == sorted(calls) and all(c < search.iterations for c in calls)
    chunk = 20_000 // len(agents)   # flat.PLAIN_CHUNK_WORK over the agents
    assert search.iterations > chunk and calls


def test_lacam_on_a_classic_crowd_is_deterministic_through_run_windowed():
    agents = scenario(120, seed=4)
    runs = [run_windowed(agents, make_planner("lacam", rng=np.random.default_rng(2)), 10, 5) for _ in range(2)]
    assert runs[0].completed and runs[0].paths == runs[1].paths
    assert validate_paths(agents, runs[0].paths) == []


def test_the_default_planner_is_pbs_for_a_small_sparse_crowd_and_lacam_otherwise():
    assert choose_planner(scenario(20)) == "pbs"
    assert choose_planner(scenario(100)) == "lacam"
    small_room = ascii_graph("....\n....\n....")
    assert choose_planner([agent("a", small_room, (0, 0), (3, 2)), agent("b", small_room, (3, 2), (0, 0))]) == "lacam"
    auto = make_planner("auto", rng=np.random.default_rng(0))
    assert isinstance(auto, AutoPlanner)
    agents = scenario(100)
    result = run_windowed(agents, auto, 10, 5)
    assert auto.name == "lacam" and result.completed and set(result.methods) == {"lacam"}
    assert validate_paths(agents, result.paths) == []


def test_tsotan_paths_with_a_seed_prints_the_same_paths_twice(tmp_path):
    agents = scenario(80, seed=6)
    instance = {"map": {"rows": list(agents[0].graph.grid.rows)}, "window": 10, "horizon": 5,
                "agents": [{"id": a.id, "start": list(a.start), "goals": [list(g) for g in a.goals], "radius": 0.3}
                           for a in agents]}
    path = tmp_path / "crowd.json"
    path.write_text(json.dumps(instance))
    answers = []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-m", "tsotan_dist", "paths", str(path), "--seed", "4"],
                              capture_output=True, text=True, cwd=REPO, timeout=240)
        assert done.returncode == 0, done.stderr
        answers.append(json.loads(done.stdout))
    assert answers[0]["paths"] == answers[1]["paths"] and answers[0]["completed"]
    assert answers[0]["deadlocked"] == [] and answers[0]["methods"] == {"lacam": answers[0]["methods"]["lacam"]}
