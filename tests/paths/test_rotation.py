"""`rotation.add_turns`: a valid plan on cells becomes a valid plan with headings (same cells, in order)."""

import numpy as np
import pytest

from tsotan_dist.paths import PlanningAgent, validate_paths
from tsotan_dist.paths.flat import FlatSearch
from tsotan_dist.paths.lacam import LaCAMPlanner
from tsotan_dist.paths.rotation import add_turns
from tsotan_dist.paths.validator import validate_headings

from .helpers import ascii_graph

RING = ascii_graph("""
...
.@.
...
""")
ROOM = ascii_graph("""
......
.@.@..
......
..@...
""")


def squeeze(path):
    return [c for k, c in enumerate(path) if k == 0 or c != path[k - 1]]


def test_a_ring_of_followers_turns_then_moves_together():
    # Eight robots on the eight cells round the obstacle, all moving one cell clockwise at once:
    # a ring where each follows the next (no robot can wait for another to have left first).
    ring = [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (1, 2), (0, 2), (0, 1)]
    cells = [[ring[k], ring[(k + 1) % 8]] for k in range(8)]
    agents = [PlanningAgent(f"r{k}", RING, ring[k], (ring[(k + 1) % 8],), 0.3, 3) for k in range(8)]
    assert validate_paths(agents, cells) == []
    paths, headings = add_turns(cells, [3] * 8)
    assert validate_headings(agents, paths, headings, [3] * 8) == []
    assert max(len(p) for p in paths) == 4      # two quarter turns at most (N -> S for some), one move
    assert [p[-1] for p in paths] == [a.goals[0] for a in agents]


@pytest.mark.parametrize("seed", range(4))
def test_a_lacam_plan_on_cells_gets_valid_turns(seed):
    rng = np.random.default_rng(seed)
    free = [(x, y) for y in range(4) for x in range(6) if ROOM.is_traversable((x, y))]
    picks = rng.choice(len(free), size=12, replace=False)
    headings = [int(h) for h in rng.integers(0, 4, size=6)]
    agents = [PlanningAgent(f"r{k}", ROOM, free[int(picks[k])], (free[int(picks[6 + k])],), 0.3, headings[k])
              for k in range(6)]
    width = ROOM.grid.width
    found = FlatSearch(agents, [a.start[1] * width + a.start[0] for a in agents], seed).run(10**5)
    cells = [[(c[i] % width, c[i] // width) for c in found] for i in range(6)]
    assert validate_paths(agents, cells) == []
    paths, turned = add_turns(cells, headings)
    assert validate_headings(agents, paths, turned, headings) == []
    assert [squeeze(p) for p in paths] == [squeeze(p) for p in cells]      # the same cells, in order


def test_lacam_falls_back_on_turns_past_the_state_budget(monkeypatch):
    import tsotan_dist.paths.lacam as lacam
    monkeypatch.setattr(lacam, "ROTATE_STATE_WORK", 1)
    agents = [PlanningAgent("a", ROOM, (0, 0), ((5, 3),), 0.3, 2), PlanningAgent("b", ROOM, (5, 3), ((0, 0),), 0.3, 0)]
    planner = LaCAMPlanner(time_limit_s=30.0)
    paths = planner.plan(agents, 2)
    assert planner.last_method == "lacam+turns"
    assert validate_headings(agents, paths, planner.last_headings, [2, 0]) == []
    assert [p[-1] for p in paths] == [(5, 3), (0, 0)]
