from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tsotan_dist.maps import GridMap, MapError, largest_component, parse_movingai, read_map, to_movingai, write_map

MOVINGAI = Path("/work/shared/benchmarks/movingai")

# 5 wide, 3 high, every row different: a transposed reading cannot pass.
ASYMMETRIC = ["type octile", "height 3", "width 5", "map",
              ".@..T",
              "G.S.O",
              "..W@."]


def movingai_text(lines: list[str], newline: str = "\n") -> str:
    return newline.join(lines) + newline


def test_x_is_the_column_and_y_the_row():
    grid = parse_movingai(movingai_text(ASYMMETRIC))
    assert (grid.width, grid.height) == (5, 3)
    assert grid.terrain((1, 0)) == "@"
    assert grid.terrain((4, 0)) == "T"
    assert grid.terrain((0, 1)) == "G"
    assert grid.terrain((2, 1)) == "S"
    assert grid.terrain((4, 1)) == "O"
    assert grid.terrain((2, 2)) == "W"
    assert grid.terrain((3, 2)) == "@"
    assert grid.in_bounds((4, 2)) and not grid.in_bounds((2, 4)) and not grid.in_bounds((5, 0))
    assert grid.passable().shape == (3, 5)  # arrays are [y, x]


def test_lf_and_crlf_read_the_same():
    lf = parse_movingai(movingai_text(ASYMMETRIC, "\n"))
    crlf = parse_movingai(movingai_text(ASYMMETRIC, "\r\n"))
    assert lf == crlf
    assert crlf.rows[0] == ".@..T"


def test_g_is_free_and_o_t_at_are_blocked():
    grid = parse_movingai(movingai_text(ASYMMETRIC))
    assert grid.is_free((0, 1))  # G
    assert grid.is_free((0, 0))  # .
    for cell in [(1, 0), (4, 0), (4, 1), (3, 2)]:  # @ T O @
        assert not grid.is_free(cell)
        assert not grid.is_free(cell, terrain=frozenset("SW"))


def test_swamp_and_water_are_blocked_unless_the_terrain_allows_them():
    grid = parse_movingai(movingai_text(ASYMMETRIC))
    swamp, water = (2, 1), (2, 2)
    assert not grid.is_free(swamp) and not grid.is_free(water)
    assert grid.is_free(swamp, frozenset("S")) and not grid.is_free(water, frozenset("S"))
    assert grid.is_free(water, frozenset("W")) and not grid.is_free(swamp, frozenset("W"))
    assert not grid.passable()[1, 2] and grid.passable(frozenset("S"))[1, 2]
    assert len(grid.free_cells(frozenset("SW"))) == len(grid.free_cells()) + 2


def test_free_cells_are_row_major_and_plain_rows_flatten_terrain():
    grid = parse_movingai(movingai_text(ASYMMETRIC))
    assert grid.free_cells() == [(0, 0), (2, 0), (3, 0), (0, 1), (1, 1), (3, 1), (0, 2), (1, 2), (4, 2)]
    assert grid.plain_rows() == [".@..@", "..@.@", "..@@."]


@pytest.mark.parametrize("lines, message", [
    (["type octile", "width 5", "map", ".....", "....."], "height"),
    (["type octile", "height 2", "map", ".....", "....."], "width"),
    (["type octile", "height two", "width 5", "map", ".....", "....."], "integers"),
    (["type octile", "height 3", "width 5", "map", ".....", "....."], "height 3, found 2 rows"),
    (["type octile", "height 2", "width 4", "map", ".....", "....."], "width 4, rows have 5"),
    (["type octile", "height 2", "width 5", "map", ".....", "...."], "row 1 has 4 cells, expected 5"),
    (["type octile", "height 2", "width 5", "map", ".....", "..X.."], "unknown terrain 'X'"),
    (["type octile", "height 2", "width 5", ".....", "....."], "no 'map' line"),
])
def test_header_and_grid_errors_raise_map_error_with_a_clear_message(lines, message):
    with pytest.raises(MapError, match=message):
        parse_movingai(movingai_text(lines))


def test_gridmap_rejects_empty_and_ragged_grids():
    with pytest.raises(MapError):
        GridMap(())
    with pytest.raises(MapError):
        GridMap(("",))
    with pytest.raises(MapError, match="row 1"):
        GridMap.from_ascii("...\n..")


def test_write_read_round_trip(tmp_path):
    grid = parse_movingai(movingai_text(ASYMMETRIC))
    path = tmp_path / "tiny.map"
    write_map(grid, path)
    assert read_map(path) == grid
    assert parse_movingai(to_movingai(grid)) == grid


def test_read_map_errors_name_the_file(tmp_path):
    with pytest.raises(MapError, match="cannot read map"):
        read_map(tmp_path / "missing.map")
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 1\nwidth 2\nmap\n.\n")
    with pytest.raises(MapError, match="bad.map"):
        read_map(bad)


def test_from_ascii_and_from_mask_agree():
    grid = GridMap.from_ascii("""
        ..@
        @..
    """)
    assert grid.rows == ("..@", "@..")
    assert GridMap.from_mask(grid.passable()) == grid


def test_largest_component_keeps_the_biggest_region_for_the_connectivity():
    free = GridMap.from_ascii("""
        ..@.
        ..@.
        @@.@
    """).passable()
    four = largest_component(free, connectivity=4)
    assert four.sum() == 4 and four[0, 0] and not four[2, 2]
    # Diagonal contact joins all three regions under 8-connectivity.
    assert largest_component(free, connectivity=8).sum() == free.sum()
    assert not largest_component(np.zeros((2, 2), bool)).any()


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.sampled_from([0.2, 0.45, 0.6]), st.integers(0, 2**32 - 1),
       st.sampled_from([4, 8]))
def test_largest_component_equals_scipy_labelling(width, height, density, seed, connectivity):
    """The numpy flood fill picks what ndimage.label + argmax picked before (ties: first in row-major order)."""
    from scipy import ndimage

    free = np.random.default_rng(seed).random((height, width)) >= density
    labels, count = ndimage.label(free, structure=ndimage.generate_binary_structure(2, 1 if connectivity == 4 else 2))
    expected = np.zeros_like(free) if count == 0 else labels == int(np.argmax(np.bincount(labels.ravel())[1:])) + 1
    assert np.array_equal(largest_component(free, connectivity), expected)


@pytest.mark.parametrize("name, free_cells", [
    ("random-32-32-20", 819),
    ("random-64-64-20", 3270),
    ("den520d", 28178),
])
def test_real_movingai_maps_have_the_documented_free_cell_counts(name, free_cells):
    path = MOVINGAI / f"{name}.map"
    if not path.exists():
        pytest.skip(f"{path} is absent (the shared MovingAI benchmark files are not on this machine)")
    grid = read_map(path)
    assert len(grid.free_cells()) == free_cells
    assert grid.passable().sum() == free_cells
