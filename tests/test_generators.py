import numpy as np
import pytest
from scipy import ndimage

from tsotan_dist.generators import FAMILIES, generate, office_map, random_map, warehouse_map, warehouse_scenario

SIZES = [(40, 30), (32, 32), (45, 37)]


def free_regions(free: np.ndarray) -> int:
    _, count = ndimage.label(free, structure=ndimage.generate_binary_structure(2, 1))
    return count


@pytest.mark.parametrize("family", [f for f in FAMILIES if f != "warehouse"])   # a warehouse has no randomness
def test_same_seed_same_map_and_different_seeds_differ(family):
    first = generate(family, 40, 30, seed=11)
    assert generate(family, 40, 30, seed=11) == first
    assert generate(family, 40, 30, seed=12) != first


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("width, height", SIZES)
def test_right_size_and_free_space_is_one_4_connected_component(family, width, height):
    for seed in range(3):
        grid = generate(family, width, height, seed=seed)
        assert (grid.width, grid.height) == (width, height)
        free = grid.passable()
        assert free.sum() > 0.5 * width * height
        assert free_regions(free) == 1


@pytest.mark.parametrize("density", [0.1, 0.2, 0.3])
def test_random_maps_block_about_the_requested_fraction(density):
    # Pruning to the largest component only ever adds blocked cells, a few percent at these densities.
    blocked = [1 - random_map(64, 64, density, seed).passable().mean() for seed in range(3)]
    assert all(density - 0.03 <= fraction <= density + 0.06 for fraction in blocked), blocked


def test_random_map_without_obstacles_is_all_free_and_bad_densities_fail():
    assert random_map(8, 5, 0.0, seed=3).passable().all()
    for density in (-0.1, 1.0):
        with pytest.raises(ValueError, match="obstacle_density"):
            random_map(8, 8, density)


def test_forest_has_trees_in_a_sane_band():
    blocked = 1 - generate("forest", 50, 50, seed=4).passable().mean()
    assert 0.1 <= blocked <= 0.3


def office_rooms(width, height, room=6, corridor=2):
    """The wall boxes office_map lays out: (top, left, bottom, right), inclusive."""
    pitch = room + corridor
    for top in range(corridor, height - 2, pitch):
        for left in range(corridor, width - 2, pitch):
            bottom, right = min(top + room, height) - 1, min(left + room, width) - 1
            if bottom - top >= 2 and right - left >= 2:
                yield top, left, bottom, right


@pytest.mark.parametrize("width, height", [(50, 50), (32, 32), (45, 37), (30, 23)])
def test_office_rooms_have_walls_and_reachable_doorways(width, height):
    for seed in range(4):
        free = office_map(width, height, seed=seed).passable()
        rooms = list(office_rooms(width, height))
        assert rooms
        for top, left, bottom, right in rooms:
            border = np.concatenate([free[top, left:right + 1], free[bottom, left:right + 1],
                                     free[top:bottom + 1, left], free[top:bottom + 1, right]])
            doorways = int(border.sum())
            # Corners are never doorways, so a corner cell counted twice in the border is never free.
            assert 1 <= doorways <= 2, (seed, top, left)
            # Every room's floor survived pruning: it is reachable through a doorway.
            assert free[top + 1:bottom, left + 1:right].all(), (seed, top, left)
        # Corridors are open.
        assert free[0, :].all() and free[:, 0].all()


def test_unknown_family_and_tiny_maps_are_rejected():
    with pytest.raises(ValueError, match="unknown map generator"):
        generate("cave", 10, 10)
    with pytest.raises(ValueError, match="width and height"):
        generate("random", 1, 10)
    with pytest.raises(ValueError, match="room"):
        office_map(20, 20, room=2)


def test_warehouse_is_rows_of_shelf_blocks_between_two_cell_aisles():
    grid = warehouse_map(40, 20, border=4)
    assert generate("warehouse", 40, 20) == grid
    blocked = ~grid.passable()
    labels, count = ndimage.label(blocked)
    # Shelves start at x = 4, 16 and y = 4, 8, 12 (a 10 x 2 block every 12 columns and every 4 rows).
    assert count == 2 * 3
    for k in range(1, count + 1):
        ys, xs = np.nonzero(labels == k)
        assert (xs.max() - xs.min() + 1, ys.max() - ys.min() + 1) == (10, 2) and len(xs) == 20
        assert (xs.min() - 4) % 12 == 0 and (ys.min() - 4) % 4 == 0
    assert blocked[:4].sum() == blocked[:, :4].sum() == 0   # the free border
    with pytest.raises(ValueError, match="aisle"):
        warehouse_map(40, 20, aisle=0)


def test_warehouse_scenario_distinct_starts_goals_on_pick_cells_and_seeded():
    grid = warehouse_map(40, 20)
    pairs = warehouse_scenario(grid, 50, np.random.default_rng(3))
    assert pairs == warehouse_scenario(grid, 50, np.random.default_rng(3))
    assert pairs != warehouse_scenario(grid, 50, np.random.default_rng(4))
    free = grid.passable()
    starts, goals = [s for s, _ in pairs], [g for _, g in pairs]
    assert len(set(starts)) == len(set(goals)) == 50
    assert all(free[y, x] for x, y in starts + goals)
    for x, y in goals:
        around = [(x + dx, y + dy) for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))]
        assert any(0 <= a < 40 and 0 <= b < 20 and not free[b, a] for a, b in around)
    with pytest.raises(ValueError, match="pick cells"):
        warehouse_scenario(grid, 10_000, np.random.default_rng(0))


@pytest.mark.parametrize("family", FAMILIES)
def test_agent_command_generates_every_family(family):
    # `tsotan agent` spells the families out (its parser is built without numpy): it must know them all.
    import argparse

    from tsotan_dist.commands.agent import add_arguments, load_grid
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--mission", "m", "--id", "r0", "--generator", family, "--width", "40",
                              "--height", "20", "--map-seed", "3", "--start", "0", "0"])
    assert load_grid(args) == generate(family, 40, 20, seed=3)
