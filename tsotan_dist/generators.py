"""Map generators: the paper's three map families (office, forest, random) and a warehouse floor.

Every generator is deterministic in its seed and keeps only the largest
4-connected free region, so any two free cells are mutually reachable.
`warehouse_scenario` draws start/goal pairs for a warehouse crowd.
"""

from __future__ import annotations

import numpy as np

from .coords import Coord
from .maps import GridMap, largest_component

FAMILIES = ("office", "forest", "random", "warehouse")


def _finish(free: np.ndarray) -> GridMap:
    return GridMap.from_mask(largest_component(free))


def random_map(width: int, height: int, obstacle_density: float = 0.2, seed: int = 0) -> GridMap:
    """Each cell blocked independently with probability ``obstacle_density``."""
    if not 0.0 <= obstacle_density < 1.0:
        raise ValueError(f"obstacle_density must be in [0, 1), got {obstacle_density}")
    rng = np.random.default_rng(seed)
    return _finish(rng.random((height, width)) >= obstacle_density)


def forest_map(width: int, height: int, seed: int = 0, tree_density: float = 0.15) -> GridMap:
    """Scattered clumps of trees: blobs around random centres until ``tree_density`` is covered."""
    rng = np.random.default_rng(seed)
    free = np.ones((height, width), dtype=bool)
    ys, xs = np.mgrid[0:height, 0:width]
    target = tree_density * width * height
    while (~free).sum() < target:
        cy, cx = rng.integers(0, height), rng.integers(0, width)
        radius = rng.uniform(0.8, 2.6)
        blob = (ys - cy) ** 2 + (xs - cx) ** 2 <= radius**2
        # Ragged clump edges: drop some of the blob's cells at random.
        blob &= rng.random((height, width)) < 0.8
        free &= ~blob
    return _finish(free)


def office_map(width: int, height: int, seed: int = 0, room: int = 6, corridor: int = 2) -> GridMap:
    """Rooms walled off from corridors, each with one or two doorways.

    The floor is tiled with blocks of ``room`` x ``room`` cells separated by
    corridors ``corridor`` cells wide; each block's border is a wall pierced by
    one or two doorways onto the corridors.
    """
    if room < 3 or corridor < 1:
        raise ValueError("office rooms need room >= 3 and corridor >= 1")
    rng = np.random.default_rng(seed)
    free = np.ones((height, width), dtype=bool)
    pitch = room + corridor
    for top in range(corridor, height - 2, pitch):
        for left in range(corridor, width - 2, pitch):
            bottom = min(top + room, height) - 1
            right = min(left + room, width) - 1
            if bottom - top < 2 or right - left < 2:
                continue
            free[top, left : right + 1] = False
            free[bottom, left : right + 1] = False
            free[top : bottom + 1, left] = False
            free[top : bottom + 1, right] = False
            # A room clipped by the map edge has its wall on the border there: no doorway on that side.
            facing_corridor = [0, 2] + [1] * (bottom < height - 1) + [3] * (right < width - 1)
            sides = rng.permutation(sorted(facing_corridor))[: rng.integers(1, 3)]
            for side in sides:
                if side == 0:
                    free[top, rng.integers(left + 1, right)] = True
                elif side == 1:
                    free[bottom, rng.integers(left + 1, right)] = True
                elif side == 2:
                    free[rng.integers(top + 1, bottom), left] = True
                else:
                    free[rng.integers(top + 1, bottom), right] = True
    return _finish(free)


def warehouse_map(width: int, height: int, border: int = 4, shelf: tuple[int, int] = (10, 2),
                  aisle: int = 2) -> GridMap:
    """A warehouse floor: rows of ``shelf`` (width x height) blocks separated by ``aisle``-wide aisles
    both ways, inside a free ``border`` (where robots can pass around the rows and park).
    Deterministic: the layout has no randomness (the defaults are scripts/bench_fleet.py's floor)."""
    shelf_w, shelf_h = shelf
    if shelf_w < 1 or shelf_h < 1 or aisle < 1 or border < 1:
        raise ValueError(f"a warehouse needs shelves, aisles and border >= 1, got shelf {shelf}, "
                         f"aisle {aisle}, border {border}")
    free = np.ones((height, width), dtype=bool)
    for top in range(border, height - border - shelf_h + 1, shelf_h + aisle):
        for left in range(border, width - border - shelf_w + 1, shelf_w + aisle):
            free[top:top + shelf_h, left:left + shelf_w] = False
    return _finish(free)


def warehouse_scenario(grid: GridMap, count: int, rng: np.random.Generator) -> list[tuple[Coord, Coord]]:
    """``count`` (start, goal) pairs: distinct starts anywhere free, distinct goals on the pick cells
    (free cells beside a shelf, i.e. next to a blocked cell). Raises ValueError when the map is too small."""
    free = grid.passable()
    blocked = ~free
    beside = np.zeros_like(free)
    beside[1:] |= blocked[:-1]
    beside[:-1] |= blocked[1:]
    beside[:, 1:] |= blocked[:, :-1]
    beside[:, :-1] |= blocked[:, 1:]
    cells = [(int(x), int(y)) for y, x in zip(*np.nonzero(free))]
    picks = [(int(x), int(y)) for y, x in zip(*np.nonzero(free & beside))]
    if count > len(picks) or count > len(cells):
        raise ValueError(f"{count} robots need {count} free cells and pick cells; the map has "
                         f"{len(cells)} free, {len(picks)} pick cells")
    starts = rng.choice(len(cells), size=count, replace=False)
    goals = rng.choice(len(picks), size=count, replace=False)
    return [(cells[int(s)], picks[int(g)]) for s, g in zip(starts, goals)]


def generate(family: str, width: int, height: int, seed: int = 0, obstacle_density: float = 0.2) -> GridMap:
    if width < 2 or height < 2:
        raise ValueError(f"a generated map needs width and height >= 2, got {width}x{height}")
    if family == "random":
        return random_map(width, height, obstacle_density, seed)
    if family == "forest":
        return forest_map(width, height, seed)
    if family == "office":
        return office_map(width, height, seed)
    if family == "warehouse":
        return warehouse_map(width, height)
    raise ValueError(f"unknown map generator {family!r}; choose one of {', '.join(FAMILIES)}")
