"""The optional compiler of the flat search core (`flatcore`): numba, when it is installed.

`flatcore` is written in the subset of Python numba compiles, and its functions stay plain
Python: `compiled` returns a namespace of numba-compiled copies of them (machine code cached
on disk after the first run, calls between them resolved to the compiled copies), built on
first use so that numba is imported only by a search long enough to need it. The plain
functions are the reference the compiled ones are tested against: same integer arithmetic and
the core's own random numbers, hence identical results, so a search may even switch from one to
the other midway. ``TSOTAN_NO_JIT=1`` (or numba missing) keeps everything in plain Python.
"""

from __future__ import annotations

import os
import types
from types import ModuleType, SimpleNamespace

_COMPILED: dict[str, SimpleNamespace] = {}


def available() -> bool:
    """Whether compiled copies can be made (numba importable and not switched off)."""
    if os.environ.get("TSOTAN_NO_JIT", "") in ("1", "true", "yes"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def compiled(module: ModuleType, names: tuple[str, ...]) -> SimpleNamespace | None:
    """The module's functions ``names`` compiled by numba (None when `available` is false)."""
    found = _COMPILED.get(module.__name__)
    if found is None:
        if not available():
            return None
        import numba
        space = dict(vars(module))   # constants as they are, functions replaced below
        for name in names:
            plain = getattr(module, name)
            copy = types.FunctionType(plain.__code__, space, name, plain.__defaults__, plain.__closure__)
            copy.__module__ = module.__name__
            copy.__qualname__ = plain.__qualname__
            space[name] = numba.njit(cache=True, nogil=True)(copy)
        found = _COMPILED[module.__name__] = SimpleNamespace(**{name: space[name] for name in names})
    return found
