"""Grid maps: the MovingAI ``.map`` format, terrain and connectivity of free space.

MovingAI letters: ``.`` and ``G`` are free; ``@``, ``O`` and ``T`` are blocked;
``S`` (swamp) and ``W`` (water) are blocked unless a robot's terrain allows them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .coords import Coord

FREE = frozenset(".G")
BLOCKED = frozenset("@OT")
TERRAIN = frozenset("SW")
KNOWN = FREE | BLOCKED | TERRAIN


class MapError(ValueError):
    """A map file or map text that cannot be read."""


@dataclass(frozen=True)
class GridMap:
    """A rectangular grid of MovingAI terrain letters, ``rows[y][x]``."""

    rows: tuple[str, ...]

    def __post_init__(self) -> None:
        if not self.rows:
            raise MapError("a map needs at least one row")
        width = len(self.rows[0])
        if width == 0:
            raise MapError("a map needs at least one column")
        for y, row in enumerate(self.rows):
            if len(row) != width:
                raise MapError(f"row {y} has {len(row)} cells, expected {width}")
            unknown = set(row) - KNOWN
            if unknown:
                raise MapError(f"row {y} has unknown terrain {''.join(sorted(unknown))!r}")

    @property
    def width(self) -> int:
        return len(self.rows[0])

    @property
    def height(self) -> int:
        return len(self.rows)

    def in_bounds(self, cell: Coord) -> bool:
        x, y = cell
        return 0 <= x < self.width and 0 <= y < self.height

    def terrain(self, cell: Coord) -> str:
        x, y = cell
        return self.rows[y][x]

    def passable(self, terrain: frozenset[str] = frozenset()) -> np.ndarray:
        """Boolean ``[y, x]`` mask of cells a robot allowed on ``terrain`` may enter."""
        allowed = FREE | (frozenset(terrain) & TERRAIN)
        grid = np.array([list(row) for row in self.rows])
        return np.isin(grid, list(allowed))

    def is_free(self, cell: Coord, terrain: frozenset[str] = frozenset()) -> bool:
        return self.in_bounds(cell) and self.terrain(cell) in (FREE | (frozenset(terrain) & TERRAIN))

    def free_cells(self, terrain: frozenset[str] = frozenset()) -> list[Coord]:
        """Passable cells in row-major order (y, then x)."""
        ys, xs = np.nonzero(self.passable(terrain))
        return [(int(x), int(y)) for y, x in zip(ys, xs)]

    def plain_rows(self) -> list[str]:
        """Rows with only ``.`` (free) and ``@`` (blocked), as the result JSON wants."""
        mask = self.passable()
        return ["".join("." if free else "@" for free in row) for row in mask]

    @classmethod
    def from_mask(cls, free: np.ndarray) -> GridMap:
        return cls(tuple("".join("." if cell else "@" for cell in row) for row in np.asarray(free, bool)))

    @classmethod
    def from_ascii(cls, text: str) -> GridMap:
        """A map written inline, one row per line; blank lines and surrounding spaces are ignored."""
        rows = tuple(line.strip() for line in text.strip().splitlines() if line.strip())
        return cls(rows)


def parse_movingai(text: str) -> GridMap:
    """Parse the text of a MovingAI ``.map`` file (LF or CRLF line endings)."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    header: dict[str, str] = {}
    index = 0
    while index < len(lines):
        line = lines[index].strip()
        index += 1
        if not line:
            continue
        if line == "map":
            break
        key, _, value = line.partition(" ")
        header[key.lower()] = value.strip()
    else:
        raise MapError("no 'map' line: not a MovingAI map")
    try:
        height, width = int(header["height"]), int(header["width"])
    except KeyError as missing:
        raise MapError(f"header lacks {missing.args[0]!r}") from None
    except ValueError:
        raise MapError("height and width must be integers") from None
    rows = [line for line in lines[index:] if line.strip()]
    if len(rows) != height:
        raise MapError(f"header says height {height}, found {len(rows)} rows")
    grid = GridMap(tuple(rows))
    if grid.width != width:
        raise MapError(f"header says width {width}, rows have {grid.width} cells")
    return grid


def read_map(path: str | Path) -> GridMap:
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii", errors="replace")
    except OSError as error:
        raise MapError(f"cannot read map {path}: {error.strerror}") from None
    try:
        return parse_movingai(text)
    except MapError as error:
        raise MapError(f"{path}: {error}") from None


def to_movingai(grid: GridMap) -> str:
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n" + "\n".join(grid.rows) + "\n"


def write_map(grid: GridMap, path: str | Path) -> None:
    Path(path).write_text(to_movingai(grid), encoding="ascii")


def shifted(mask: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``out[y, x] = mask[y+dy, x+dx]``, False outside the grid."""
    height, width = mask.shape
    out = np.zeros_like(mask)
    out[max(0, -dy):height - max(0, dy), max(0, -dx):width - max(0, dx)] = \
        mask[max(0, dy):height + min(0, dy) or None, max(0, dx):width + min(0, dx) or None]
    return out


def largest_component(free: np.ndarray, connectivity: int = 4) -> np.ndarray:
    """The largest connected region of a boolean ``[y, x]`` mask (ties: the first in row-major order).

    Regions are flooded one at a time from their first cell in row-major order
    (numpy only: agents generating their map need no scipy). With 8-connectivity
    diagonal neighbours touch, corners or not, like ``scipy.ndimage.label``'s full structure.
    """
    free = np.asarray(free, dtype=bool)
    width = free.shape[1]
    around = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)
              if (dx or dy) and (connectivity == 8 or not (dx and dy))]
    steps = [(dy * width + dx, (free & shifted(free, dx, dy)).ravel()) for dx, dy in around]
    unlabeled = free.ravel().copy()
    left = int(unlabeled.sum())
    best, best_size, start = np.zeros(free.size, dtype=bool), 0, 0
    while left > best_size:   # a region after this point can only tie or lose
        first = start + int(np.flatnonzero(unlabeled[start:])[0])
        region = np.zeros(free.size, dtype=bool)
        region[first] = True
        frontier = np.array([first])
        while frontier.size:
            reached = []
            for offset, allowed in steps:
                step = frontier[allowed[frontier]] + offset
                step = step[~region[step]]
                region[step] = True
                reached.append(step)
            frontier = np.concatenate(reached)
        size = int(region.sum())
        unlabeled &= ~region
        left -= size
        if size > best_size:
            best, best_size = region, size
        start = first + 1
    return best.reshape(free.shape)
