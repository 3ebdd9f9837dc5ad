"""``tsotan view``: the live web view lives in its own package, `tsotan_view`, which only reads the bus."""

from tsotan_view.command import add_arguments, run

__all__ = ["add_arguments", "run"]
