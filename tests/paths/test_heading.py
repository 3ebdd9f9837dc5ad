from collections import deque

import numpy as np
from hypothesis import given, settings, strategies as st

from tsotan_dist.paths.heading import UNREACHABLE, HeadingDistances, HeadingGrid

#  0 1 2
#  3 # 5
#  6 7 8
GRID = HeadingGrid(np.array([1, 1, 1, 1, 0, 1, 1, 1, 1], dtype=bool), 3, 3)


def test_actions():
    assert GRID.step(0, 0, "F") == (1, 0)          # east
    assert GRID.step(0, 1, "F") == (3, 1)          # south
    assert GRID.step(0, 2, "F") is None            # off the grid westwards
    assert GRID.step(0, 3, "F") is None            # off the grid northwards
    assert GRID.step(1, 1, "F") is None            # into the obstacle
    assert GRID.step(2, 0, "F") is None            # east of the last column does not wrap to the next row
    assert GRID.step(0, 3, "R") == (0, 0) and GRID.step(0, 0, "C") == (0, 3)
    assert GRID.step(4 - 1, 2, "W") == (3, 2)


def test_distances_count_turns():
    dist = HeadingDistances(GRID)
    assert dist.distance(0, 0, 0) == 0
    assert dist.distance(0, 0, 2) == 2             # F F
    assert dist.distance(0, 2, 2) == 4             # R R F F
    assert dist.distance(0, 3, 2) == 3             # R F F
    assert dist.distance(0, 0, 8) == 5             # F F R F F
    assert dist.cell_distance(0, 8) == 5
    assert dist.distance(0, 0, 4) == UNREACHABLE   # the obstacle is never reached


def brute(grid, cell, heading, goal):
    seen = {(cell, heading): 0}
    queue = deque([(cell, heading)])
    while queue:
        state = queue.popleft()
        if state[0] == goal:
            return seen[state]
        for _, c, h in grid.successors(*state):
            if (c, h) not in seen:
                seen[(c, h)] = seen[state] + 1
                queue.append((c, h))
    return UNREACHABLE


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 6), st.integers(2, 6), st.data())
def test_matches_forward_search(rows, cols, data):
    free = np.array(data.draw(st.lists(st.booleans(), min_size=rows * cols, max_size=rows * cols)), dtype=bool)
    grid = HeadingGrid(free, rows, cols)
    goal = data.draw(st.integers(0, rows * cols - 1))
    table = HeadingDistances(grid).table(goal)
    for cell in range(rows * cols):
        if free[cell]:
            for heading in range(4):
                assert table[cell * 4 + heading] == brute(grid, cell, heading, goal if free[goal] else -1)


def test_cache_is_bounded():
    dist = HeadingDistances(GRID, capacity=2)
    for goal in (0, 1, 2, 0):
        dist.table(goal)
    assert dist.searches == 4 and len(dist._tables) == 2
