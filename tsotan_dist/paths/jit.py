"""The optional compiler of the flat search core (`flatcore`): numba when it is installed.

`compile_` is numba's ``njit(cache=True)`` (machine code cached on disk next to the
module after the first run) or, when numba is missing or ``TSOTAN_NO_JIT=1`` is set,
the identity: the same source then runs as plain Python, the reference the tests compare
the compiled core with (same integer arithmetic and the core's own random numbers, so
both give identical paths).
"""

from __future__ import annotations

import os

JIT = False
if os.environ.get("TSOTAN_NO_JIT", "") not in ("1", "true", "yes"):
    try:
        import numba
        JIT = True
    except ImportError:   # pragma: no cover - numba is a declared dependency
        pass


def compile_(function):
    """``function`` compiled to machine code when numba is available, else unchanged."""
    if JIT:
        return numba.njit(cache=True, nogil=True)(function)
    return function
