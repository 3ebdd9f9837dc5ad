"""Highway guidance: with equal costs it is the fewest-actions table; otherwise lanes are cheaper one way."""

import numpy as np
from hypothesis import given, settings, strategies as st

from tsotan_dist.lorr.guidance import HighwayDistances
from tsotan_dist.paths.heading import HeadingDistances, HeadingGrid


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 6), st.integers(2, 6), st.integers(0, 2**31))
def test_unit_costs_give_the_fewest_actions(rows, cols, seed):
    rng = np.random.default_rng(seed)
    free = rng.random(rows * cols) > 0.25
    grid = HeadingGrid(free, rows, cols)
    plain, unit = HeadingDistances(grid), HighwayDistances(grid, along=1, against=1)
    for goal in range(rows * cols):
        assert np.array_equal(plain.table(goal), unit.table(goal))


def test_a_lane_is_cheaper_along_than_against():
    grid = HeadingGrid(np.ones(12, dtype=bool), 3, 4)     # row 0 runs east, row 1 west
    guide = HighwayDistances(grid, along=1, against=3)
    assert guide.distance(0, 0, 3) == 3                    # (0,0) east to (0,3): three moves along row 0
    assert guide.distance(3, 2, 0) > 3                     # back west: row 0 against, or a detour by row 1
    assert guide.distance(4, 0, 7) > guide.distance(7, 2, 4)   # row 1 runs west
