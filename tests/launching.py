"""What every test that starts ``tsotan`` processes shares: how to run it, how to wait for its output,
and how to find what is left of a mission (the fixtures over these are in ``tests/conftest.py``)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TSOTAN = [sys.executable, "-m", "tsotan_dist"]


def python_env() -> dict[str, str]:
    """The environment for a child Python that must import this checkout."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))


def client_file(out: Path, role: str) -> Path:
    """The Zenoh client config `tsotan launch` wrote beside result `out` for `role` (submitter, viewer)."""
    return out.with_name(f"{out.stem}.{role}.json5")


def mission_processes(mission: str) -> list[str]:
    """Command lines of every process still running for this mission."""
    found = subprocess.run(["pgrep", "-af", "--", f"--mission {mission}"], capture_output=True, text=True).stdout
    return [line for line in found.splitlines() if "pgrep" not in line]


def finish(process, timeout: float) -> tuple[str, str]:
    """Wait for a process started by the `launcher` fixture; its stdout and stderr."""
    stdout, stderr = process.communicate(timeout=timeout)
    return stdout, process.stderr_path.read_text() if process.stderr_path else stderr


def wait_for_line(stream, words: str, timeout_s: float = 60.0) -> list[str]:
    """Read `stream` until a line contains `words`; the lines read so far."""
    deadline = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < deadline:
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if words in line:
            return seen
    raise AssertionError(f"never saw {words!r}; output was: {''.join(seen)}")


def view_url(printed: str, path: str) -> str:
    """`path` on the view whose URL (with its ``?token=``) `tsotan view` printed."""
    from urllib.parse import parse_qs, urlsplit
    parts = urlsplit(printed)
    token = parse_qs(parts.query)["token"][0]
    return f"{parts.scheme}://{parts.netloc}/{path.lstrip('/')}{'&' if '?' in path else '?'}token={token}"


def end_processes(processes: list[subprocess.Popen], signum: int | None = None, timeout: float = 20.0) -> None:
    """End every process a test started: `signum` to those still running (None: they end by themselves),
    then up to `timeout` seconds each before it is killed."""
    if signum is not None:
        for process in processes:
            if process.poll() is None:
                process.send_signal(signum)
    for process in processes:
        try:
            process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()

def mission_toml(*, robots: int = 4, initial: int = 6, queued: int = 8, probability: float = 0.2,
                 tick_s: float = 0.05, size: int = 14, seed: int = 3, faults: list[tuple[str, int, str]] = (),
                 method: str = "tsotan", map_file: str | None = None) -> str:
    """A small mission: a random map (or `map_file`), random robots and tasks, optional [[faults]]."""
    where = [f'file = "{map_file}"'] if map_file else ['generator = "random"', f"width = {size}", f"height = {size}",
                                                        "obstacle_density = 0.15", "seed = 2"]
    lines = [f"seed = {seed}", "[map]", *where, "[robots]", f"count = {robots}", "[tasks]",
             f"initial = {initial}", f"queued = {queued}", f"probability = {probability}", "[mission]",
             'name = "unused"', f"tick_s = {tick_s}", "[tsotan]", f'method = "{method}"',
             "execution_horizon = 5", "planning_window = 10"]
    for robot, t, kind in faults:
        lines += ["[[faults]]", f'robot = "{robot}"', f"t = {t}", f'kind = "{kind}"']
    return "\n".join(lines) + "\n"
