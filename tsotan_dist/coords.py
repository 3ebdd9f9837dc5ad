"""The one coordinate convention of the project.

A cell is ``(x, y)``: ``x`` is the column, ``y`` the row, origin at the top-left,
exactly as in MovingAI ``.map`` files. Arrays over the grid are indexed
``[y, x]``.
"""

Coord = tuple[int, int]


def as_coord(value) -> Coord:
    """Turn a two-element sequence of integers into a `Coord`, or raise ValueError."""
    try:
        x, y = value
    except (TypeError, ValueError):
        raise ValueError(f"a cell must be [x, y], got {value!r}") from None
    if isinstance(x, bool) or isinstance(y, bool) or not isinstance(x, int) or not isinstance(y, int):
        raise ValueError(f"a cell must be two integers [x, y], got {value!r}")
    return (x, y)


MAX_ERRANDS = 64          # errands in one task (the LoRR benchmark's tasks have 2-5)


def errand_cells(cells, what: str = "errands") -> tuple[Coord, ...]:
    """A task's errands as a non-empty tuple of cells (ValueError with a one-line reason otherwise)."""
    if isinstance(cells, (str, bytes)) or not hasattr(cells, "__len__"):
        raise ValueError(f"{what} must be a list of [x, y] cells, got {cells!r}")
    if not 1 <= len(cells) <= MAX_ERRANDS:
        raise ValueError(f"{what} must hold 1 to {MAX_ERRANDS} cells, got {len(cells)}")
    out = []
    for index, cell in enumerate(cells):
        try:
            out.append(as_coord(cell))
        except ValueError as error:
            raise ValueError(f"{what}[{index}]: {error}") from None
    return tuple(out)
