"""The optional compiler of the flat search core (`flatcore`): numba, when it is installed.

`flatcore` is written in the subset of Python numba compiles, and its functions stay plain
Python: `compiled` returns a namespace of numba-compiled copies of them (machine code cached
on disk after the first run, calls between them resolved to the compiled copies), built on
first use so that numba is imported only by a search long enough to need it. The plain
functions are the reference the compiled ones are tested against: same integer arithmetic and
the core's own random numbers, hence identical results, so a search may even switch from one to
the other midway. ``TSOTAN_NO_JIT=1`` (or numba missing) keeps everything in plain Python.

Compiling takes 15 s or more (a minute on a busy machine), once per installation. A search
must not wait for that: with ``warm_up`` given, `compiled` answers None until a *ready mark*
for this numba version and this source exists, and meanwhile starts (once per process) a
child process that runs ``warm_up`` (code that compiles the functions, filling numba's disk
cache) and then leaves the mark; the caller goes on in plain Python and switches when the mark
appears. Later processes find the mark and load the cached machine code (about 0.5 s).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import types
from pathlib import Path
from types import ModuleType, SimpleNamespace

_COMPILED: dict[str, SimpleNamespace] = {}
_WARMING: dict[str, subprocess.Popen] = {}
_MARKS: dict[str, Path] = {}


def available() -> bool:
    """Whether compiled copies can be made (numba importable and not switched off)."""
    if os.environ.get("TSOTAN_NO_JIT", "") in ("1", "true", "yes"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def ready_mark(module: ModuleType) -> Path:
    """The file that says this module's source was compiled by this numba on this machine."""
    found = _MARKS.get(module.__name__)
    if found is None:
        found = _MARKS[module.__name__] = _mark_path(module)
    return found


def _mark_path(module: ModuleType) -> Path:
    import numba
    source = Path(module.__file__)
    key = hashlib.sha256(source.read_bytes() + numba.__version__.encode()).hexdigest()[:16]
    folder = source.parent / "__pycache__"
    if not os.access(folder if folder.exists() else source.parent, os.W_OK):
        folder = Path(tempfile.gettempdir())
    return folder / f"{source.stem}.numba-ready-{key}"


def compiled(module: ModuleType, names: tuple[str, ...], warm_up: str | None = None) -> SimpleNamespace | None:
    """The module's functions ``names`` compiled by numba; None when `available` is false or, with
    ``warm_up``, while they are being compiled in the background (see the module docstring)."""
    found = _COMPILED.get(module.__name__)
    if found is None:
        if not available():
            return None
        if warm_up is not None and not ready_mark(module).exists():
            _start_warm_up(module, warm_up)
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


def _start_warm_up(module: ModuleType, code: str) -> None:
    """Run ``code`` in a child process once per process, then leave the module's ready mark."""
    if module.__name__ in _WARMING:
        return
    mark = ready_mark(module)
    script = f"{code}\nopen({str(mark)!r}, 'w').close()"
    _WARMING[module.__name__] = subprocess.Popen(
        [sys.executable, "-c", script], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, env=dict(os.environ, PYTHONPATH=os.pathsep.join(
            [str(Path(module.__file__).resolve().parents[2]), *filter(None, [os.environ.get("PYTHONPATH")])])))


def mark_ready(module: ModuleType) -> None:
    """Leave the ready mark after compiling in this process (later processes need not warm up)."""
    try:
        ready_mark(module).touch()
    except OSError:
        pass
